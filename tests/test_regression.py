"""Guard for refactors: a short seeded corridor run must reproduce pinned numbers bit for bit.

Three tiny runs on the real corridor (start pose facing a box, so episodes end in crashes)
cover the trainer's paths: TD3 `parallel` with uniform replay and random warm-up actions,
DDPG `hrse` (epsilon noise, split critic) with the study's prioritized human-data replay,
and TD3 `keras_rl` (OU noise, tanh nets) with mixed demo replay and Q-filtered BC. Each
pins every chunk's losses, returns, episode counts, exploration and replay sizes, a hash of
the final actor and critic parameters, and (runs A and B) an evaluation's outcomes and paths.
A fourth run pins the vmapped multi-seed runner that experiments.compare uses (DDPG + human
data, 2 seeds; recorded from experiments.compare.run_method, which the runner replaced).

The numbers in tests/data/regression_corridor.json were recorded from the code before the
issue-8 restructure (`python tests/test_regression.py --record`); re-record only for a change
that is meant to alter behaviour, and say so in the commit.
"""
import hashlib
import json
import math
import pathlib
import sys

import jax
import numpy as np
import pytest

FIXTURE = pathlib.Path(__file__).parent / "data" / "regression_corridor.json"
ROW_KEYS = ("episodes", "ep_return", "success_rate", "crash_rate", "step_reward", "arrivals", "crashes",
            "critic_loss", "actor_loss", "q_mean", "eps", "buffer_size", "updates", "demo_frac")
# the pinned rows use the pre-restructure column names; today's rows name the task's outcomes
COLUMN = {"crash_rate": "collision_rate", "arrivals": "success_events", "crashes": "collision_events"}


def _row(r: dict) -> dict:
    return {k: _plain(r.get(COLUMN.get(k, k), "")) for k in ROW_KEYS}
EVAL_KEYS = ("success", "collision", "timeout", "mean_time_s", "mean_path_length_m", "path_length_m",
             "outcomes")
SMALL = dict(actor_hidden=(32, 32), critic_hidden=(32, 32), batch_size=32, buffer_size=4096,
             learning_starts=64)
RUNS = {
    "td3_parallel_uniform": dict(algo="td3", preset="parallel", agent=dict(random_steps=160), demos=None,
                                 eval=True),
    "ddpg_hrse_prioritized": dict(algo="ddpg", preset="hrse",
                                  agent=dict(critic_branch=32, actor_hidden=(32, 32, 32)), demos="hrse",
                                  eval=True),
    "td3_keras_rl_mixed_bc": dict(algo="td3", preset="keras_rl", agent=dict(bc_weight=0.5), demos="mixed",
                                  eval=False),
}


