"""Trainer: learning on the stand-in env, logs, checkpoints, exact resume,
input validation before compile, NaN stop, evaluation and the trajectory plot."""
import csv
import json
import os

import numpy as np
import jax
import jax.numpy as jnp
import pytest

from jaxnav import agents, trainer as train
from helpers import PointEnv, wrap  # the stand-in env and contract wrapper

SMALL = dict(actor_hidden=(32, 32), critic_hidden=(32, 32), batch_size=128, buffer_size=20_000,
             learning_starts=256)


def _cfgs(algo="td3", num_envs=32, total=32 * 20 * 4, episode_length=30, **kw):
    tcfg = train.TrainConfig(algo=algo, preset="parallel", num_envs=num_envs, total_steps=total,
                             episode_length=episode_length, chunk_steps=20, seed=3)
    return tcfg, agents.make_config(algo, "parallel", **{**SMALL, **kw})


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """One short TD3 run that must learn the point task; shared by several tests."""
    out = str(tmp_path_factory.mktemp("run"))
    tcfg = train.TrainConfig(algo="td3", preset="parallel", num_envs=64, total_steps=64 * 1000,
                             episode_length=50, chunk_steps=100, seed=0)
    acfg = agents.make_config("td3", "parallel", actor_hidden=(64, 64), critic_hidden=(64, 64),
                              batch_size=256, buffer_size=50_000, learning_starts=1000)
    res = train.train(PointEnv(), tcfg, acfg, out_dir=out, wrap_fn=wrap, progress=False)
    return res, out


