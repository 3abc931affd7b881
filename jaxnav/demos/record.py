"""Record env steps into a :class:`~jaxnav.demos.mcap_io.DemoWriter`.

Used by the teleop program and the scripted demonstrator; the same layout is
what :func:`jaxnav.demos.load` reads back.
"""

from __future__ import annotations

import numpy as np

from .envspec import settings_of, unwrap
from .mcap_io import DemoWriter


def make_env(name: str, **overrides):
    """``jaxnav.make(name, **overrides)`` with the episodic semantics recordings need: in the
    trial semantics the state a crash reaches is replaced by the restart, so it could not be
    recorded."""
    import jaxnav

    overrides.setdefault("semantics", "episodic")
    return jaxnav.make(name, **overrides)


class EpisodeRecorder:
    """Writes what one env sees and does, a step at a time, in simulated time."""

    def __init__(self, env, writer: DemoWriter):
        self.env = unwrap(env)
        if self.env.config.semantics != "episodic":
            raise ValueError("recording needs semantics='episodic': in 'trial' the state a "
                             "crash reaches is replaced by the restart before it can be seen")
        self.writer = writer
        self.lidar = self.env.lidar_config
        self.t = 0.0
        self._target = None
        self.open = False

    @classmethod
    def create(cls, env, path, env_name: str, **writer_kw) -> "EpisodeRecorder":
        return cls(env, DemoWriter(path, env_name, settings_of(env), **writer_kw))

    def _observe(self, state) -> None:
        info = state.info
        target = np.asarray(info["target"], np.float64)
        if self._target is None or not np.array_equal(target, self._target):
            self.writer.goal(self.t, target)
            self._target = target
        pose = [float(v) for v in self.env.base_pose(state.pipeline_state)]
        self.writer.observation(self.t, np.asarray(info["ranges"]), self.lidar, pose,
                                np.asarray(info["velocity"]))

    def begin(self, state) -> None:
        """``state`` fresh from ``env.reset``."""
        if self.open:
            raise RuntimeError("begin() while an episode is open: call end() first")
        # leave a gap between episodes so no player interpolates across a reset
        self.t = 0.0 if self.writer.episode < 0 else self.t + 1.0
        self._target = None
        self.writer.begin_episode(self.t)
        self._observe(state)
        self.open = True

    def step(self, action, next_state, command=None) -> None:
        """The action taken from the last recorded state, and the state it led to.

        ``command`` (linear m/s, angular rad/s): the /cmd_vel that produced
        ``action``, when the caller has it exactly (teleop); else it is derived.
        """
        from jaxnav.envs import nav

        if command is None:
            command = nav.action_to_command(np.asarray(action, np.float32), self.env.config)[:2]
        self.writer.command(self.t, float(command[0]), float(command[1]))
        self.t += float(self.env.config.control_dt)
        self.writer.reward(self.t, float(next_state.reward))
        self._observe(next_state)

    def end(self, terminated: bool, truncated: bool, reason: str = "") -> None:
        self.writer.end_episode(self.t, terminated, truncated, reason)
        self.open = False

    def finish(self) -> None:
        if self.open:
            self.end(False, True, "recording stopped")
        self.writer.finish()
