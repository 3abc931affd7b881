"""The console scripts (pyproject [project.scripts]): each runs its `python -m` command, same flags,
same one-line errors and exit codes (`jaxnav.cli.run`).

    jaxnav-corridor --help          # = python -m experiments.corridor --help
"""
from __future__ import annotations

import importlib

# console script -> the module whose `main(argv)` it runs (the `python -m` command)
COMMANDS = {
    "jaxnav-corridor": "experiments.corridor",
    "jaxnav-biped": "experiments.biped",
    "jaxnav-robotis": "experiments.robotis",
    "jaxnav-reward-shaping": "experiments.reward_shaping",
    "jaxnav-teleop": "jaxnav.teleop",
}


def _run(name: str) -> None:
    from jaxnav import cli

    cli.run(importlib.import_module(COMMANDS[name]).main)


def corridor() -> None:
    _run("jaxnav-corridor")


def biped() -> None:
    _run("jaxnav-biped")


def robotis() -> None:
    _run("jaxnav-robotis")


def reward_shaping() -> None:
    _run("jaxnav-reward-shaping")


def teleop() -> None:
    _run("jaxnav-teleop")
