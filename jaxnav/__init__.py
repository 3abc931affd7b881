"""jaxnav: JAX-vectorised, massively parallel robot reinforcement learning on a CPU.

`make`, `list_envs`, `register`, `default_config` and `spaces` load on first use (module
`__getattr__`), so `import jaxnav.policy` (the NumPy policy a robot runs) imports no JAX.
"""
import contextlib as _contextlib
import importlib as _importlib
import importlib.abc as _abc
import importlib.util as _util
import io as _io
import sys as _sys

__version__ = "0.1.0"
__all__ = ["make", "list_envs", "register", "default_config", "spaces"]

_ENV_API = ("make", "list_envs", "register", "default_config")


class _QuietLoader(_abc.Loader):
    """mujoco.mjx prints 'Failed to import warp / mujoco_warp' on every import where NVIDIA
    Warp is absent (always on a CPU machine, and harmless there): its module runs with those
    two lines kept off the user's terminal, and anything else it prints passed through."""

    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        captured = _io.StringIO()
        try:
            with _contextlib.redirect_stdout(captured):
                self._loader.exec_module(module)
        finally:
            for line in captured.getvalue().splitlines():
                if not line.startswith(("Failed to import warp:", "Failed to import mujoco_warp:")):
                    print(line)


class _QuietMjxFinder(_abc.MetaPathFinder):
    """Wraps the first import of mujoco.mjx, from wherever in jaxnav it comes, in `_QuietLoader`."""

    def find_spec(self, name, path=None, target=None):
        if name != "mujoco.mjx":
            return None
        _sys.meta_path.remove(self)   # one shot; the real finders locate the module
        spec = _util.find_spec(name)
        if spec is not None and spec.loader is not None:
            spec.loader = _QuietLoader(spec.loader)
        return spec


if "mujoco.mjx" not in _sys.modules and not any(isinstance(f, _QuietMjxFinder) for f in _sys.meta_path):
    _sys.meta_path.insert(0, _QuietMjxFinder())


def __getattr__(name):
    if name in _ENV_API:
        return getattr(_importlib.import_module("jaxnav.envs"), name)
    if name == "spaces":
        return _importlib.import_module("jaxnav.spaces")
    raise AttributeError(f"module 'jaxnav' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