def test_td3_learns_point_task_and_evaluates(learned, tmp_path):
    res, _ = learned
    first, last = res.history[0], res.history[-1]
    assert last["success_rate"] > 0.9 and last["success_rate"] > first["success_rate"] + 0.5
    assert last["ep_return"] > first["ep_return"]
    ev = train.evaluate(PointEnv(), "td3", res.acfg, res.carry.agent, jax.random.PRNGKey(7),
                        missions=20, episode_length=50)
    assert ev["success"] + ev["collision"] + ev["timeout"] == 20
    assert ev["success"] >= 18
    # goal at 0.6 m, arrival within 0.1 m: the straight path is 0.5 m
    assert 0.45 < ev["mean_path_length_m"] < 0.8
    assert ev["mean_time_s"] > 0
    png = tmp_path / "traj.png"
    train.plot_trajectories(PointEnv(), ev, str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_untrained_policy_evaluates_worse(learned):
    res, _ = learned
    env = PointEnv()
    untrained = agents.get("td3").init(res.acfg, jax.random.PRNGKey(1), env.observation_space, env.action_space, 64)
    ev = train.evaluate(PointEnv(), "td3", res.acfg, untrained, jax.random.PRNGKey(7),
                        missions=20, episode_length=50)
    assert ev["success"] <= 5


def test_metrics_csv_tensorboard_and_checkpoint_written(learned):
    res, out = learned
    with open(os.path.join(out, "metrics.csv")) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(res.history) == 10
    for col in ("env_steps", "steps_per_s", "ep_return", "success_rate", "collision_rate", "timeout_rate",
                "q_mean", "critic_loss", "actor_loss", "eps", "step_reward", "success_events", "collision_events"):
        assert col in rows[0]
    assert [int(r["env_steps"]) for r in rows] == [6400 * (i + 1) for i in range(10)]
    assert np.isfinite(float(rows[-1]["q_mean"])) and float(rows[-1]["q_mean"]) != 0.0
    tb = os.listdir(os.path.join(out, "tb"))
    (events,) = [n for n in tb if n.startswith("events.out.tfevents")]
    with open(os.path.join(out, "tb", events), "rb") as f:
        raw = f.read()
    assert raw.count(b"train/ep_return") == len(rows)  # one scalar per chunk (tests/test_tensorboard.py reads them)
    assert os.path.exists(os.path.join(out, train.CHECKPOINT))
    assert not any(n.endswith(".tmp") for n in os.listdir(out))
    meta = train.read_meta(os.path.join(out, train.CHECKPOINT))
    assert meta["chunk"] == 10 and meta["env_steps"] == 64_000


def test_replay_keeps_true_next_obs_and_separate_truncation(capsys):
    # short episodes and an early policy: both time-outs and arrivals/crashes happen
    tcfg, acfg = _cfgs(num_envs=64, total=64 * 20 * 2, episode_length=12)
    res = train.train(PointEnv(goal_radius=0.15), tcfg, acfg, wrap_fn=wrap, progress=True)
    bar = capsys.readouterr().err   # progress goes to stderr; under pytest it is not a TTY: log lines
    assert "\r" not in bar and bar.startswith("compiling (first call) ...\ncompiled in ")
    lines = [ln for ln in bar.splitlines() if ln.startswith("[")]
    assert len(lines) == 2 and "2,560/2,560 steps" in lines[-1]   # the first chunk and the last
    for field in ("st/s", "train-ep ret", "success", "collision", "timeout"):
        assert field in lines[-1]
    d = jax.device_get(res.carry.replay.data)
    n = int(res.carry.replay.size)
    trunc, term = d.truncated[:n], d.terminated[:n]
    assert trunc.sum() > 0 and term.sum() > 0
    assert not np.any((trunc > 0) & (term > 0))
    # s' of a time-limited transition is where the point was, not the fresh reset
    # (a reset puts the point at the origin: obs[:2] == 0)
    nxt = d.next_obs[:n][trunc > 0]
    assert np.all(np.linalg.norm(nxt[:, :2], axis=1) > 0)
    # consecutive transitions of one env chain s' -> s except across resets
    N = 64
    order = np.roll(np.arange(n), -int(res.carry.replay.pos))  # ring -> oldest first
    obs, next_obs, done = d.obs[order], d.next_obs[order], np.maximum(trunc, term)[order]
    same = np.all(np.isclose(next_obs[:-N], obs[N:]), axis=1)
    np.testing.assert_array_equal(same, done[:-N] == 0)


@pytest.mark.parametrize("algo", ["td3", pytest.param("ddpg", marks=pytest.mark.slow)])
def test_interrupted_and_resumed_run_matches_straight_run(algo, tmp_path):
    tcfg, acfg = _cfgs(algo)
    straight = train.train(PointEnv(), tcfg, acfg, out_dir=str(tmp_path / "a"), wrap_fn=wrap,
                           progress=False)
    part = train.train(PointEnv(), tcfg, acfg, out_dir=str(tmp_path / "b"), wrap_fn=wrap,
                       progress=False, stop_after_chunks=2)
    assert len(part.history) == 2
    assert train.read_meta(str(tmp_path / "b" / train.CHECKPOINT))["chunk"] == 2
    resumed = train.train(PointEnv(), None, None, resume=str(tmp_path / "b"), wrap_fn=wrap,
                          progress=False)
    assert resumed.env_steps == straight.env_steps == 32 * 20 * 4
    assert int(resumed.carry.agent.updates) == int(straight.carry.agent.updates) > 0
    a, b = jax.tree.leaves(straight.carry), jax.tree.leaves(resumed.carry)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    with open(tmp_path / "b" / "metrics.csv") as f:
        assert [int(r["chunk"]) for r in csv.DictReader(f)] == [0, 1, 2, 3]
    # and the run is not trivially constant: training moved the actor off its init
    init = train.init(train.make_loop(PointEnv(), tcfg, acfg, wrap_fn=wrap), tcfg.seed)
    assert any(not np.array_equal(np.asarray(x), np.asarray(y)) for x, y in
               zip(jax.tree.leaves(straight.carry.agent.actor), jax.tree.leaves(init.agent.actor)))


def test_checkpoint_without_replay_resumes_with_a_warning(tmp_path, capsys):
    """The documented smaller checkpoint: no replay buffer, a resume that refills it and says it is
    not exact; the run's output states each checkpoint's size."""
    tcfg, acfg = _cfgs()
    full = train.train(PointEnv(), tcfg, acfg, out_dir=str(tmp_path / "a"), wrap_fn=wrap, progress=False,
                       stop_after_chunks=2)
    part = train.train(PointEnv(), tcfg, acfg, out_dir=str(tmp_path / "b"), wrap_fn=wrap, progress=False,
                       stop_after_chunks=2, checkpoint_replay=False)
    err = capsys.readouterr().err
    assert "MB of it the replay buffer" in err and "MB without the replay buffer" in err
    size = lambda d: os.path.getsize(tmp_path / d / train.CHECKPOINT)  # noqa: E731
    assert size("b") < size("a") / 3
    with pytest.warns(UserWarning, match="not bit-identical"):
        resumed = train.train(PointEnv(), None, None, resume=str(tmp_path / "b"), wrap_fn=wrap, progress=False)
    assert resumed.env_steps == 32 * 20 * 4 and len(full.history) == len(part.history) == 2
    # the buffer restarted empty at chunk 2: it holds only the last two chunks' transitions
    assert int(resumed.carry.replay.size) == 32 * 20 * 2
    assert train.read_meta(str(tmp_path / "b" / train.CHECKPOINT))["replay_saved"] is False


class _ExplodingEnv(PointEnv):
    """Any use means validation came too late."""

    def reset(self, rng):
        raise AssertionError("env used before the configuration was checked")


@pytest.mark.parametrize("tkw,akw,msg", [
    ({"num_envs": 0}, {}, "num_envs"),
    ({}, {"actor_lr": -1e-4}, "actor_lr"),
    ({}, {"critic_lr": -1e-4}, "critic_lr"),
    ({}, {"batch_size": 30_000}, "exceeds buffer_size"),
    ({"num_envs": 40_000}, {}, "smaller than one vector step"),
    ({"total_steps": 0}, {}, "total_steps"),
    ({"algo": "ppo"}, {}, "unknown algorithm"),
])
def test_bad_input_fails_before_compile(tkw, akw, msg):
    tcfg, _ = _cfgs()
    tcfg = train.TrainConfig(**{**tcfg.__dict__, **tkw})
    acfg = None
    if tcfg.algo in agents.list_agents():
        base = agents.get(tcfg.algo).PRESETS["parallel"]
        import dataclasses
        acfg = dataclasses.replace(base, **{**SMALL, **akw})  # unvalidated on purpose
    with pytest.raises(ValueError, match=msg):
        train.train(_ExplodingEnv(), tcfg, acfg, wrap_fn=wrap, progress=False)


def test_unknown_preset_fails_before_compile():
    tcfg = train.TrainConfig(algo="td3", preset="turbo")
    with pytest.raises(ValueError, match="unknown TD3 preset"):
        train.train(_ExplodingEnv(), tcfg, None, wrap_fn=wrap, progress=False)


def test_nan_loss_stops_run_naming_step_and_keeps_last_good_checkpoint(tmp_path):
    # Rewards turn NaN after 25 steps of each episode; with 30-step episodes the
    # first NaN enters replay in chunk 2 (vector steps 20..39) and so the losses.
    tcfg, acfg = _cfgs(learning_starts=32)
    with pytest.raises(FloatingPointError, match=r"non-finite loss at env step \d+") as ei:
        train.train(PointEnv(nan_after=25), tcfg, acfg, out_dir=str(tmp_path), wrap_fn=wrap,
                    progress=False)
    step = int(str(ei.value).split("env step ")[1].split()[0])
    assert 32 * 20 < step <= 32 * 40
    meta = train.read_meta(str(tmp_path / train.CHECKPOINT))
    assert meta["chunk"] == 1
    template = train.init(train.make_loop(PointEnv(), tcfg, acfg, wrap_fn=wrap), tcfg.seed)
    carry, _ = train.load_checkpoint(str(tmp_path / train.CHECKPOINT), template)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(carry.agent)
               if jnp.issubdtype(x.dtype, jnp.floating))


