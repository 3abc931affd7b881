"""Drive a jaxnav env from the keyboard and record it as a ROS 2 MCAP demonstration.

    python -m jaxnav.demos.teleop --env corridor --out demos/NAME.mcap   (or: python -m jaxnav.teleop)
    python -m jaxnav.teleop --env corridor --world maze --robot waffle_pi --out demos/NAME.mcap

Keys follow turtlebot3_teleop_key: w/x raise/lower the target linear velocity by
0.01 m/s, a/d the target angular velocity by 0.1 rad/s, s or space stop; the
command moves toward the target by half a step per 0.1 s tick. q or Ctrl-C
quits and closes the recording. Every 0.1 s step is recorded (the env advances
one control step per tick, in real time). A crash or an arrival ends the
episode and restarts it, as does the time limit. The recording goes to the OS
at least once per second of recorded time, so a session killed outright
(SIGKILL, a crash) loses at most its last second; ``jaxnav.demos.load`` reads
such a file with a warning.

The env's actions cannot drive backwards or turn faster than its angular
command range, so targets are clamped to those limits as well as the robot's
(its model file's max_linear_velocity / max_angular_velocity).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from typing import NamedTuple

import numpy as np

LIN_STEP = 0.01   # m/s per key press (turtlebot3_teleop_key)
ANG_STEP = 0.1    # rad/s per key press
TICK_S = 0.1
FLUSH_RECORDED_S = 1.0  # what a killed session may lose, in recorded seconds
_STOP = 0  # the signal that asked the loop to stop (Ctrl-C, kill, hang-up)


class Limits(NamedTuple):
    lin_min: float
    lin_max: float
    ang_max: float
    lin_step: float = LIN_STEP
    ang_step: float = ANG_STEP


def robot_limits(robot: str) -> Limits:
    """A TurtleBot3's own velocity limits, read from its MJCF (models/robots/turtlebot3_<robot>.xml)."""
    from jaxnav.sim import diffdrive

    lin, ang = diffdrive.limits(robot)
    return Limits(-lin, lin, ang)


def _toward(current: float, target: float, slop: float) -> float:
    # turtlebot3_teleop_key's make_simple_profile
    if target > current:
        return min(target, current + slop)
    if target < current:
        return max(target, current - slop)
    return target


def key_update(key, target_lin, target_ang, cmd_lin, cmd_ang, limits: Limits):
    """One 10 Hz tick: apply ``key`` (a 1-char string, or None for no key) to the
    targets, then ramp the commands half a step toward them.

    Returns (target_lin, target_ang, cmd_lin, cmd_ang).
    """
    def clamp(v, lo, hi):
        # rounding keeps 30 presses of 0.01 at 0.3, not 0.30000000000000004
        return round(min(max(v, lo), hi), 6)

    if key == "w":
        target_lin = clamp(target_lin + limits.lin_step, limits.lin_min, limits.lin_max)
    elif key == "x":
        target_lin = clamp(target_lin - limits.lin_step, limits.lin_min, limits.lin_max)
    elif key == "a":
        target_ang = clamp(target_ang + limits.ang_step, -limits.ang_max, limits.ang_max)
    elif key == "d":
        target_ang = clamp(target_ang - limits.ang_step, -limits.ang_max, limits.ang_max)
    elif key in ("s", " "):
        target_lin = target_ang = cmd_lin = cmd_ang = 0.0
    cmd_lin = round(_toward(cmd_lin, target_lin, limits.lin_step / 2.0), 6)
    cmd_ang = round(_toward(cmd_ang, target_ang, limits.ang_step / 2.0), 6)
    return target_lin, target_ang, cmd_lin, cmd_ang


def limits_for(env) -> Limits:
    from jaxnav.demos.envspec import unwrap

    inner = unwrap(env)
    cfg = inner.config
    model = Limits(-inner.robot.max_linear, inner.robot.max_linear, inner.robot.max_angular)
    # a[1] in [-1, 1] maps to linear [0, max_linear_cmd]: no reverse in this env
    return Limits(max(model.lin_min, 0.0), min(model.lin_max, cfg.max_linear_cmd),
                  min(model.ang_max, cfg.max_angular_cmd))


