"""jaxnav.cli's persistent compilation cache: where it lives, how it is turned off, and that a run served
from it gives the numbers of a compiled one."""
import csv
import os
import subprocess
import sys

from jaxnav import cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# JAX's cache settings in the environment (the suite's session cache, tests/conftest.py): left out of the
# subprocesses here, whose subject is the commands' own cache
JAX_CACHE_SETTINGS = ("JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE")


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv(cli.CACHE_ENV, raising=False)
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cli.compile_cache_dir() == os.path.join(str(tmp_path), "jaxnav", "xla")
    monkeypatch.setenv(cli.CACHE_ENV, str(tmp_path / "mine"))
    assert cli.compile_cache_dir() == str(tmp_path / "mine")
    for off in ("off", "", "0", "OFF", "false"):
        monkeypatch.setenv(cli.CACHE_ENV, off)
        assert cli.compile_cache_dir() is None
        assert cli.use_compile_cache() is None


def test_user_jax_cache_setting_wins(monkeypatch, tmp_path):
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax-own"))
    monkeypatch.setenv(cli.CACHE_ENV, str(tmp_path / "ours"))
    assert cli.use_compile_cache() == str(tmp_path / "jax-own")
    assert not (tmp_path / "ours").exists()


def _min_compile_time(**overrides) -> float:
    """JAX's minimum compile time for a cache entry once `use_compile_cache` ran (before jax's import,
    as in a command), in a fresh interpreter: this environment without any JAX cache settings, plus
    `overrides`."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(JAX_CACHE_SETTINGS)}
    env.update(overrides)
    code = ("from jaxnav import cli; cli.use_compile_cache(); import jax; "
            "print(jax.config.jax_persistent_cache_min_compile_time_secs)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=300, check=True).stdout
    return float(out.split()[-1])


def test_cache_keeps_short_compiles_unless_the_user_says_otherwise(tmp_path):
    """Start-up is mostly eager ops of under a second to compile, which JAX's default (1 s) leaves out."""
    cache = {cli.CACHE_ENV: str(tmp_path / "xla")}
    assert _min_compile_time(**cache) == 0.0
    assert _min_compile_time(**cache, **{cli.MIN_TIME_ENV: "2.5"}) == 2.5


def _rows(path):
    timing = {"wall_s", "steps_per_s", "eval_s", "eval_elapsed_s"}
    with open(path) as f:
        return [{k: v for k, v in r.items() if k not in timing} for r in csv.DictReader(f)]


def test_second_run_is_served_from_the_cache_with_the_same_numbers(tmp_path):
    """Two runs of the corridor command with one cache directory: the first fills it, the second finds
    every entry there (no new file) and trains to the same metrics, bit for bit."""
    cache = tmp_path / "xla"
    env = {k: v for k, v in os.environ.items() if not k.startswith(JAX_CACHE_SETTINGS)}  # the suite's own cache
    env[cli.CACHE_ENV] = str(cache)
    listings = []
    for run in ("first", "second"):
        proc = subprocess.run([sys.executable, "-m", "experiments.corridor", "--num-envs", "16", "--steps", "3200",
                               "--chunk-steps", "100", "--eval-missions", "2", "--eval-steps", "50",
                               "--no-until-solved", "--no-progress", "--out", str(tmp_path / run)],
                              cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        listings.append(sorted(os.listdir(cache)))
    assert any(name.startswith("jit_chunk") for name in listings[0]), listings[0]
    assert listings[1] == listings[0]
    first, second = _rows(tmp_path / "first" / "metrics.csv"), _rows(tmp_path / "second" / "metrics.csv")
    assert len(first) == 2 and first == second
