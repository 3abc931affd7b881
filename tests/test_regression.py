"""Guard for refactors: a short seeded corridor run must reproduce pinned numbers.

Three tiny runs on the real corridor (start pose facing a box, so episodes end in crashes)
cover the trainer's paths: TD3 `parallel` with uniform replay and random warm-up actions,
DDPG `hrse` (epsilon noise, split critic) with the study's prioritized human-data replay,
and TD3 `keras_rl` (OU noise, tanh nets) with mixed demo replay and Q-filtered BC. Each
pins every chunk's losses, returns, episode counts, exploration and replay sizes, per-layer
statistics of the final actor and critic parameters (size, sum, sum of |x|, sum of x^2), and
(runs A and B) an evaluation's outcomes and paths.
A fourth run pins the vmapped multi-seed runner that experiments.compare uses (DDPG + human
data, 2 seeds; recorded from experiments.compare.run_method, which the runner replaced).

The numbers in tests/data/regression_corridor.json were recorded (`python tests/test_regression.py
--record`) from the code that builds the first carry in one jitted function (an eager, op-by-op
build rounds differently in the last bits); re-record only for a change that is meant to alter
behaviour, and say so in the commit. Within one version a seed fixes a run bit for bit
(`test_a_seed_fixes_the_run_bit_for_bit`).

Counts, outcomes and strings must match exactly; floats to a relative 1e-4 (`close`). The same
seed on the same machine reproduces a run bit for bit, but another CPU's XLA code (AVX2 against
AVX-512) rounds differently in the last bits: on a 2-core AMD EPYC the rows of the Xeon-recorded
fixture differed by at most ~2e-7 relative, with every count equal. A behaviour change moves
numbers by far more than 1e-4 within four chunks. The parameter statistics were recorded on that
AMD machine (2026-12-18), from code that matched the Xeon's bit-exact pins.
"""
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


def _param_stats(tree) -> list:
    """Per leaf: [size, sum, sum of |x|, sum of x^2] (float64 sums of the float32 parameters)."""
    out = []
    for leaf in jax.tree.leaves(tree):
        a = np.asarray(leaf, np.float64)
        out.append([int(a.size), float(a.sum()), float(np.abs(a).sum()), float(np.square(a).sum())])
    return out


RTOL = 1e-4


def close(got, pinned, where: str = "") -> None:
    """Assert `got` equals `pinned`: ints, strings, bools and structure exactly, floats to RTOL
    (relative; an absolute floor of RTOL x the scale of the list a float sits in, for sums near 0)."""
    def scale(xs):
        vals = [abs(v) for v in xs if isinstance(v, float) and math.isfinite(v)]
        return max(vals) if vals else 0.0

    def walk(g, p, path, sc):
        if isinstance(p, dict):
            assert isinstance(g, dict) and set(g) == set(p), f"{path}: keys {sorted(g)} != {sorted(p)}"
            for k in p:
                walk(g[k], p[k], f"{path}.{k}", 0.0)
        elif isinstance(p, list):
            assert isinstance(g, list) and len(g) == len(p), f"{path}: {g} != {p}"
            s = scale(p)
            for i, (a, b) in enumerate(zip(g, p)):
                walk(a, b, f"{path}[{i}]", s)
        elif isinstance(p, float):
            assert isinstance(g, float) and math.isclose(g, p, rel_tol=RTOL, abs_tol=RTOL * sc), \
                f"{path}: {g!r} != {p!r} (rtol {RTOL})"
        else:
            assert type(g) is type(p) and g == p, f"{path}: {g!r} != {p!r}"
    walk(got, pinned, where, 0.0)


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
               "actor": _param_stats(res.carry.agent.actor), "critic": _param_stats(res.carry.agent.critic)}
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
            close(g, p, f"seed {seed} chunk {i}")
    assert pinned["0"] != pinned["1"]  # the seeds differ


@pytest.mark.parametrize("name", list(RUNS))
def test_corridor_run_matches_pinned_numbers(results, name):
    pinned = json.loads(FIXTURE.read_text())[name]
    got = results[name]
    assert len(got["rows"]) == len(pinned["rows"]) == 4
    for i, (g, p) in enumerate(zip(got["rows"], pinned["rows"])):
        close(g, p, f"chunk {i}")
    close(got["actor"], pinned["actor"], "actor")
    close(got["critic"], pinned["critic"], "critic")
    assert ("eval" in got) == ("eval" in pinned)
    if "eval" in pinned:
        close(got["eval"], pinned["eval"], "eval")


def test_a_seed_fixes_the_run_bit_for_bit(results):
    """The same seed in the same version and process: every pinned number again, exactly (no tolerance)."""
    import jaxnav
    from jaxnav import agents, trainer
    spec = RUNS["td3_parallel_uniform"]
    env = jaxnav.make("corridor", start_pose=(-1.0, -0.6, math.pi))
    tcfg = trainer.TrainConfig(algo=spec["algo"], preset=spec["preset"], num_envs=16, total_steps=16 * 20 * 4,
                               episode_length=40, chunk_steps=20, seed=5)
    acfg = agents.make_config(spec["algo"], spec["preset"], **{**SMALL, **spec["agent"]})
    res = trainer.train(env, tcfg, acfg, progress=False, tensorboard=False)
    again = {"rows": [_row(r) for r in res.history], "actor": _param_stats(res.carry.agent.actor),
             "critic": _param_stats(res.carry.agent.critic)}
    first = {k: v for k, v in results["td3_parallel_uniform"].items() if k != "eval"}
    assert json.dumps(again) == json.dumps(first)


def test_close_tolerates_rounding_but_not_changes():
    """The guard's comparison: last-bit rounding passes; a moved count, float or outcome fails."""
    row = {"episodes": 16, "critic_loss": 425.76556396484375, "ep_return": "nan", "demo_frac": "",
           "stats": [[64, 1e-9, 3.2, 0.4]], "outcomes": ["timeout", "collision"]}
    close({**row, "critic_loss": 425.765625, "stats": [[64, 2e-9, 3.2000001, 0.4]]}, row)
    for bad in ({"episodes": 17}, {"critic_loss": 425.9}, {"ep_return": 1.0}, {"stats": [[64, 0.01, 3.2, 0.4]]},
                {"outcomes": ["timeout", "success"]}, {"episodes": 16.0}):
        with pytest.raises(AssertionError):
            close({**row, **bad}, row)
    with pytest.raises(AssertionError):
        close({k: v for k, v in row.items() if k != "demo_frac"}, row)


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