def _plain(x):
    """JSON-exact values: floats by repr (round-trips bit for bit), NaN as a string."""
    if isinstance(x, (float, np.floating)):
        return "nan" if math.isnan(x) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _digest(tree) -> str:
    h = hashlib.sha256()
    for leaf in jax.tree.leaves(tree):
        a = np.ascontiguousarray(np.asarray(leaf))
        h.update(str((a.shape, a.dtype.str)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def run_all() -> dict:
    import jaxnav
    from jaxnav import agents, trainer
    from jaxnav.demos import load
    from jaxnav.replay import demos as demo_replay

    from conftest import HUMAN_MAT, require

    env = jaxnav.make("corridor", start_pose=(-1.0, -0.6, math.pi))
    demos = load(str(require(HUMAN_MAT)), env)
    out = {}
    for name, spec in RUNS.items():
        tcfg = trainer.TrainConfig(algo=spec["algo"], preset=spec["preset"], num_envs=16, total_steps=16 * 20 * 4,
                                   episode_length=40, chunk_steps=20, seed=5)
        acfg = agents.make_config(spec["algo"], spec["preset"], **{**SMALL, **spec["agent"]})
        dcfg = demo_replay.make_config(spec["demos"]) if spec["demos"] else None
        res = trainer.train(env, tcfg, acfg, progress=False, tensorboard=False,
                            demos=demos if dcfg is not None else None, demo_cfg=dcfg)
        rec = {"rows": [_row(r) for r in res.history],
               "actor": _digest(res.carry.agent.actor), "critic": _digest(res.carry.agent.critic)}
        if spec["eval"]:
            ev = trainer.evaluate(env, spec["algo"], res.acfg, res.carry.agent, jax.random.PRNGKey(11),
                                  missions=4, episode_length=60)
            rec["eval"] = {k: _plain(ev[k]) for k in EVAL_KEYS}
        out[name] = rec
    return out


COMPARE_SEEDS = (0, 1)


def run_compare() -> dict:
    """experiments.compare's vmapped multi-seed runner: DDPG + the study's human data, two seeds."""
    import jaxnav
    from jaxnav import agents, trainer
    from jaxnav.demos import load
    from jaxnav.replay import demos as demo_replay

    from conftest import HUMAN_MAT, require

    env = jaxnav.make("corridor", start_pose=(-1.0, -0.6, math.pi))
    demos = load(str(require(HUMAN_MAT)), env)
    acfg = agents.make_config("ddpg", "hrse", actor_hidden=(32, 32, 32), critic_hidden=(32, 32), critic_branch=32,
                              batch_size=32, buffer_size=4096, actor_lr=1e-3, critic_lr=1e-3, updates_per_step=2)
    tcfg = trainer.TrainConfig(algo="ddpg", preset="hrse", num_envs=2, total_steps=4 * 50, episode_length=40,
                               chunk_steps=25)
    res = trainer.run_seeds(env, tcfg, acfg, list(COMPARE_SEEDS), demos=demos,
                            demo_cfg=demo_replay.make_config("hrse"), label="guard")
    return {str(seed): [_row(r) for r in seed_rows] for seed, seed_rows in zip(COMPARE_SEEDS, res.rows)}


@pytest.fixture(scope="module")
def results():
    return run_all()


def test_compare_runner_matches_pinned_numbers():
    pinned = json.loads(FIXTURE.read_text())["compare_ddpg_human"]
    got = run_compare()
    assert set(got) == set(pinned) == {str(s) for s in COMPARE_SEEDS}
    for seed in pinned:
        assert len(got[seed]) == len(pinned[seed]) == 4
        for i, (g, p) in enumerate(zip(got[seed], pinned[seed])):
            assert g == p, f"seed {seed} chunk {i}: {g} != {p}"
    assert pinned["0"] != pinned["1"]  # the seeds differ


@pytest.mark.parametrize("name", list(RUNS))
def test_corridor_run_matches_pinned_numbers(results, name):
    pinned = json.loads(FIXTURE.read_text())[name]
    got = results[name]
    assert len(got["rows"]) == len(pinned["rows"]) == 4
    for i, (g, p) in enumerate(zip(got["rows"], pinned["rows"])):
        assert g == p, f"chunk {i}: {g} != {p}"
    assert got["actor"] == pinned["actor"] and got["critic"] == pinned["critic"]
    assert got.get("eval") == pinned.get("eval")


def test_pinned_runs_are_not_trivial():
    """The pinned runs learn, crash and sample demonstrations (the guard checks something)."""
    pinned = json.loads(FIXTURE.read_text())
    for name in RUNS:
        rec = pinned[name]
        assert rec["rows"][-1]["updates"] > 0, name
        assert sum(r["crashes"] for r in rec["rows"]) > 0, name
        assert len({r["critic_loss"] for r in rec["rows"]}) == 4, name
    assert all(isinstance(r["demo_frac"], float) for r in pinned["ddpg_hrse_prioritized"]["rows"])
    assert pinned["td3_parallel_uniform"]["rows"][0]["demo_frac"] == ""


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: python tests/test_regression.py --record   (rewrites the pinned numbers)")
    sys.path.insert(0, str(pathlib.Path(__file__).parent))
    FIXTURE.write_text(json.dumps({**run_all(), "compare_ddpg_human": run_compare()}, indent=1) + "\n")
    print(f"wrote {FIXTURE}")