def test_experiment_cli_rejects_bad_input_before_compile():
    from experiments import corridor
    with pytest.raises(ValueError, match="unknown DDPG preset"):  # the corridor's default learner is DDPG
        corridor.main(["--preset", "warp9", "--out", "/nonexistent/never-written"])
    with pytest.raises(ValueError, match="unknown TD3 preset"):
        corridor.main(["--env", "maze", "--preset", "warp9", "--out", "/nonexistent/never-written"])
    with pytest.raises(ValueError, match="--num-envs 0"):
        corridor.main(["--num-envs", "0", "--out", "/nonexistent/never-written"])
    with pytest.raises(ValueError, match="smaller than one vector step"):
        corridor.main(["--algo", "ddpg", "--preset", "hrse", "--num-envs", "2000000",
                       "--out", "/nonexistent/never-written"])


def test_experiment_cli_end_to_end_on_the_real_corridor(tmp_path):
    """Tiny run through the real env: every artefact is written and consistent."""
    from experiments import corridor
    out = tmp_path / "run"
    s = corridor.main(["--algo", "ddpg", "--preset", "keras_rl", "--num-envs", "8", "--steps", "800",
                       "--chunk-steps", "50", "--eval-missions", "3", "--eval-steps", "40",
                       "--eval-every", "1", "--out", str(out), "--no-progress", "--random-starts", "0.5"])
    for name in ("metrics.csv", "reward_curve.png", "q_curve.png", "trajectories.png", "summary.json",
                 "checkpoint.npz"):
        assert (out / name).exists(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_steps"] == 800 and summary["num_envs"] == 8
    ev = summary["eval"]
    assert ev["success"] + ev["collision"] + ev["timeout"] == 3
    assert summary["world_drawn"] is True
    assert np.isfinite(ev["mean_path_length_m"])
    # issue 9's summary keys: in-training evaluations (every chunk: 2), time to solve (null unless
    # the first evaluation with 3/3 successes came), the wall-clock of training with its compile
    assert ev["missions"] == 3 and {"success", "collision"} <= set(ev)
    assert summary["wall_s"]["train_and_compile"] > 0
    assert "time_to_solve" in summary
    evals = summary["evaluations"]
    assert [e["env_steps"] for e in evals] == [400, 800]
    assert all(e["success"] + e["collision"] + e["timeout"] == 3 for e in evals)
    solved = [e["success"] == 3 for e in evals]
    if summary["time_to_solve"] is None:
        assert not any(solved)
    else:
        assert summary["time_to_solve"]["env_steps"] == evals[solved.index(True)]["env_steps"]
    # the last in-training evaluation used the same missions as the final one: the study's task, not
    # the training env's random starts (recorded for --resume)
    assert (evals[-1]["success"], evals[-1]["collision"]) == (ev["success"], ev["collision"])
    # ... mission by mission: each evaluation's letters in the order of mission_targets (the final missions')
    assert evals[-1]["missions"] == "".join(o[0].upper() for o in ev["outcomes"])
    assert len(summary["mission_targets"]) == 3 and all(len(t) == 2 for t in summary["mission_targets"])
    assert summary["training_env_overrides"] == {"random_start_fraction": 0.5}
    assert summary["restarts"] == 0 and summary["train_config"]["restart_after"] == 0  # not the default learner
    assert json.loads((out / "env.json").read_text())["train_overrides"] == {"random_start_fraction": 0.5}
    with open(out / "metrics.csv") as f:
        assert "eval_success" in f.readline()
