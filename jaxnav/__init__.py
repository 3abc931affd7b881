"""jaxnav: JAX-vectorised, massively parallel robot reinforcement learning on a CPU."""
from jaxnav.envs import list_envs, make

__version__ = "0.1.0"
__all__ = ["make", "list_envs"]
