"""Where the project's reference data lives: shared/ beside the checkout (as on CI), or $JAXNAV_SHARED.

And one JAX persistent compilation cache for the whole test session (this process, pytest-xdist's
workers and every subprocess a test starts, which inherit the environment): most of the suite's time
is XLA compiling, and many tests build the same programs (a tiny training chunk, an env's step, an
evaluator) in their own closures or in a fresh `python -m` process. The cache lives in a temporary
directory of this session only and is removed at its end, so each session still starts cold, as on a
fresh machine. Tests whose subject is the cache or a cold start drop it from their subprocess's
environment (tests/test_cli.py, tests/test_entry_points.py; benchmarks.startup does so itself).
JAXNAV_TEST_XLA_CACHE=off runs the suite without it; a JAX_COMPILATION_CACHE_DIR of the user's wins.
"""
import os
import pathlib
import shutil
import sys
import tempfile
import uuid

import pytest

# The commands' persistent compilation cache (jaxnav.cli.use_compile_cache) stays off in the suite (its
# directory is the user's ~/.cache, kept between runs); tests/test_cli.py turns it on where it is the subject.
os.environ.setdefault("JAXNAV_COMPILE_CACHE", "off")

XLA_CACHE_ENV = "JAXNAV_TEST_XLA_CACHE"
# JAX's own settings, read from the environment when jax is imported (here: before any test module's import)
JAX_CACHE = {
    # every compile is kept: the suite's programs are mostly small, JAX's defaults keep only those of over 1 s
    "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
    "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
    # a size limit turns on the cache's file lock, so that a process never reads an entry another one is
    # still writing (xdist workers and subprocesses share the directory); the limit itself is never reached
    "JAX_COMPILATION_CACHE_MAX_SIZE": str(64 << 30),
}


def _session_cache() -> str | None:
    """The session's cache directory (created by the first process to ask: the controller, or with
    xdist each worker under the run's shared id); None: off, or the user's own JAX cache in use."""
    if os.environ.get(XLA_CACHE_ENV, "").strip().lower() in ("off", "0", "no", "false"):
        return None
    if os.environ.get(XLA_CACHE_ENV):  # set by this module in the controlling process
        return os.environ[XLA_CACHE_ENV]
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID") or uuid.uuid4().hex
    path = os.path.join(tempfile.gettempdir(), f"jaxnav-test-xla-{run}")
    os.makedirs(path, exist_ok=True)
    return path


XLA_CACHE = _session_cache()
if XLA_CACHE:
    os.environ[XLA_CACHE_ENV] = XLA_CACHE
    os.environ["JAX_COMPILATION_CACHE_DIR"] = XLA_CACHE
    for _k, _v in JAX_CACHE.items():
        os.environ.setdefault(_k, _v)
    if "jax" in sys.modules:  # imported by a plugin before this file: set it live
        _jax = sys.modules["jax"]
        _jax.config.update("jax_compilation_cache_dir", XLA_CACHE)
        _jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        _jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
        _jax.config.update("jax_compilation_cache_max_size", int(JAX_CACHE["JAX_COMPILATION_CACHE_MAX_SIZE"]))


def pytest_sessionfinish(session):
    # the process that made the directory removes it (an xdist worker leaves it to the controller)
    if XLA_CACHE and not hasattr(session.config, "workerinput") and XLA_CACHE.startswith(tempfile.gettempdir()) \
            and os.path.basename(XLA_CACHE).startswith("jaxnav-test-xla-"):
        shutil.rmtree(XLA_CACHE, ignore_errors=True)


ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED = pathlib.Path(os.environ.get("JAXNAV_SHARED", ROOT.parent / "shared"))
HRSE = SHARED / "data" / "hrse"
HUMAN_MAT = HRSE / "human_data_1000.mat"


def require(path: pathlib.Path) -> pathlib.Path:
    """The study's data are part of the test suite: a missing file fails the test, it is not skipped."""
    if not path.exists():
        pytest.fail(f"reference data missing: {path} (set JAXNAV_SHARED to the shared/ folder)")
    return path
