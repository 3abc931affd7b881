"""What a new user sees: no spurious output at import."""
import subprocess
import sys


def test_import_prints_nothing():
    r = subprocess.run([sys.executable, "-c", "import jaxnav, jaxnav.trainer, jaxnav.envs.nav"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and "warp" not in r.stderr, (r.stdout, r.stderr)
