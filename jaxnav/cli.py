"""What every command line shares: one-line errors with exit code 2, and the checks of paths
and values that run right after parsing, before any env is built or anything compiles.

    p = cli.ArgumentParser(prog="python -m experiments.corridor")   # argparse errors: one line
    args = p.parse_args(argv)
    cli.check(args, positive=("steps", "num_envs"), out_dir="out", resume="resume", files=("demos",))

    if __name__ == "__main__":
        cli.run(main)          # a ValueError (or a missing file) becomes `error: ...`, exit 2

Each message names the flag, the value given and what would be valid. `check` skips flags
left at None (not given, no default).
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Callable, Iterable, Optional

USAGE_EXIT = 2


class UsageError(ValueError):
    """A bad command-line value; `run` prints it as one line and exits 2."""


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def one_line(msg) -> str:
    return " ".join(str(msg).split())


class ArgumentParser(argparse.ArgumentParser):
    """argparse with its errors on one line (`prog: error: ...; see --help`), exit code 2."""

    def error(self, message):  # noqa: D401 - argparse's hook
        self.exit(USAGE_EXIT, f"{self.prog}: error: {one_line(message)} (see --help)\n")


def brief_help(parser: argparse.ArgumentParser, argv, keep: tuple[str, ...], doc: str) -> None:
    """--help shows the command's summary, its examples and the options in `keep` (dests); --help-all
    every option and the whole `doc`. Call it after the last add_argument. (The summary and the
    examples are `doc`'s first two paragraphs.)"""
    parser.add_argument("--help-all", action="help", help="every option and the details")
    if "--help-all" in (sys.argv[1:] if argv is None else argv):
        parser.description = doc
        return
    parser.description = "\n\n".join(doc.strip().split("\n\n")[:2]) + "\n\n--help-all: every option and the details."
    for action in parser._actions:
        if action.dest not in keep + ("help", "help_all") and action.option_strings:
            action.help = argparse.SUPPRESS


def fail(msg) -> None:
    print(f"error: {one_line(msg)}", file=sys.stderr)
    sys.exit(USAGE_EXIT)


CACHE_ENV = "JAXNAV_COMPILE_CACHE"
MIN_TIME_ENV = "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"


def compile_cache_dir() -> str | None:
    """Where the commands keep XLA's compiled functions between runs: $JAXNAV_COMPILE_CACHE (``off``
    or empty: no cache), else $XDG_CACHE_HOME/jaxnav/xla (~/.cache/jaxnav/xla)."""
    chosen = os.environ.get(CACHE_ENV)
    if chosen is not None:
        return None if chosen.strip().lower() in ("", "0", "off", "no", "false") else chosen
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxnav", "xla")


def use_compile_cache() -> str | None:
    """Turn on JAX's persistent compilation cache at `compile_cache_dir()` (unless the user set
    JAX_COMPILATION_CACHE_DIR): a second run of the same command loads its compiled chunk instead of
    compiling it again, and the eager ops that build its first carry with it (JAX's minimum compile
    time for an entry is set to 0 unless the user set one; README "Compile cache"). A cached
    executable is the compiled one, so the numbers are the same bit for bit (tests/test_cli.py).
    Returns the directory in use (None: off)."""
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return os.environ["JAX_COMPILATION_CACHE_DIR"]
    path = compile_cache_dir()
    if path is None:
        return None
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:  # a read-only home: run without the cache rather than fail
        return None
    # JAX caches only compiles of over a second by default, but start-up is ~200 compiles of eager
    # ops of 10-400 ms each (building the first carry op by op): cached too, a warm start is ~8 s
    # shorter (README "Compile cache"). A user's own JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS wins.
    keep_short = MIN_TIME_ENV not in os.environ  # else JAX reads the user's value itself
    if "jax" in sys.modules:  # already imported (by the command's module): set it live
        sys.modules["jax"].config.update("jax_compilation_cache_dir", path)
        if keep_short:
            sys.modules["jax"].config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    else:  # read when jax is first imported; importing it here would slow every --help
        os.environ["JAX_COMPILATION_CACHE_DIR"] = path
        if keep_short:
            os.environ[MIN_TIME_ENV] = "0"
    return path


def run(main: Callable, argv=None) -> None:
    """Call `main(argv)` and exit: 0 (or main's int), or 2 with one line for a bad input
    (ValueError, including jaxnav's demo-file errors, or a missing file). The persistent
    compilation cache is on for the call (`use_compile_cache`)."""
    use_compile_cache()
    try:
        rc = main(argv)
    except (ValueError, FileNotFoundError) as e:
        fail(e)
    sys.exit(rc if isinstance(rc, int) else 0)


# ------------------------------------------------------------------------ the checks

def _nearest_existing(path: str) -> str:
    p = os.path.abspath(path)
    while not os.path.exists(p):
        parent = os.path.dirname(p)
        if parent == p:
            break
        p = parent
    return p


def _creatable(flag: str, path: str, what: str) -> None:
    """Every existing ancestor of `path` is a writable directory."""
    anc = _nearest_existing(os.path.dirname(os.path.abspath(path)) or ".")
    if not os.path.isdir(anc):
        raise UsageError(f"{flag} {path}: {anc} is a file, so the {what} cannot be created there")
    if not os.access(anc, os.W_OK):
        raise UsageError(f"{flag} {path}: {anc} is not writable; choose a {what} you can write to")


def check_out_dir(path: str, flag: str = "--out") -> None:
    """A directory to write into: missing (created) or an existing directory, never a file."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise UsageError(f"{flag} {path}: is an existing file; give a directory "
                         f"(created if missing), e.g. {path}.d")
    if os.path.isdir(path):
        if not os.access(path, os.W_OK):
            raise UsageError(f"{flag} {path}: directory is not writable")
        return
    _creatable(flag, path, "directory")


def check_out_file(path: str, flag: str = "--out", suffix: Optional[str] = None) -> None:
    """A file to write: not a directory, its folder creatable, named `*suffix` where given."""
    if os.path.isdir(path):
        example = os.path.join(path, "recording" + (suffix or ""))
        raise UsageError(f"{flag} {path}: is a directory; give a file name, e.g. {example}")
    if suffix and not path.lower().endswith(suffix):
        raise UsageError(f"{flag} {path}: name the file *{suffix}")
    _creatable(flag, path, "file")


def check_resume(path: str, flag: str = "--resume") -> None:
    """A run directory holding a readable checkpoint."""
    from jaxnav.trainer import checkpoint, resume

    if not os.path.exists(path):
        raise UsageError(f"{flag} {path}: no such directory; give a run directory "
                         f"(e.g. {resume.example_run_dir()}) that holds {checkpoint.CHECKPOINT}")
    if not os.path.isdir(path):
        raise UsageError(f"{flag} {path}: is a file; give the run directory that holds it")
    ckpt = os.path.join(path, checkpoint.CHECKPOINT)
    if not os.path.isfile(ckpt):
        raise UsageError(f"{flag} {path}: no {checkpoint.CHECKPOINT} there (a run writes one at its "
                         "first checkpoint; start a new run with --out instead)")
    try:
        checkpoint.read_meta(ckpt)
    except Exception as e:  # noqa: BLE001 - any unreadable file is the same user error
        raise UsageError(f"{flag} {path}: {checkpoint.CHECKPOINT} is not a readable checkpoint "
                         f"({type(e).__name__}: {one_line(e)})") from None


def check_inputs(paths: Iterable[str], flag: str, dirs_ok: bool = True) -> None:
    """Input files (or, with dirs_ok, folders) that exist."""
    for p in paths:
        if not os.path.exists(p):
            raise UsageError(f"{flag} {p}: no such file" + (" or directory" if dirs_ok else ""))
        if os.path.isdir(p) and not dirs_ok:
            raise UsageError(f"{flag} {p}: is a directory; give a file")


def check_positive(name: str, value, flag: Optional[str] = None, allow_zero: bool = False) -> None:
    """value > 0 (or >= 0 with allow_zero); None passes (not given)."""
    if value is None:
        return
    if not (value >= 0 if allow_zero else value > 0):
        raise UsageError(f"{flag or _flag(name)} {value}: must be " + (">= 0" if allow_zero else "> 0"))


def check_world(value: str, flag: str = "--world") -> None:
    """A study world name or an MJCF file, as `jaxnav.make(..., world=...)` takes it."""
    from jaxnav.sim import mjcf

    try:
        mjcf.world_path(value)
    except FileNotFoundError:
        known = sorted(q.stem for q in (mjcf.models_dir() / "worlds").glob("*.xml"))
        raise UsageError(f"{flag} {value}: no such file; use one of {known} or a path to an "
                         "MJCF .xml file") from None
    except ValueError as e:
        raise UsageError(f"{flag} {value}: {e}") from None
    if str(value).endswith(".xml"):
        import xml.etree.ElementTree as ET
        try:
            root = ET.parse(value).getroot()
        except (ET.ParseError, OSError) as e:
            raise UsageError(f"{flag} {value}: not a readable MJCF file ({one_line(e)})") from None
        if root.tag != "mujoco":
            raise UsageError(f"{flag} {value}: an MJCF file's root element is <mujoco>, this one's is <{root.tag}>")


def env_overrides(env: str, **overrides) -> dict:
    """The overrides given (None dropped), checked against `env`'s config as `jaxnav.make`
    checks them, without building the env (nothing compiles)."""
    import jaxnav
    from jaxnav import envs

    given = {k: v for k, v in overrides.items() if v is not None}
    if "world" in given:
        check_world(given["world"])
        if str(given["world"]).endswith(".xml"):  # a file: still found from another directory (resume)
            given["world"] = os.path.abspath(given["world"])
    if given:
        cfg = jaxnav.default_config(env)
        if isinstance(cfg, dict):
            envs._check_kwargs(envs._resolve(envs._entry(env).factory), {**cfg, **given}, env)
        else:
            try:
                envs._apply(cfg, given, env)
            except ValueError as e:
                bad = ", ".join(f"{_flag(k)} {v}" for k, v in given.items())
                raise UsageError(f"{bad}: {e}") from None
    return given


def check(args, positive: Iterable[str] = (), nonnegative: Iterable[str] = (),
          out_dir: Optional[str] = None, out_file: Optional[str] = None, out_suffix: Optional[str] = None,
          resume: Optional[str] = None, files: Iterable[str] = ()) -> None:
    """The usual checks of a parsed namespace, by attribute name (flags are `--name-with-dashes`)."""
    g = lambda k: getattr(args, k, None)  # noqa: E731
    for k in positive:
        check_positive(k, g(k))
    for k in nonnegative:
        check_positive(k, g(k), allow_zero=True)
    if resume and g(resume):
        check_resume(g(resume), _flag(resume))
    if out_dir and g(out_dir):
        check_out_dir(g(out_dir), _flag(out_dir))
    if out_file and g(out_file):
        check_out_file(g(out_file), _flag(out_file), out_suffix)
    for k in files:
        v = g(k)
        if v:
            check_inputs([v] if isinstance(v, str) else v, _flag(k))



def add_agent_set(parser: argparse.ArgumentParser, example: str, on: str = "the preset") -> None:
    """The commands' `--set KEY=VALUE ...` (args.agent_set), read by `agent_overrides`."""
    parser.add_argument("--set", nargs="+", default=None, metavar="KEY=VALUE", dest="agent_set",
                        help=f"agent config fields on {on}, e.g. --set {example}")


def agent_overrides(algo: str, preset: str, items: Optional[Iterable[str]], flag: str = "--set") -> dict:
    """`KEY=VALUE` strings -> agent config overrides typed like the preset's own fields
    (int, float, bool, str, tuples of numbers like `256,256` or `1,1,1,0.3`), checked by building the config
    (nothing compiles). An unknown key lists the valid ones."""
    import dataclasses

    from jaxnav import agents

    base = agents.make_config(algo, preset)
    fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    out = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key:
            raise UsageError(f"{flag} {item}: expected KEY=VALUE, e.g. {flag} batch_size=512")
        if key not in fields:
            raise UsageError(f"{flag} {item}: {type(base).__name__} has no field {key!r}; "
                             f"known: {', '.join(sorted(fields))}")
        current = fields[key]
        try:
            if isinstance(current, bool):
                if text.lower() not in ("true", "false", "1", "0"):
                    raise ValueError("expected true or false")
                value = text.lower() in ("true", "1")
            elif isinstance(current, int):
                value = int(text)
            elif isinstance(current, float) or current is None:  # None: an optional number (max_grad_norm)
                value = None if text.lower() == "none" else float(text)
            elif isinstance(current, tuple):
                parts = [v.strip() for v in text.split(",") if v.strip()]
                value = tuple(int(v) if v.lstrip("+-").isdigit() else float(v) for v in parts)
            else:
                value = text
        except ValueError as e:
            raise UsageError(f"{flag} {item}: {key} takes a {type(current).__name__} like {current!r} ({e})") from None
        out[key] = value
    try:
        agents.make_config(algo, preset, **out)
    except (ValueError, TypeError) as e:
        raise UsageError(f"{flag} {' '.join(items)}: {one_line(e)}") from None
    return out
