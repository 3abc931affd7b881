"""Where the project's reference data lives: shared/ beside the checkout (as on CI), or $JAXNAV_SHARED."""
import os
import pathlib

import pytest

# The commands' persistent compilation cache (jaxnav.cli.use_compile_cache) stays off in the suite, so each
# test compiles as on a fresh machine; tests/test_cli.py turns it on where it is the subject.
os.environ.setdefault("JAXNAV_COMPILE_CACHE", "off")

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED = pathlib.Path(os.environ.get("JAXNAV_SHARED", ROOT.parent / "shared"))
HRSE = SHARED / "data" / "hrse"
HUMAN_MAT = HRSE / "human_data_1000.mat"


def require(path: pathlib.Path) -> pathlib.Path:
    """The study's data are part of the test suite: a missing file fails the test, it is not skipped."""
    if not path.exists():
        pytest.fail(f"reference data missing: {path} (set JAXNAV_SHARED to the shared/ folder)")
    return path
