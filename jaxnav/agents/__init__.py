"""Off-policy agents as modules of pure functions: `ddpg`, `td3`.

Each module offers PRESETS, make_config(preset, **overrides), init, policy,
act, observe and update with the same signatures, so the trainer takes either.
"""
from jaxnav.agents import ddpg, td3

ALGOS = {"ddpg": ddpg, "td3": td3}


def get(algo: str):
    try:
        return ALGOS[algo]
    except KeyError:
        raise ValueError(f"unknown algorithm {algo!r}; known: {sorted(ALGOS)}") from None


def make_config(algo: str, preset: str, **overrides):
    return get(algo).make_config(preset, **overrides)
