"""jaxnav: JAX-vectorised, massively parallel robot reinforcement learning on a CPU."""
import contextlib as _contextlib
import io as _io


def _import_mjx_quietly():
    """mujoco.mjx prints 'Failed to import warp / mujoco_warp' on every import where
    NVIDIA Warp is absent (always on a CPU machine, and harmless there); keep those
    two lines off the user's terminal and pass anything else it prints through."""
    captured = _io.StringIO()
    with _contextlib.redirect_stdout(captured):
        import mujoco.mjx  # noqa: F401
    for line in captured.getvalue().splitlines():
        if not line.startswith(("Failed to import warp:", "Failed to import mujoco_warp:")):
            print(line)


_import_mjx_quietly()

from jaxnav import spaces  # noqa: E402
from jaxnav.envs import default_config, list_envs, make, register  # noqa: E402

__version__ = "0.1.0"
__all__ = ["make", "list_envs", "register", "default_config", "spaces"]
