"""jaxnav.demos.teleop: the key semantics, the text view, and the program through a pty
(started as `python -m jaxnav.teleop`, the command's kept name)."""

import math
import os
import select
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from helpers import drain_pty as _drain, start_in_pty
from jaxnav.demos.teleop import Limits, key_update, render, robot_limits

LIM = Limits(0.0, 0.26, 1.0)


def run_keys(keys, state=(0.0, 0.0, 0.0, 0.0), limits=LIM):
    out = []
    for k in keys:
        state = key_update(k, *state, limits)
        out.append(state)
    return out


def test_w_raises_target_and_command_ramps_half_a_step_per_tick():
    seq = run_keys(["w", "w", None, None, None])
    assert [s[0] for s in seq] == [0.01, 0.02, 0.02, 0.02, 0.02]
    assert [s[2] for s in seq] == [0.005, 0.01, 0.015, 0.02, 0.02]


def test_a_d_steer_with_half_step_ramp_and_sign():
    seq = run_keys(["a", None, "d", "d", None, None, None])
    assert [s[1] for s in seq] == [0.1, 0.1, 0.0, -0.1, -0.1, -0.1, -0.1]
    assert [s[3] for s in seq] == [0.05, 0.1, 0.05, 0.0, -0.05, -0.1, -0.1]


@pytest.mark.parametrize("stop", ["s", " "])
def test_stop_zeroes_targets_and_commands_at_once(stop):
    assert key_update(stop, 0.2, -0.7, 0.15, -0.5, LIM) == (0.0, 0.0, 0.0, 0.0)


def test_targets_are_clamped_to_the_limits():
    s = run_keys(["w"] * 40 + ["a"] * 40)[-1]
    assert s[0] == 0.26 and s[1] == 1.0
    s = run_keys(["x"] * 5)[-1]
    assert s[0] == 0.0  # this env cannot reverse
    burger = robot_limits("burger")
    s = run_keys(["x"] * 30 + ["d"] * 40, limits=burger)[-1]
    assert s[0] == -0.22 and s[1] == -2.84  # clamped onto the limit, as constrain() does
    assert run_keys(["d"] * 40, limits=robot_limits("waffle_pi"))[-1][1] == -1.82


def test_other_keys_change_nothing_but_the_ramp_goes_on():
    assert key_update("z", 0.1, 0.0, 0.0, 0.0, LIM) == (0.1, 0.0, 0.005, 0.0)
    assert key_update(None, 0.0, 0.0, 0.0, 0.0, LIM) == (0.0, 0.0, 0.0, 0.0)


def test_render_places_robot_target_obstacles_and_beams():
    rects = np.array([[2.0, 0.0, 1.0, 0.0, 0.5, 0.5]])   # a box 2 m ahead (+x)
    circles = np.array([[-2.0, 2.0, 0.3]])
    view = render(21, 41, (0.0, 0.0, 0.0), (0.0, -2.0), np.array([1.0]), np.array([0.0]),
                  rects, circles, scale=0.2)
    assert len(view) == 21 and all(len(r) == 41 for r in view)
    assert view[10][20] == ">"                      # robot at the centre facing +x
    assert view[10 + 5][20] == "X"                  # target 2 m below (0.4 m per row)
    assert view[10][25] == "*"                      # beam hit 1 m ahead
    assert view[10][28] == "#" and view[10][26] == " "  # box spans x 1.5..2.5 m
    assert view[10 - 5][10] == "#"                  # the circle
    facing_up = render(21, 41, (0.0, 0.0, math.pi / 2), (50.0, 0.0), [], [], rects[:0], circles[:0])
    assert facing_up[10][20] == "^" and "x" in facing_up[10]  # off-screen target on the border


@pytest.mark.parametrize("module", ["jaxnav.teleop", "jaxnav.demos.teleop"])
def test_not_a_terminal_is_a_clear_message(tmp_path, module):
    r = subprocess.run([sys.executable, "-m", module, "--out", str(tmp_path / "t.mcap")],
                       stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "not a TTY" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "t.mcap").exists()


def _read_until(fd, pattern: bytes, timeout: float) -> bytes:
    buf, end = b"", time.time() + timeout
    while pattern not in buf and time.time() < end:
        r, _, _ = select.select([fd], [], [], 0.2)
        if r:
            try:
                buf += os.read(fd, 65536)
            except OSError:
                break
    return buf


