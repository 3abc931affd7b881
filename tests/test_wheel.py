"""The built wheel carries the models and runs outside the checkout.

Builds the wheel from a copy of the sources, installs it (no dependencies) into a fresh
venv whose only other packages are the ones this interpreter already has (a .pth line:
nothing is downloaded, and the checkout's editable install is not on that venv's path),
then from another directory builds `jaxnav.make('corridor')`, steps it once and runs
`python -m experiments.corridor --help`.
"""
import os
import pathlib
import shutil
import site
import subprocess
import sys
import time
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
_SKIP = shutil.ignore_patterns(".git", ".venv", "venv", "runs", "build", "dist", "__pycache__", "*.egg-info",
                               ".pytest_cache", "out")

PROBE = """
import json, jax, jax.numpy as jnp, jaxnav
from jaxnav.sim import mjcf
env = jaxnav.make("corridor")
state = jax.jit(env.step)(jax.jit(env.reset)(jax.random.PRNGKey(0)), jnp.array([0.0, 1.0]))
print(json.dumps({"jaxnav": jaxnav.__file__, "models": str(mjcf.models_dir()), "obs": list(state.obs.shape),
                  "reward": float(state.reward), "envs": jaxnav.list_envs()}))
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    t0 = time.perf_counter()
    tmp = tmp_path_factory.mktemp("wheel")
    src, dist, venv = tmp / "src", tmp / "dist", tmp / "venv"
    shutil.copytree(ROOT, src, ignore=_SKIP)
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(src)],
                           capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-2000:] + build.stderr[-2000:]
    (wheel,) = dist.glob("jaxnav-*.whl")
    t_build = time.perf_counter() - t0
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    # the dependencies: this interpreter's site-packages, after the new venv's own
    (pathlib.Path(purelib) / "deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    inst = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
                           "--no-index", "-q", str(wheel)], capture_output=True, text=True, timeout=600)
    assert inst.returncode == 0, inst.stdout[-2000:] + inst.stderr[-2000:]
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "JAXNAV_MODELS")}
    t_install = time.perf_counter() - t0
    return dict(wheel=wheel, python=python, purelib=pathlib.Path(purelib), cwd=elsewhere, env=env,
                t_build=t_build, t_install=t_install, t0=t0)


def test_wheel_holds_every_package_and_model(installed):
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    for init in (ROOT / "jaxnav").rglob("__init__.py"):
        rel = init.relative_to(ROOT).as_posix()
        assert rel in names, f"{rel} is not in the wheel: list its package in pyproject.toml"
    models = sorted(p.relative_to(ROOT / "models").as_posix() for p in (ROOT / "models").glob("*/*.xml"))
    assert models and all(f"jaxnav/models/{m}" in names for m in models)
    assert "experiments/corridor.py" in names and "experiments/compare.py" in names
    assert "jaxnav/sim/_native_ffi.cc" in names  # the native FFI source, compiled on first use


def test_installed_wheel_makes_and_steps_the_corridor_outside_the_checkout(installed):
    import json

    r = subprocess.run([str(installed["python"]), "-c", PROBE], cwd=installed["cwd"], env=installed["env"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    purelib = str(installed["purelib"])
    assert got["jaxnav"].startswith(purelib), got  # the installed copy, not the checkout
    assert got["models"] == os.path.join(purelib, "jaxnav", "models")
    assert got["obs"] == [28] and got["reward"] == got["reward"] and "corridor" in got["envs"]
    print(f"\nwheel probe done at {time.perf_counter() - installed['t0']:.1f} s")


def test_installed_experiment_cli_answers_help(installed):
    r = subprocess.run([str(installed["python"]), "-m", "experiments.corridor", "--help"], cwd=installed["cwd"],
                       env=installed["env"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "usage: python -m experiments.corridor" in r.stdout and "--env" in r.stdout
    print(f"\nwheel test: build {installed['t_build']:.1f} s, install {installed['t_install'] - installed['t_build']:.1f} s, "
          f"all {time.perf_counter() - installed['t0']:.1f} s")
