"""jaxnav: JAX-vectorised, massively parallel robot reinforcement learning on a CPU."""
from jaxnav import spaces
from jaxnav.envs import default_config, list_envs, make, register

__version__ = "0.1.0"
__all__ = ["make", "list_envs", "register", "default_config", "spaces"]