def test_existing_recording_is_not_overwritten(tmp_path):
    out = tmp_path / "old.mcap"
    out.write_bytes(b"precious")
    r = subprocess.run([sys.executable, "-m", "jaxnav.teleop", "--out", str(out)],
                       stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--force" in r.stderr and out.read_bytes() == b"precious"


@pytest.mark.parametrize("quit_with", [b"q", b"\x03", "SIGTERM"])
def test_program_in_a_pty_records_what_was_driven(tmp_path, quit_with):
    from jaxnav.demos.mcap_io import CMD_TOPIC, EPISODE_TOPIC, SCAN_TOPIC, read_recording

    out = tmp_path / "drive.mcap"
    proc, master = start_in_pty(["--env", "corridor", "--out", str(out)])
    try:
        screen = _read_until(master, b"episode 1 step", 90)
        assert b"episode 1 step" in screen, screen[-2000:]
        for k in (b"w", b"w", b"w", b"a"):
            os.write(master, k)
            _drain(master, 0.15)
        # let the ramp finish (6 ticks at 10 Hz; the margin is for a loaded machine)
        _drain(master, 2.5)
        if quit_with == "SIGTERM":
            proc.send_signal(signal.SIGTERM)
        else:
            os.write(master, quit_with)
        tail = _read_until(master, b"recorded to", 30)
        assert proc.wait(timeout=30) == 0
        assert b"Traceback" not in tail
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    rec = read_recording(out)  # finished: no recovery warning
    assert not rec.recovered
    all_cmds = [(m.linear.x, m.angular.z) for _, _, m in rec.messages[CMD_TOPIC]]
    first = next(i for i, c in enumerate(all_cmds) if c != (0.0, 0.0))
    assert all_cmds[first] == (0.005, 0.0)  # exactly the ramp's first half step
    cmds = all_cmds[first:]
    lin = [c[0] for c in cmds]
    assert len(cmds) >= 7  # at least the ticks the ramp needs
    assert max(lin) == 0.03
    assert np.all(np.diff(lin) >= -1e-9) and np.all(np.diff(lin) <= 0.005 + 1e-9)
    assert cmds[-1] == pytest.approx((0.03, 0.1))
    t = np.array([t for t, _, _ in rec.messages[CMD_TOPIC]])
    assert np.allclose(np.diff(t), 1e8)  # one 0.1 s step per tick
    assert len(rec.messages[SCAN_TOPIC]) == len(all_cmds) + 1
    ends = [m.data for _, _, m in rec.messages[EPISODE_TOPIC]]
    assert '"start"' in ends[0] and '"recording stopped"' in ends[-1]


@pytest.mark.parametrize("flags, says", [
    (["--robot", "nope"], "--robot nope: robot='nope' is not valid: use one of ['burger', 'waffle_pi']"),
    (["--world", "nope"], "--world nope: unknown world 'nope': use one of ['corridor', 'maze'"),
    (["--world", "missing.xml"], "--world missing.xml: no such file"),
])
def test_world_and_robot_are_checked_as_jaxnav_make_checks_them(tmp_path, capsys, flags, says):
    from jaxnav import cli
    from jaxnav.demos import teleop

    out = tmp_path / "t.mcap"
    with pytest.raises(SystemExit) as e:
        cli.run(teleop.main, ["--out", str(out), *flags])
    err = capsys.readouterr().err
    assert e.value.code == 2 and says in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_world_and_robot_build_the_env_driven(tmp_path, monkeypatch):
    """--world / --robot reach the env the session drives (stopped right after it is built)."""
    from jaxnav.demos import record, teleop

    built = {}

    def make_env(name, **overrides):
        built.update(overrides, name=name)
        raise KeyboardInterrupt  # stop before curses takes the terminal

    monkeypatch.setattr(record, "make_env", make_env)
    monkeypatch.setattr(sys.stdin, "isatty", lambda: True, raising=False)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True, raising=False)
    monkeypatch.setenv("TERM", "xterm")
    with pytest.raises(KeyboardInterrupt):
        teleop.main(["--out", str(tmp_path / "t.mcap"), "--env", "corridor", "--world", "maze",
                     "--robot", "waffle_pi"])
    assert built == {"name": "corridor", "world": "maze", "robot": "waffle_pi"}
