"""Start-up: agents built once (`jaxnav.agents.make`), the run's compilations counted, the recipes, and
`python -m benchmarks.startup --quick` end to end (its output well formed, not how fast anything is)."""
import json
import logging
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import PointEnv, wrap
from jaxnav import agents, spaces
from jaxnav import trainer as train

ROOT = pathlib.Path(__file__).resolve().parents[1]
OBS4, ACT2 = spaces.Box(-np.inf, np.inf, (4,)), spaces.Box(-1.0, 1.0, (2,))
NET = dict(actor_hidden=(16, 16), critic_hidden=(16, 16), batch_size=32, buffer_size=2000, learning_starts=64)


@pytest.mark.parametrize("name", ["ddpg", "td3"])
def test_the_bundle_is_the_modules_functions_with_networks_built_once(name):
    cfg = agents.make_config(name, "parallel_nstep", **NET)
    fns = agents.make(name, cfg, OBS4, ACT2)
    assert isinstance(fns, agents.AgentFns) and fns.cfg == cfg and fns.name == name
    module = agents.get(name)
    st = fns.init(jax.random.PRNGKey(0), 3)
    ref = module.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 3)
    for a, b in zip(jax.tree.leaves(st), jax.tree.leaves(ref)):
        np.testing.assert_array_equal(a, b)
    obs = jax.random.normal(jax.random.PRNGKey(1), (3, 4))
    np.testing.assert_array_equal(fns.policy(st, obs), module.policy(cfg, st, obs))
    a1, _ = fns.act(st, obs, jax.random.PRNGKey(2), jnp.ones(3, bool))
    a2, _ = module.act(cfg, st, obs, jax.random.PRNGKey(2), jnp.ones(3, bool))
    np.testing.assert_array_equal(a1, a2)
    assert fns.warmup_action(jax.random.PRNGKey(3), 5).shape == (5, 2)
    assert set(fns.metrics(st)) == {"eps"} and fns.info_keys == module.INFO_KEYS
    # the bundle's policy does not read the action count from the exploration state
    hollow = st._replace(explore=st.explore._replace(ou=jnp.zeros((3, 0))))
    assert fns.policy(hollow, obs).shape == (3, 2)
    assert agents.make(name, "parallel", OBS4, ACT2).cfg == agents.make_config(name, "parallel")


def test_make_checks_the_spaces_and_binds_modules_without_a_build():
    with pytest.raises(ValueError, match="ddpg needs a continuous"):
        agents.make("ddpg", "parallel", OBS4, spaces.Discrete(3))
    fns = agents.make("dqn", "parallel", OBS4, spaces.Discrete(3))  # base.from_module
    st = fns.init(jax.random.PRNGKey(0), 2)
    obs = jnp.zeros((2, 4))
    assert fns.policy(st, obs).shape == (2,) and fns.warmup_action(jax.random.PRNGKey(1), 4).shape == (4,)


def _count_compilations(fn):
    """(fn's result, the XLA compilations it logged)."""
    seen = []

    class Count(logging.Handler):
        def emit(self, record):
            if "Finished XLA compilation" in record.getMessage():
                seen.append(record.getMessage())

    handler = Count()
    loggers = [logging.getLogger("jax")]  # jax's modules log under it
    for lg in loggers:
        lg.addHandler(handler)
    prev = jax.config.jax_log_compiles
    jax.config.update("jax_log_compiles", True)
    try:
        out = fn()
    finally:
        jax.config.update("jax_log_compiles", prev)
        for lg in loggers:
            lg.removeHandler(handler)
    return out, len(seen)


