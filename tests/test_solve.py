"""In-training evaluation, --until-solved and n-step returns (issue 9)."""
import csv

import jax
import numpy as np
import pytest

from jaxnav import agents, trainer as train
from test_agents import PointEnv, wrap  # the stand-in env and contract wrapper

NET = dict(actor_hidden=(64, 64), critic_hidden=(64, 64), batch_size=256, buffer_size=50_000,
           learning_starts=1000)


def _tcfg(**kw):
    base = dict(algo="td3", preset="parallel", num_envs=64, total_steps=64 * 1000, episode_length=50,
                chunk_steps=50, seed=0, eval_every=1, eval_missions=20, eval_steps=50)
    return train.TrainConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def solved_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("solve"))
    acfg = agents.make_config("td3", "parallel", **NET)
    res = train.train(PointEnv(), _tcfg(until_solved=True), acfg, out_dir=out, wrap_fn=wrap, progress=False)
    return res, out


def test_until_solved_stops_at_the_first_perfect_evaluation(solved_run):
    res, out = solved_run
    tts = res.time_to_solve
    assert tts is not None, [r.get("eval_success") for r in res.history]
    last = res.history[-1]
    num_chunks = train.schedule(res.tcfg, res.acfg).num_chunks
    assert len(res.history) < num_chunks                  # stopped early
    assert last["eval_success"] == last["eval_missions"] == 20 and last["eval_collision"] == 0
    assert tts["env_steps"] == last["env_steps"] == res.env_steps
    assert all(r["eval_success"] < 20 for r in res.history[:-1])  # the first perfect one
    assert 0 < tts["wall_s"] <= res.wall_s
    with open(f"{out}/metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert {"eval_success", "eval_collision", "eval_timeout", "eval_missions"} <= set(rows[0])
    assert int(rows[-1]["eval_success"]) == 20


def test_in_training_evaluation_equals_the_final_evaluation(solved_run):
    """Same missions (key 10_000 + seed), same length: the in-training counts are evaluate()'s."""
    res, _ = solved_run
    ev = train.evaluate(PointEnv(), "td3", res.acfg, res.carry.agent, jax.random.PRNGKey(10_000),
                        missions=20, episode_length=50)
    last = res.history[-1]
    assert (ev["success"], ev["collision"], ev["timeout"]) == \
        (last["eval_success"], last["eval_collision"], last["eval_timeout"])
    # an untrained policy is evaluated as not solved by the same compiled evaluator
    from jaxnav.trainer.evaluate import make_evaluator
    env = PointEnv()
    untrained = agents.get("td3").init(res.acfg, jax.random.PRNGKey(1), env.observation_space,
                                       env.action_space, 64)
    fn = make_evaluator(env, "td3", res.acfg, 20, 50, jax.random.PRNGKey(10_000), untrained)
    counts, _ = jax.device_get(fn(untrained))
    assert int(np.sum(counts)) == 20 and int(counts[0]) <= 5


def test_unsolvable_evaluation_runs_to_the_end_without_time_to_solve():
    """Missions of one step cannot be reached: no time_to_solve, the whole budget runs."""
    acfg = agents.make_config("td3", "parallel", **NET)
    tcfg = _tcfg(total_steps=64 * 50 * 3, eval_steps=1, eval_every=2, until_solved=True)
    res = train.train(PointEnv(), tcfg, acfg, wrap_fn=wrap, progress=False)
    assert res.time_to_solve is None and len(res.history) == 3
    evals = [r for r in res.history if "eval_missions" in r]
    assert [r["chunk"] for r in evals] == [1, 2]  # every 2 chunks and after the last
    assert all(r["eval_timeout"] == 20 for r in evals)


def test_eval_settings_are_checked():
    with pytest.raises(ValueError, match="eval_every"):
        train.TrainConfig(eval_every=-1).validate()
    with pytest.raises(ValueError, match="until_solved"):
        train.TrainConfig(until_solved=True).validate()
    with pytest.raises(ValueError, match="eval_missions"):
        train.TrainConfig(eval_every=1, eval_missions=0).validate()
