"""Every `python -m` command answers --help at once: nothing built (the native library), nothing
compiled, nothing written; and the console scripts of pyproject [project.scripts] resolve to callables
that run those commands."""
import concurrent.futures
import importlib
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAIN = re.compile(r"^if __name__ == ['\"]__main__['\"]:", re.M)


def commands() -> list[str]:
    """The modules with a `python -m` entry (an `if __name__ == "__main__":` line of their own)."""
    out = []
    for folder in ("jaxnav", "experiments", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            if MAIN.search(path.read_text()):
                out.append(".".join(path.relative_to(ROOT).with_suffix("").parts))
    return out


def test_the_command_list_is_complete():
    found = commands()
    for name in ("experiments.corridor", "experiments.biped", "experiments.robotis", "experiments.reward_shaping",
                 "jaxnav.teleop", "jaxnav.sim.native", "jaxnav.demos.mat", "benchmarks.throughput"):
        assert name in found
    assert "jaxnav.cli" not in found  # its docstring's example is not an entry


HELP_LINES = 42   # at 80 columns


def _help(module: str, tmp: Path) -> tuple[str, subprocess.CompletedProcess]:
    work, cache = tmp / module / "cwd", tmp / module / "cache"
    work.mkdir(parents=True)
    cache.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_LOG_COMPILES="1", JAXNAV_CACHE_DIR=str(cache),
               XDG_CACHE_HOME=str(cache), JAXNAV_COMPILE_CACHE="off", JAX_PLATFORMS="cpu", COLUMNS="80")
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    r = subprocess.run([sys.executable, "-m", module, "--help"], cwd=work, env=env, capture_output=True,
                       text=True, timeout=180, stdin=subprocess.DEVNULL)
    return module, r


def test_help_builds_compiles_and_writes_nothing(tmp_path):
    with concurrent.futures.ThreadPoolExecutor(3) as pool:
        results = list(pool.map(lambda m: _help(m, tmp_path), commands()))
    bad = []
    for module, r in results:
        written = [str(p.relative_to(tmp_path)) for p in (tmp_path / module).rglob("*") if p.is_file()]
        compiled = [line for line in r.stderr.splitlines() if "ompil" in line]  # JAX_LOG_COMPILES lines
        if r.returncode != 0 or "usage:" not in r.stdout or compiled or written or "Traceback" in r.stderr:
            bad.append(f"{module}: rc {r.returncode}, usage {'usage:' in r.stdout}, compiled {compiled[:2]}, "
                       f"wrote {written[:3]}, stderr {r.stderr[-300:]!r}")
        elif len(r.stdout.splitlines()) > HELP_LINES:   # examples first, the rest behind --help-all
            bad.append(f"{module}: --help is {len(r.stdout.splitlines())} lines (at most {HELP_LINES})")
    assert not bad, "\n".join(bad)


def scripts() -> dict:
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["project"]["scripts"]


def test_console_scripts_resolve_to_callables():
    table = scripts()
    for name in ("jaxnav-corridor", "jaxnav-biped", "jaxnav-robotis", "jaxnav-reward-shaping", "jaxnav-teleop"):
        assert name in table
    from jaxnav import scripts as jscripts
    for name, target in table.items():
        module, _, attr = target.partition(":")
        fn = getattr(importlib.import_module(module), attr)
        assert callable(fn), target
        if module == "jaxnav.scripts":  # the command it runs exists and has a main(argv)
            assert callable(importlib.import_module(jscripts.COMMANDS[name]).main)


@pytest.mark.parametrize("name", ["jaxnav-corridor", "jaxnav-teleop"])
def test_console_script_runs_its_command(name, monkeypatch, capsys):
    module, _, attr = scripts()[name].partition(":")
    monkeypatch.setattr(sys, "argv", [name, "--help"])
    monkeypatch.setenv("JAXNAV_COMPILE_CACHE", "off")
    with pytest.raises(SystemExit) as e:
        getattr(importlib.import_module(module), attr)()
    assert e.value.code == 0 and "usage:" in capsys.readouterr().out
    monkeypatch.setattr(sys, "argv", [name, "--no-such-flag"])
    with pytest.raises(SystemExit) as e:
        getattr(importlib.import_module(module), attr)()
    err = capsys.readouterr().err
    assert e.value.code == 2 and " error: " in err and len(err.strip().splitlines()) == 1
