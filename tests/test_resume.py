"""--resume keeps a user's work (jaxnav.trainer.resume): the checkpoint's signature is checked first
and a mismatch refused in one line before anything compiles; a finished run (solved, or at its steps)
is not retrained unless --steps asks for more; a continuation keeps the earlier summary's results."""
import dataclasses
import hashlib
import json
import os
import pathlib
import subprocess
import sys

import jax
import numpy as np
import pytest

from jaxnav import agents, cli, trainer
from jaxnav.trainer import checkpoint, resume
from helpers import PointEnv, wrap  # the stand-in env and contract wrapper

ROOT = pathlib.Path(__file__).resolve().parents[1]
NET = dict(actor_hidden=(64, 64), critic_hidden=(64, 64), batch_size=256, buffer_size=50_000,
           learning_starts=1000)


def _digest(path) -> str:
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


# ---------------------------------------------------------------- a solved run (the trainer's own solve)

@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("solved"))
    tcfg = trainer.TrainConfig(algo="td3", preset="parallel", num_envs=64, total_steps=64 * 1000, episode_length=50,
                               chunk_steps=50, seed=0, eval_every=1, eval_missions=20, eval_steps=50,
                               until_solved=True)
    res = trainer.train(PointEnv(), tcfg, agents.make_config("td3", "parallel", **NET), out_dir=out, wrap_fn=wrap,
                        progress=False, tensorboard=False)
    assert res.time_to_solve is not None, [r.get("eval_success") for r in res.history]
    return res, out


def test_the_checkpoint_records_its_solve_and_signature(solved):
    res, out = solved
    meta = checkpoint.read_meta(os.path.join(out, checkpoint.CHECKPOINT))
    assert meta["time_to_solve"]["env_steps"] == res.time_to_solve["env_steps"] == meta["env_steps"]
    assert len(meta["leaves"]) == len(jax.tree.leaves(res.carry))
    assert meta["leaves"][0] == [list(jax.tree.leaves(res.carry)[0].shape), str(jax.tree.leaves(res.carry)[0].dtype)]
    assert meta["command"] is None  # a library call: checked by its shapes only


def test_a_solved_run_is_finished_and_training_on_keeps_its_first_solve(solved, tmp_path):
    res, src = solved
    out = str(tmp_path / "run")
    import shutil
    shutil.copytree(src, out)
    first = res.time_to_solve
    p = resume.plan(out, "experiments.corridor")
    assert p.finished and p.solved and f"solved at {first['env_steps']:,d} env steps" in p.message
    assert "--steps N" in p.message and "\n" not in p.message
    p = resume.plan(out, "experiments.corridor", steps=res.env_steps)
    assert p.finished and "asks for no more" in p.message
    # --steps beyond: two more chunks in the run's own chunks, all trained (until_solved would stop at once)
    spc = p.meta["steps_per_chunk"]
    p = resume.plan(out, "experiments.corridor", steps=res.env_steps + 2 * spc)
    assert not p.finished and p.tcfg.total_steps == res.env_steps + 2 * spc and not p.tcfg.until_solved
    assert trainer.schedule(p.tcfg, res.acfg).steps_per_chunk == spc
    kept = resume.keep_solved_checkpoint(p)
    assert _digest(kept) == _digest(os.path.join(out, checkpoint.CHECKPOINT))
    more = trainer.train(PointEnv(), p.tcfg, None, out_dir=out, resume=out, wrap_fn=wrap, progress=False,
                         tensorboard=False)
    assert more.env_steps == res.env_steps + 2 * spc and len(more.history) == 2
    meta = checkpoint.read_meta(os.path.join(out, checkpoint.CHECKPOINT))
    assert meta["time_to_solve"]["env_steps"] == first["env_steps"]  # the first solve stays in the checkpoint
    assert _digest(kept) != _digest(os.path.join(out, checkpoint.CHECKPOINT))  # the solved one is kept apart
    # the summary: earlier results kept, the continuation listed
    earlier = {"env_steps": res.env_steps, "time_to_solve": {"env_steps": first["env_steps"]},
               "evaluations": [{"env_steps": res.env_steps, "success": 20}], "eval": {"success": 20}}
    p = dataclasses.replace(p, previous=earlier)
    now = {"env_steps": more.env_steps, "time_to_solve": None, "eval": {"success": 3},
           "evaluations": [{"env_steps": more.env_steps, "success": 3}]}
    merged = resume.record(now, p)
    assert merged["time_to_solve"] == {"env_steps": first["env_steps"]}
    assert [e["env_steps"] for e in merged["evaluations"]] == [res.env_steps, more.env_steps]
    (c,) = merged["continuations"]
    assert c["from_env_steps"] == res.env_steps and c["to_env_steps"] == more.env_steps
    assert c["before"]["eval"] == {"success": 20} and merged["eval"] == {"success": 3}


