"""Pre-trained policy files shipped with jaxnav: `jaxnav.policy.load(name)` (see README.md here)."""
