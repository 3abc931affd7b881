"""`python -m jaxnav.teleop`: the keyboard teleop lives in `jaxnav.demos.teleop` (this name keeps the command)."""
from jaxnav.demos.teleop import main

if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
