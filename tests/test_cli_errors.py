"""Every command line: a bad path or value gives one line naming it (and what is valid) on stderr,
exit code 2, no traceback, and nothing is built or compiled first.

The cases run in-process through the same `jaxnav.cli.run` wrapper `python -m ...` uses, with
`jaxnav.make`, `jax.jit` and the benchmarks' worker launch replaced by traps: a case that got as
far as building an env or compiling fails the test. Subprocess runs check the real
`python -m` entry points (rc 2, one line, no traceback; teleop's and the expert's: their own tests).
"""
import pathlib
import subprocess
import sys

import jax
import pytest

import jaxnav
from jaxnav import cli

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture
def paths(tmp_path):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "run").mkdir()  # a directory without a checkpoint
    (tmp_path / "badrun").mkdir()
    (tmp_path / "badrun" / "checkpoint.npz").write_bytes(b"not a zip")
    (tmp_path / "adir").mkdir()
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody>")
    (tmp_path / "sdf.xml").write_text("<sdf version='1.6'><world/></sdf>")
    return tmp_path


@pytest.fixture
def traps(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("built an env or compiled before the input was checked")

    monkeypatch.setattr(jaxnav, "make", boom)
    monkeypatch.setattr(jax, "jit", boom)
    from benchmarks import common
    monkeypatch.setattr(common, "run_worker", boom)
    from benchmarks import dynamic
    monkeypatch.setattr(dynamic, "measure", boom)
    from benchmarks import biped, scaling
    from benchmarks import solve as bsolve
    monkeypatch.setattr(biped, "measure", boom)
    monkeypatch.setattr(scaling, "run_processes", boom)
    monkeypatch.setattr(bsolve, "run_sb3", boom)


def _main(module):
    import importlib
    return importlib.import_module(module).main


def _argv(case, paths):
    return [a.replace("{tmp}", str(paths)) for a in case]


def _fails_with_one_line(capsys, module, argv, *needles):
    with pytest.raises(SystemExit) as ei:
        cli.run(_main(module), argv)
    err = capsys.readouterr().err
    assert ei.value.code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


CASES = [
    # module, argv, words the one line must hold (the value, what is valid)
    ("experiments.corridor", ["--out", "{tmp}/afile"], ["--out", "afile", "existing file", "directory"]),
    ("experiments.corridor", ["--out", "{tmp}/afile/sub"], ["--out", "afile", "is a file"]),
    ("experiments.corridor", ["--resume", "{tmp}/run"], ["--resume", "run", "no checkpoint.npz"]),
    ("experiments.corridor", ["--resume", "{tmp}/missing"], ["--resume", "missing", "no such directory"]),
    ("experiments.corridor", ["--resume", "{tmp}/badrun"], ["--resume", "not a readable checkpoint"]),
    ("experiments.corridor", ["--resume", "{tmp}/afile"], ["--resume", "is a file"]),
    ("experiments.corridor", ["--demos", "{tmp}/nope.mcap"], ["--demos", "nope.mcap", "no such file"]),
    ("experiments.corridor", ["--steps", "0"], ["--steps 0", "> 0"]),
    ("experiments.corridor", ["--steps", "-5"], ["--steps -5", "> 0"]),
    ("experiments.corridor", ["--num-envs", "0"], ["--num-envs 0", "> 0"]),
    ("experiments.corridor", ["--chunk-steps", "0"], ["--chunk-steps 0"]),
    ("experiments.corridor", ["--episode-length", "0"], ["--episode-length 0"]),
    ("experiments.corridor", ["--eval-missions", "0"], ["--eval-missions 0"]),
    ("experiments.corridor", ["--checkpoint-every", "-1"], ["--checkpoint-every -1", ">= 0"]),
    ("experiments.corridor", ["--pretrain-updates", "-1"], ["--pretrain-updates -1", ">= 0"]),
    ("experiments.corridor", ["--pretrain-updates", "100"], ["--pretrain-updates", "--demos"]),
    ("experiments.corridor", ["--steps", "many"], ["--steps", "'many'", "int"]),
    ("experiments.corridor", ["--env", "nope"], ["--env", "'nope'", "corridor", "maze"]),
    ("experiments.corridor", ["--algo", "ppo"], ["--algo", "'ppo'", "td3"]),
    ("experiments.corridor", ["--preset", "warp9"], ["warp9", "parallel"]),
    ("experiments.corridor", ["--world", "{tmp}/nope.xml"], ["--world", "nope.xml", "no such file", "corridor"]),
    ("experiments.corridor", ["--world", "moon"], ["--world moon", "corridor", ".xml"]),
    ("experiments.corridor", ["--set", "foo=1"], ["--set foo=1", "no field 'foo'", "batch_size"]),
    ("experiments.corridor", ["--set", "batch_size"], ["--set batch_size", "KEY=VALUE"]),
    ("experiments.corridor", ["--set", "batch_size=many"], ["--set batch_size=many", "int"]),
    ("experiments.corridor", ["--set", "layer_norm=maybe"], ["layer_norm", "true or false"]),
    ("experiments.corridor", ["--set", "batch_size=0"], ["--set batch_size=0", "batch_size"]),
    ("experiments.corridor", ["--resume", "{tmp}/run", "--set", "tau=0.1"], ["--set with --resume"]),
    ("experiments.corridor", ["--random-starts", "1.5"], ["--random-starts 1.5", "[0, 1]"]),
    ("experiments.corridor", ["--resume", "{tmp}/run", "--random-starts", "0"], ["--random-starts with --resume"]),
    ("experiments.corridor", ["--world", "{tmp}/broken.xml"], ["--world", "broken.xml", "not a readable MJCF"]),
    ("experiments.corridor", ["--world", "{tmp}/sdf.xml"], ["--world", "sdf.xml", "<mujoco>", "<sdf>"]),
    ("experiments.corridor", ["--robot", "r2d2"], ["--robot r2d2", "burger", "waffle_pi"]),
    ("experiments.corridor", ["--demo-replay", "fancy", "--demos", "{tmp}/afile"], ["fancy", "hrse"]),
    ("experiments.corridor", ["--compare", "--steps", "0"], ["--steps 0"]),
    ("experiments.corridor", ["--compare", "--out", "{tmp}/afile"], ["--out", "existing file"]),
    ("experiments.corridor", ["--compare", "--demos", "{tmp}/nope.mat"], ["--demos", "nope.mat", "no such file"]),
    ("experiments.corridor", ["--compare", "--world", "moon"], ["--world moon", "corridor"]),
    ("experiments.corridor", ["--compare", "--robot", "r2d2"], ["--robot r2d2", "burger"]),
    ("experiments.compare", ["--num-envs", "0"], ["--num-envs 0"]),
    ("experiments.compare", ["--lr", "-1"], ["--lr -1.0", "> 0"]),
    ("experiments.compare", ["--seeds", "1", "1"], ["seed", "[1, 1]"]),
    ("experiments.compare", ["--env", "nope"], ["--env", "'nope'", "corridor"]),
    ("jaxnav.demos.teleop", ["--out", "{tmp}/adir"], ["--out", "adir", "is a directory", ".mcap"]),
    ("jaxnav.demos.teleop", ["--out", "{tmp}/me.txt"], ["--out", "me.txt", "*.mcap"]),
    ("jaxnav.demos.teleop", ["--out", "{tmp}/afile/me.mcap"], ["--out", "afile", "is a file"]),
    ("jaxnav.demos.teleop", ["--env", "nope", "--out", "{tmp}/x.mcap"], ["--env", "'nope'", "corridor"]),
    ("jaxnav.demos.teleop", [], ["--out", "required"]),
    ("jaxnav.demos.expert", ["--episodes", "0"], ["--episodes 0", "> 0"]),
    ("jaxnav.demos.expert", ["--max-steps", "0"], ["--max-steps 0"]),
    ("jaxnav.demos.expert", ["--out", "{tmp}/adir"], ["--out", "is a directory"]),
    ("jaxnav.demos.expert", ["--env", "nope"], ["--env", "'nope'"]),
    ("jaxnav.demos.mat", ["{tmp}/nope.mat", "{tmp}/out.mcap"], ["nope.mat"]),
    ("jaxnav.demos.mat", ["{tmp}/afile", "{tmp}/adir"], ["adir", "is a directory"]),
    ("jaxnav.demos.mat", ["{tmp}/afile", "{tmp}/out.txt"], ["out.txt", ".mcap"]),
    ("jaxnav.demos.mat", ["{tmp}/afile"], ["dst", "required"]),
    ("benchmarks.throughput", ["--out", "{tmp}/afile"], ["--out", "afile", "existing file"]),
    ("benchmarks.throughput", ["--quick", "--only", "jax,gpu"], ["--only", "gpu", "native"]),
    ("benchmarks.throughput", ["--repeats", "0"], ["--repeats 0"]),
    ("benchmarks.throughput", ["--name", "a/b"], ["--name", "a/b"]),
    ("benchmarks.dynamic", ["--physics", "warp"], ["--physics", "warp", "mjx", "native"]),
    ("benchmarks.dynamic", ["--envs", "1,0"], ["--envs", "[0]"]),
    ("benchmarks.dynamic", ["--envs", "1,x"], ["--envs", "'1,x'", "integers"]),
    ("benchmarks.dynamic", ["--out", "{tmp}/afile"], ["--out", "existing file"]),
    ("benchmarks.training", ["--out", "{tmp}/afile"], ["--out", "existing file"]),
    ("experiments.solve", ["--out", "{tmp}/afile"], ["--out", "afile", "existing file", "directory"]),
    ("experiments.solve", ["--num-envs", "0"], ["--num-envs 0", "> 0"]),
    ("experiments.solve", ["--steps", "-1"], ["--steps -1", "> 0"]),
    ("experiments.solve", ["--eval-every", "0"], ["--eval-every 0"]),
    ("experiments.solve", ["--seeds", "1", "1"], ["--seeds 1 1", "distinct"]),
    ("experiments.solve", ["--demo-fraction", "1.5"], ["--demo-fraction 1.5", "[0, 1]"]),
    ("experiments.solve", ["--no-demos", "--only-demos"], ["--no-demos", "--only-demos"]),
    ("experiments.solve", ["--demos", "{tmp}/nope.mat"], ["--demos", "nope.mat", "no such file"]),
    ("experiments.solve", ["--from-runs", "{tmp}/missing", "--out", "{tmp}/o"], ["--from-runs", "missing", "no such"]),
    ("experiments.solve", ["--from-runs", "{tmp}/adir", "--out", "{tmp}/o"], ["--from-runs", "adir", "metrics.csv"]),
    ("experiments.solve", ["--from-runs", "{tmp}/adir"], ["--from-runs", "--out"]),
    ("experiments.solve", ["--merge", "{tmp}/adir", "--out", "{tmp}/o"], ["--merge", "adir", "solve.json"]),
    ("experiments.solve", ["--env", "nope"], ["--env", "'nope'", "corridor"]),
    ("experiments.solve", ["--set", "nope=1"], ["--set nope=1", "no field 'nope'"]),
    ("experiments.solve", ["--demo-replay", "warp"], ["--demo-replay warp", "hrse", "mixed"]),
    ("experiments.solve", ["--bc-weight", "-1"], ["--bc-weight -1.0", ">= 0"]),
    ("experiments.solve", ["--algo", "ppo"], ["--algo", "'ppo'", "ddpg"]),
    ("experiments.solve", ["--algo", "td3", "--demo-replay", "hrse"], ["--demo-replay hrse", "n_step", "--set n_step=1"]),
    ("experiments.biped", ["--out", "{tmp}/afile"], ["--out", "afile", "existing file"]),
    ("experiments.biped", ["--steps", "0"], ["--steps 0", "> 0"]),
    ("experiments.biped", ["--num-envs", "-2"], ["--num-envs -2", "> 0"]),
    ("experiments.biped", ["--evals", "0"], ["--evals 0"]),
    ("experiments.biped", ["--test-steps", "0"], ["--test-steps 0"]),
    ("experiments.biped", ["--push", "-1"], ["--push -1.0", ">= 0"]),
    ("experiments.biped", ["--resume", "{tmp}/run"], ["--resume", "run", "no checkpoint.npz"]),
    ("experiments.biped", ["--resume", "{tmp}/missing"], ["--resume", "missing", "no such directory"]),
    ("experiments.biped", ["--physics", "warp"], ["--physics", "'warp'", "native", "mjx"]),
    ("experiments.robotis", ["--out", "{tmp}/afile"], ["--out", "afile", "existing file"]),
    ("experiments.robotis", ["--steps", "0"], ["--steps 0", "> 0"]),
    ("experiments.robotis", ["--eval-missions", "0"], ["--eval-missions 0"]),
    ("experiments.robotis", ["--stage", "5"], ["--stage 5", "[1, 2, 3, 4]"]),
    ("experiments.robotis", ["--algo", "td3"], ["--algo 'td3'", "dqn", "qrdqn"]),
    ("experiments.robotis", ["--stage", "2", "--obstacle-rotation", "0.25"],
     ["--obstacle-rotation 0.25: stage 2's obstacles do not rotate", "stage 3"]),
    ("experiments.robotis", ["--stage", "3", "--obstacle-rotation", "-1"], ["--obstacle-rotation -1.0: must be >= 0"]),
    ("experiments.robotis_reachability", ["--stage", "4", "--obstacle-rotation", "0.5"],
     ["--obstacle-rotation 0.5: stage 4's obstacles do not rotate"]),
    ("experiments.robotis", ["--preset", "warp9"], ["--preset 'warp9'", "robotis"]),
    ("experiments.robotis", ["--seeds", "0", "0"], ["--seeds", "distinct"]),
    ("experiments.robotis", ["--stage", "4", "--demos", "search"], ["--demos search", "stage 4"]),
    ("experiments.robotis", ["--stage", "3", "--demos", "search", "--demo-fraction", "1.5"], ["--demo-fraction 1.5"]),
    ("experiments.robotis", ["--stage", "3", "--demos", "search", "--demo-search", "0.05", "2", "100", "0"],
     ["--demo-search", "YAW_BINS >= 4"]),
    ("experiments.reward_shaping", ["--out", "{tmp}/afile"], ["--out", "afile", "existing file"]),
    ("experiments.reward_shaping", ["--num-envs", "0"], ["--num-envs 0", "> 0"]),
    ("experiments.reward_shaping", ["--chunk-steps", "-3"], ["--chunk-steps -3"]),
    ("experiments.reward_shaping", ["--rewards", "shaped"], ["--rewards 'shaped'", "negative", "positive"]),
    ("experiments.reward_shaping", ["--steps", "x"], ["--steps", "'x'", "int"]),
    ("benchmarks.scaling", ["--out", "{tmp}/afile"], ["--out", "afile", "existing file"]),
    ("benchmarks.scaling", ["--num-envs", "0"], ["--num-envs 0", "> 0"]),
    ("benchmarks.scaling", ["--devices", "1,x"], ["--devices", "'1,x'", "integers"]),
    ("benchmarks.scaling", ["--devices", "0"], ["--devices", "[0]"]),
    ("benchmarks.scaling", ["--num-envs", "5"], ["--num-envs 5", "multiple"]),
    ("benchmarks.scaling", ["--draws", "fast"], ["--draws", "fast", "exact", "table"]),
    ("benchmarks.scaling", ["--partitions", "pmap"], ["--partitions", "pmap", "gspmd", "shard_map"]),
    ("benchmarks.scaling", ["--kinds", "env,learner"], ["--kinds", "learner", "update", "train"]),
    ("benchmarks.scaling", ["--name", "a/b"], ["--name", "a/b"]),
    ("benchmarks.biped", ["--out", "{tmp}/afile/prefix"], ["--out", "afile", "is a file"]),
    ("benchmarks.biped", ["--envs", "1,x"], ["--envs", "'1,x'", "integers"]),
    ("benchmarks.biped", ["--mjx-envs", "0"], ["--mjx-envs", "[0]"]),
    ("benchmarks.biped", ["--row-timeout", "0"], ["--row-timeout 0.0", "> 0"]),
    ("benchmarks.discrete", ["--out", "{tmp}/afile"], ["--out", "afile", "existing file"]),
    ("benchmarks.discrete", ["--budget", "0"], ["--budget 0.0", "> 0"]),
    ("benchmarks.discrete", ["--tasks", "moon"], ["--tasks", "'moon'"]),
    ("benchmarks.discrete", ["--name", "a/b"], ["--name", "a/b"]),
    ("benchmarks.study_scale", ["--runs", "1,0"], ["--runs 1,0", ">= 1"]),
    ("benchmarks.study_scale", ["--seeds", "0"], ["--seeds 0", "> 0"]),
    ("benchmarks.study_scale", ["--name", "a/b"], ["--name", "a/b"]),
    ("benchmarks.solve", ["--out", "{tmp}/afile"], ["--out", "afile", "existing file"]),
    ("benchmarks.solve", ["--jaxnav", "{tmp}/nope.json"], ["--jaxnav", "nope.json", "no such file"]),
    ("benchmarks.solve", ["--jaxnav", "{tmp}/adir"], ["--jaxnav", "adir", "is a directory"]),
    ("benchmarks.solve", ["--budget-s", "-5"], ["--budget-s -5.0", "> 0"]),
    ("benchmarks.solve", ["--num-envs", "0"], ["--num-envs 0", "> 0"]),
    ("benchmarks.solve", ["--sb3-only"], ["--sb3-only", "--budget-s"]),
    ("benchmarks.solve", ["--reuse-sb3", "--out", "{tmp}/adir"], ["--reuse-sb3", "--sb3-only"]),
]


@pytest.mark.parametrize("module,argv,needles", CASES, ids=[f"{m.split('.')[-1]} {' '.join(a)}" for m, a, _ in CASES])
def test_bad_input_is_one_line_exit_2_before_anything_compiles(module, argv, needles, paths, traps, capsys):
    _fails_with_one_line(capsys, module, _argv(argv, paths), *needles)


def test_teleop_refuses_to_overwrite_a_recording(paths, traps, capsys):
    (paths / "me.mcap").write_bytes(b"recorded")
    _fails_with_one_line(capsys, "jaxnav.demos.teleop", ["--out", str(paths / "me.mcap")], "exists", "--force")
    assert (paths / "me.mcap").read_bytes() == b"recorded"


def test_env_overrides_are_checked_like_jaxnav_make(paths):
    """--world / --robot go through the env's config checks (the ones jaxnav.make runs)."""
    assert cli.env_overrides("corridor", world=None, robot=None) == {}
    assert cli.env_overrides("corridor", world="maze", robot="burger") == {"world": "maze", "robot": "burger"}
    world = paths / "mine.xml"
    world.write_text("<mujoco/>")
    got = cli.env_overrides("corridor", world=str(world))
    assert got["world"] == str(world.resolve())   # absolute: a resumed run finds it from anywhere
    with pytest.raises(ValueError, match="robot='r2d2' is not valid"):
        jaxnav.default_config("corridor").__class__(robot="r2d2")   # the same check, in the Python API


@pytest.mark.parametrize("cmd", [
    ["experiments.corridor", "--out", "{tmp}/afile"],
    ["benchmarks.throughput", "--quick", "--out", "{tmp}/afile"],
    ["experiments.solve", "--out", "{tmp}/afile"],
    ["benchmarks.scaling", "--out", "{tmp}/afile"],
])
def test_real_entry_points_exit_2_with_one_line(cmd, paths):
    proc = subprocess.run([sys.executable, "-m", *_argv(cmd, paths)], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert proc.stderr.startswith("error: --out ")


class _Built(Exception):
    pass


@pytest.mark.parametrize("argv", [[], ["--compare"]])
def test_world_and_robot_reach_jaxnav_make(argv, paths, monkeypatch):
    """A valid --world / --robot is what the experiment builds its env with."""
    seen = []

    def record(name, **kw):
        seen.append((name, kw))
        raise _Built

    monkeypatch.setattr(jaxnav, "make", record)
    world = paths / "mine.xml"
    world.write_text("<mujoco/>")
    demos = ["--demos", str(paths / "afile")] if argv else []
    from experiments import corridor
    with pytest.raises(_Built):
        corridor.main(argv + ["--world", str(world), "--robot", "burger", "--out", str(paths / "o")] + demos)
    assert seen == [("corridor", {"world": str(world.resolve()), "robot": "burger"})]


def test_compare_finds_the_study_data_through_jaxnav_shared(monkeypatch, tmp_path):
    from experiments import compare
    monkeypatch.delenv("JAXNAV_HUMAN_DATA", raising=False)
    monkeypatch.setenv("JAXNAV_SHARED", str(tmp_path))
    assert compare.default_demo_path() == str(tmp_path / "data" / "hrse" / "human_data_1000.mat")
    monkeypatch.setenv("JAXNAV_HUMAN_DATA", str(tmp_path / "mine.mat"))
    assert compare.default_demo_path() == str(tmp_path / "mine.mat")


def test_agent_overrides_are_typed_like_the_preset():
    over = cli.agent_overrides("td3", "parallel_nstep", ["batch_size=256", "actor_lr=1e-3", "layer_norm=false",
                                                        "actor_hidden=64,64", "noise=ou"])
    assert over == {"batch_size": 256, "actor_lr": 1e-3, "layer_norm": False, "actor_hidden": (64, 64),
                    "noise": "ou"}
    assert type(over["batch_size"]) is int and type(over["actor_lr"]) is float
    assert cli.agent_overrides("td3", "parallel_nstep", None) == {}
    # a tuple of numbers takes floats too (the noise's per-dimension scale), and empty is ()
    assert cli.agent_overrides("td3", "parallel", ["noise_scale=1,0.25"]) == {"noise_scale": (1, 0.25)}
    assert cli.agent_overrides("td3", "parallel", ["noise_scale="]) == {"noise_scale": ()}