def test_train_refuses_a_checkpoint_of_another_configuration_before_compiling(solved, tmp_path):
    """Other env config: one line naming the difference; other shapes: one line naming the array."""
    import jaxnav
    res, src = solved
    saved = {"env_config": resume.env_signature(jaxnav.make("corridor")), "command": "experiments.corridor"}
    with pytest.raises(ValueError, match=r"training env differs: robot 'waffle_pi' \(here 'burger'\); resume it "
                                         r"with `python -m experiments.corridor --resume RUN`"):
        resume.check_env("RUN", saved, jaxnav.make("corridor", robot="burger"))
    resume.check_env("RUN", saved, jaxnav.make("corridor"))
    meta = checkpoint.read_meta(os.path.join(src, checkpoint.CHECKPOINT))
    template = jax.eval_shape(lambda: res.carry)
    resume.check_shapes(src, meta, template)  # its own shapes pass
    leaves = list(meta["leaves"])
    leaves[3] = [[32, 52], "uint32"]
    with pytest.raises(ValueError) as e:
        resume.check_shapes(src, {**meta, "leaves": leaves}, template)
    msg = str(e.value)
    assert "checkpoint array 3 (agent/" in msg and "is (32, 52) uint32, this run builds" in msg and "\n" not in msg


# ---------------------------------------------------------------- the commands

def _fake_run(folder, **meta) -> str:
    """A run directory with a small checkpoint whose header says what `meta` says (nothing trained)."""
    os.makedirs(folder, exist_ok=True)
    tcfg = trainer.TrainConfig(algo="td3", preset="parallel", num_envs=32, total_steps=150_000, chunk_steps=312)
    base = {"train_config": dataclasses.asdict(tcfg), "agent_config": {}, "env": "biped", "chunk": 2,
            "num_chunks": 15, "steps_per_chunk": 9984, "env_steps": 19968}
    checkpoint.save(os.path.join(folder, checkpoint.CHECKPOINT), {"x": np.zeros((32, 52), np.uint32)},
                    {**base, **meta})
    return str(folder)


def _cmd(args, cwd=ROOT):
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_LOG_COMPILES="1", JAXNAV_COMPILE_CACHE="off")
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.parametrize("meta", [{"command": "experiments.biped"}, {}], ids=["header", "older-header"])
def test_corridor_refuses_a_biped_run_in_one_line_before_compiling(tmp_path, meta):
    """Before: the corridor command compiled for 50 s, then `checkpoint array 113 is (32, 52) uint32,
    expected (32, 0) float32`."""
    run = _fake_run(tmp_path / "biped-td3-parallel-s0", **meta)
    r = _cmd(["experiments.corridor", "--resume", run])
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1, r.stderr
    assert "written by `python -m experiments.biped`" in err[0]
    assert f"python -m experiments.biped --resume {run}" in err[0]
    assert not [line for line in r.stderr.splitlines() if "ompil" in line]


def test_biped_refuses_a_corridor_run(tmp_path):
    from experiments import biped
    run = _fake_run(tmp_path / "corridor-run", command="experiments.corridor", env="corridor")
    with pytest.raises(ValueError, match=r"written by `python -m experiments.corridor`.*"
                                         r"python -m experiments.corridor --resume"):
        biped.main(["--resume", run, "--no-progress"])


def test_resume_of_another_learner_is_refused(tmp_path):
    run = _fake_run(tmp_path / "run", command="experiments.corridor", env="corridor")
    with pytest.raises(ValueError, match=r"that run trains td3, not ddpg"):
        resume.plan(run, "experiments.corridor", algo="ddpg")


def test_the_error_names_the_run_directory_the_default_makes(tmp_path, monkeypatch):
    from experiments import corridor
    algo, preset, _, _ = corridor.choose_learner("corridor")
    assert resume.DEFAULT_RUN_DIR == os.path.join("runs", f"corridor-{algo}-{preset}-s0")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(cli.UsageError, match=r"e\.g\. runs/corridor-ddpg-parallel_nstep-s0\)"):
        cli.check_resume("nowhere")
    _fake_run(tmp_path / "runs" / "mine")
    with pytest.raises(cli.UsageError, match=r"e\.g\. runs/mine\)"):  # one the user has, where there is one
        cli.check_resume("nowhere")