# ------------------------------------------------------------------------ drawing
def render(rows: int, cols: int, pose, target, ranges, angles, rects, circles,
           scale: float = 0.2) -> list[str]:
    """Top-down character map centred on the robot (x right, y up).

    ``scale`` m per column; rows are twice as tall as columns are wide.
    """
    x0, y0, yaw = pose
    sx, sy = scale, 2 * scale
    xs = x0 + (np.arange(cols) - cols // 2) * sx
    ys = y0 - (np.arange(rows) - rows // 2) * sy
    gx, gy = np.meshgrid(xs, ys)
    grid = np.full((rows, cols), " ", dtype="<U1")
    occupied = np.zeros((rows, cols), bool)
    for cx, cy, c, s, hx, hy in rects:
        dx, dy = gx - cx, gy - cy
        u, v = c * dx + s * dy, -s * dx + c * dy
        occupied |= (np.abs(u) <= hx + sx / 2) & (np.abs(v) <= hy + sy / 2)
    for cx, cy, r in circles:
        occupied |= np.hypot(gx - cx, gy - cy) <= r + sx / 2
    grid[occupied] = "#"

    def put(px, py, ch):
        c = int(round((px - x0) / sx)) + cols // 2
        r = int(round((y0 - py) / sy)) + rows // 2
        if 0 <= r < rows and 0 <= c < cols:
            grid[r, c] = ch
            return True
        return False

    for a, d in zip(angles, ranges):
        # beam end points: where the lidar sees something (or its range limit)
        put(x0 + d * math.cos(yaw + a), y0 + d * math.sin(yaw + a), "*" if d < 3.49 else ".")
    if not put(target[0], target[1], "X"):
        # off-screen target: an arrow on the border pointing to it
        ang = math.atan2(target[1] - y0, target[0] - x0)
        t = min((cols // 2 - 1) * sx / max(abs(math.cos(ang)), 1e-9),
                (rows // 2 - 1) * sy / max(abs(math.sin(ang)), 1e-9))
        put(x0 + t * math.cos(ang), y0 + t * math.sin(ang), "x")
    put(x0, y0, ">/^\\</v\\"[int(round((yaw % (2 * math.pi)) / (math.pi / 4))) % 8])
    return ["".join(r) for r in grid]


HELP = "w/x: +-0.01 m/s   a/d: +-0.1 rad/s   s/space: stop   q/Ctrl-C: quit"


def _put(scr, row, text):
    import curses

    try:
        scr.addstr(row, 0, text)
    except curses.error:
        pass  # a terminal shrunk below the text: draw what fits, never crash the recording


def _loop(scr, env, out, env_name, seed, progress_fd=None):
    import curses

    import jax

    from jaxnav.demos.record import EpisodeRecorder
    from jaxnav.envs import nav
    from jaxnav.sim import footprint

    curses.curs_set(0)
    scr.nodelay(True)
    limits = limits_for(env)
    rects, circles = footprint.obstacle_shapes(env.geoms, env.robot.height)
    angles = np.asarray(env.lidar_config.angles)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    # compile before the clock starts: the first ticks must not stall for seconds
    scr.addstr(0, 0, "compiling the env step ...")
    scr.refresh()
    step(reset(jax.random.PRNGKey(0)), np.zeros(2, np.float32))
    rec = EpisodeRecorder.create(env, out, env_name, flush_recorded_s=FLUSH_RECORDED_S)
    key = jax.random.PRNGKey(seed)
    episodes = arrivals = crashes = recorded = 0
    status = "starting"
    try:
        while True:
            key, k = jax.random.split(key)
            state = reset(k)
            rec.begin(state)
            episodes += 1
            tl = ta = cl = ca = 0.0
            ep_return, steps = 0.0, 0
            next_tick = time.monotonic()
            while True:
                # draw
                rows, cols = scr.getmaxyx()
                info = state.info
                pose = [float(v) for v in env.base_pose(state.pipeline_state)]
                view = render(max(rows - 5, 3), max(cols - 1, 10), pose,
                              np.asarray(info["target"]), np.asarray(info["ranges"]), angles,
                              rects, circles)
                scr.erase()
                for i, line in enumerate(view[: max(rows - 4, 0)]):
                    _put(scr, i, line)
                lines = [
                    f"episode {episodes} step {steps}  arrivals {arrivals} crashes {crashes}"
                    f"  reward {float(state.reward):+.2f} return {ep_return:+.1f}  {status}",
                    f"target lin {tl:.2f} m/s ang {ta:+.2f} rad/s | cmd lin {cl:.3f} "
                    f"ang {ca:+.3f} | dist {float(state.metrics['distance']):.2f} m "
                    f"min range {float(np.min(info['ranges'])):.2f} m",
                    f"pose x {pose[0]:+.2f} y {pose[1]:+.2f} yaw {math.degrees(pose[2]):+.0f} deg"
                    f"  -> {out}",
                    HELP,
                ]
                for i, line in enumerate(lines):
                    r = rows - 4 + i
                    if 0 <= r < rows:
                        _put(scr, r, line[: max(cols - 1, 1)])
                scr.refresh()
                # one key per tick, as turtlebot3_teleop_key reads with a 0.1 s timeout
                next_tick += TICK_S
                ch = None
                while ch is None and time.monotonic() < next_tick and not _STOP:
                    c = scr.getch()
                    if c == -1:
                        time.sleep(0.005)
                    else:
                        ch = c
                now = time.monotonic()
                if now < next_tick:
                    time.sleep(next_tick - now)
                elif now - next_tick > 1.0:
                    next_tick = now  # fell far behind (suspended): do not race to catch up
                kc = chr(ch) if ch is not None and 0 <= ch < 256 else None
                if kc in ("q", "Q", "\x03") or _STOP:
                    return episodes, arrivals, crashes
                tl, ta, cl, ca = key_update(kc, tl, ta, cl, ca, limits)
                action = np.asarray(nav.command_to_action(cl, ca, env.config), np.float32)
                state2 = step(state, action)
                rec.step(action, state2, command=(cl, ca))
                recorded += 1
                if progress_fd is not None:
                    # after the step's messages went to the writer: never ahead of the file
                    os.write(progress_fd, f"{recorded} {rec.t!r}\n".encode())
                state = state2
                steps += 1
                ep_return += float(state.reward)
                if float(state.done):
                    crashed = bool(float(state.metrics["crash"]))
                    crashes += crashed
                    arrivals += not crashed
                    status = "CRASH" if crashed else "ARRIVED"
                    rec.end(True, False, "crash" if crashed else "arrive")
                    break
                if steps >= env.episode_length:
                    status = "time limit"
                    rec.end(False, True, "time_limit")
                    break
                status = ""
    finally:
        rec.finish()


def main(argv=None) -> int:
    import jaxnav
    from jaxnav import cli

    p = cli.ArgumentParser(prog="python -m jaxnav.demos.teleop", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="corridor", choices=jaxnav.list_envs())
    p.add_argument("--out", required=True, help="MCAP file to record into")
    p.add_argument("--world", default=None, metavar="NAME|FILE",
                   help="a study world name or an MJCF file (default: the env's)")
    p.add_argument("--robot", default=None, metavar="NAME", help="robot model, e.g. burger (default: the env's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--progress-file", metavar="PATH",
                   help="append 'STEPS SIM_TIME_S' after each recorded step (for scripts "
                        "watching a session)")
    a = p.parse_args(argv)
    cli.check(a, out_file="out", out_suffix=".mcap")
    # checked as jaxnav.make checks them (one line, exit 2), before the terminal checks and any build
    env_over = cli.env_overrides(a.env, world=a.world, robot=a.robot)
    if os.path.exists(a.out) and not a.force:
        # a human session cannot be re-run: never overwrite one by accident
        print(f"{a.out} exists; choose another --out or pass --force", file=sys.stderr)
        return 2
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        print("jaxnav.teleop needs an interactive terminal: stdin/stdout is not a TTY. "
              "Run it in a terminal (over SSH use `ssh -t`).", file=sys.stderr)
        return 2
    if os.environ.get("TERM", "") in ("", "dumb"):
        print("jaxnav.teleop needs a terminal with cursor control (TERM is unset or 'dumb').",
              file=sys.stderr)
        return 2
    progress_fd = None
    if a.progress_file:
        try:
            progress_fd = os.open(a.progress_file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND)
        except OSError as exc:
            print(f"error: --progress-file {a.progress_file}: {exc.strerror}", file=sys.stderr)
            return 2
    import curses

    from jaxnav.demos.record import make_env

    def on_signal(signum, frame):
        # only a flag: an exception thrown into the middle of a JAX call can leave
        # the process hanging at exit; the loop stops at its next tick like 'q'
        global _STOP
        _STOP = signum

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, on_signal)
    print(f"building env {a.env!r} ...", flush=True)
    env = make_env(a.env, **env_over)
    if _STOP:
        print("interrupted before recording started; nothing written", file=sys.stderr)
        return 1
    try:
        result = curses.wrapper(_loop, env, a.out, a.env, a.seed, progress_fd)
    except KeyboardInterrupt:
        result = None
    finally:
        if progress_fd is not None:
            os.close(progress_fd)
    msg = f"recorded to {a.out}"
    if result:
        msg += f" ({result[0]} episodes, {result[1]} arrivals, {result[2]} crashes)"
    print(msg)
    return 0


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