def test_a_run_compiles_its_pieces_once_each():
    """init, chunk and evaluator compile once each: no storm of eager single-op compilations, and the
    final evaluation (evaluate(..., evaluator=)) compiles nothing."""
    tcfg = train.TrainConfig(algo="td3", preset="parallel", num_envs=16, total_steps=16 * 25 * 3, chunk_steps=25,
                             episode_length=50, eval_every=1, eval_missions=4, eval_steps=30)
    acfg = agents.make_config("td3", "parallel", **NET)
    res, n = _count_compilations(lambda: train.train(PointEnv(), tcfg, acfg, wrap_fn=wrap, progress=False,
                                                     tensorboard=False))
    assert len(res.history) == 3 and res.eval_spec == (4, 30, 10_000)
    # init, chunk, evaluator, and a few host-side reads of the carry between chunks (replay size, metrics)
    assert 3 <= n <= 12, n
    ev, n_eval = _count_compilations(lambda: train.evaluate(PointEnv(), "td3", acfg, res.carry.agent,
                                                            jax.random.PRNGKey(10_000), missions=4,
                                                            episode_length=30, evaluator=res.evaluator))
    assert n_eval == 0 and ev["missions"] == 4
    fresh = train.evaluate(PointEnv(), "td3", acfg, res.carry.agent, jax.random.PRNGKey(10_000), missions=4,
                           episode_length=30)
    assert fresh["outcomes"] == ev["outcomes"] and fresh["path_length_m"] == ev["path_length_m"]
    tl = res.timeline
    assert tl["called"] <= tl["first_chunk"] <= tl["end"]


def test_the_recipe_is_the_commands_default():
    from experiments import corridor, recipes
    r = recipes.recipe("corridor")
    tcfg = r.train_config(seed=2)
    assert (tcfg.algo, tcfg.preset, tcfg.num_envs, tcfg.total_steps, tcfg.episode_length, tcfg.eval_every,
            tcfg.until_solved, tcfg.restart_after, tcfg.seed) == ("ddpg", "parallel_nstep", 512, 2_000_000, 1000,
                                                                  1, True, 8, 2)
    # TrainConfig's defaults are the corridor recipe's (seed and the evaluation aside)
    plain = train.TrainConfig()
    assert (plain.algo, plain.preset, plain.num_envs, plain.total_steps, plain.chunk_steps) == \
        (tcfg.algo, tcfg.preset, tcfg.num_envs, tcfg.total_steps, tcfg.chunk_steps)
    assert recipes.recipe("maze").algo == "td3" and recipes.recipe("maze", full=True).preset == "hrse"
    assert corridor.navigation_envs() == ["corridor", "maze"]


def test_corridor_refuses_a_non_navigation_env_in_one_line():
    proc = subprocess.run([sys.executable, "-m", "experiments.corridor", "--env", "biped"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--env" in lines[0] and "biped" in lines[0], proc.stderr


def test_corridor_help_is_short_and_help_all_lists_everything():
    short = subprocess.run([sys.executable, "-m", "experiments.corridor", "--help"], cwd=ROOT,
                           capture_output=True, text=True, timeout=120)
    every = subprocess.run([sys.executable, "-m", "experiments.corridor", "--help-all"], cwd=ROOT,
                           capture_output=True, text=True, timeout=120)
    assert short.returncode == every.returncode == 0
    assert len(short.stdout.splitlines()) <= 48
    assert short.stdout.index("python -m experiments.corridor --env maze") < short.stdout.index("options:")
    assert "--train-semantics" not in short.stdout and "--train-semantics" in every.stdout
    assert "1-2 min" not in short.stdout


def test_startup_benchmark_quick(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "benchmarks.startup", "--quick", "--name", "smoke",
                           "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    doc = json.loads((tmp_path / "startup-smoke.json").read_text())
    (row,) = doc["runs"]
    assert "error" not in row, row
    assert 0 < row["compilations_before_first_chunk"] <= row["compilations"] <= 40
    assert 0 < row["startup_s"] < row["process_s"] and row["training_s"] > 0 and row["process_cpu_s"] > 0
    assert doc["summary"]["corridor"]["compilations"]["n"] == 1
    md = (tmp_path / "startup-smoke.md").read_text()
    assert "| corridor | 0 |" in md