TINY = ["--num-envs", "4", "--steps", "32", "--chunk-steps", "4", "--eval-missions", "1", "--eval-steps", "3",
        "--no-progress", "--set", "batch_size=8", "buffer_size=256", "learning_starts=8", "random_steps=8",
        "actor_hidden=8,8", "critic_hidden=8,8"]


@pytest.fixture(scope="module")
def corridor_run(tmp_path_factory):
    """A tiny corridor run to its --steps (not solved)."""
    from experiments import corridor
    out = str(tmp_path_factory.mktemp("corridor") / "run")
    summary = corridor.main([*TINY, "--out", out])
    assert summary["time_to_solve"] is None and summary["env_steps"] == 32
    return out


def test_corridor_resume_of_a_finished_run_trains_and_writes_nothing(corridor_run, capsys):
    """Before: --resume retrained a finished run and overwrote summary.json and the checkpoint."""
    from experiments import corridor
    files = {f: _digest(os.path.join(corridor_run, f)) for f in ("summary.json", "checkpoint.npz", "metrics.csv")}
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        cli.run(corridor.main, ["--resume", corridor_run])
    out = capsys.readouterr().out.strip().splitlines()
    assert e.value.code == 0 and len(out) == 1
    assert "finished, all its 32 env steps trained (not solved); nothing to train" in out[0]
    assert f"python -m experiments.corridor --resume {corridor_run} --steps N" in out[0]
    assert files == {f: _digest(os.path.join(corridor_run, f)) for f in files}


def test_corridor_resume_of_a_solved_run_keeps_it(corridor_run, tmp_path, capsys):
    """A run whose summary.json says solved (a checkpoint written before the header recorded its
    solve, as in the report: 20/20, then 0/20 after a --resume retrained it) is finished too."""
    import shutil

    from experiments import corridor
    run = str(tmp_path / "run")
    shutil.copytree(corridor_run, run)
    with open(os.path.join(run, "summary.json")) as f:
        summary = json.load(f)
    summary["time_to_solve"] = {"env_steps": 32, "wall_s": 1.0}
    with open(os.path.join(run, "summary.json"), "w") as f:
        json.dump(summary, f)
    before = _digest(os.path.join(run, "summary.json")), _digest(os.path.join(run, "checkpoint.npz"))
    capsys.readouterr()
    assert corridor.main(["--resume", run]) == summary
    assert "finished, solved at 32 env steps" in capsys.readouterr().out
    assert before == (_digest(os.path.join(run, "summary.json")), _digest(os.path.join(run, "checkpoint.npz")))


def test_corridor_continuation_with_more_steps_keeps_the_earlier_results(corridor_run, tmp_path):
    import shutil

    from experiments import corridor
    run = str(tmp_path / "run")
    shutil.copytree(corridor_run, run)
    with open(os.path.join(run, "summary.json")) as f:
        first = json.load(f)
    summary = corridor.main(["--resume", run, "--steps", "64", "--no-progress"])
    assert summary["env_steps"] == 64
    with open(os.path.join(run, "summary.json")) as f:
        written = json.load(f)
    (c,) = written["continuations"]
    assert c["from_env_steps"] == 32 and c["to_env_steps"] == 64 and c["total_steps"] == 64
    assert c["before"]["eval"] == first["eval"] and c["before"]["env_steps"] == 32
    steps = [e["env_steps"] for e in written["evaluations"]]
    assert steps[:len(first["evaluations"])] == [e["env_steps"] for e in first["evaluations"]]
    assert steps[-1] == 64
    assert checkpoint.read_meta(os.path.join(run, "checkpoint.npz"))["env_steps"] == 64


def test_a_command_names_itself_only_inside_its_block():
    """A study command called in-process (a test, a notebook) leaves no name behind: a library
    `train()` after it records None, not the command's name."""
    assert resume.current_command() is None
    with resume.command("experiments.corridor"):
        assert resume.current_command() == "experiments.corridor"
        with pytest.raises(RuntimeError):
            with resume.command("experiments.biped"):
                assert resume.current_command() == "experiments.biped"
                raise RuntimeError("the command failed")
        assert resume.current_command() == "experiments.corridor"
    assert resume.current_command() is None
