"""A recording killed outright (SIGKILL) loses at most its last second."""

import math
import os
import time
import types

import numpy as np
import pytest

from helpers import drain_pty as _drain, start_in_pty
from jaxnav.demos.mcap_io import CMD_TOPIC, EPISODE_TOPIC, SCAN_TOPIC, DemoWriter, read_recording
from jaxnav.demos.mcap_scan import McapScan
from jaxnav.demos.teleop import FLUSH_RECORDED_S

LIDAR = types.SimpleNamespace(angles=np.linspace(-math.pi, math.pi, 24, endpoint=False),
                              range_min=0.12, range_max=3.5)


def _on_disk_log_times(path):
    """Log times of the messages a reader finds in the file as it is now."""
    return [m.log_time for _, _, m in McapScan(path.read_bytes()).messages()]


@pytest.mark.parametrize("flush_recorded_s", [FLUSH_RECORDED_S, None])
def test_writer_flushes_every_second_of_recorded_time(tmp_path, flush_recorded_s):
    """Recorded time running ahead of the wall clock (a session catching up
    after a stall, a scripted demonstrator): with ``flush_recorded_s`` every
    message logged a second or more before the last one written is on disk
    after every write; with the wall clock rule alone it is not."""
    p = tmp_path / "live.mcap"
    w = DemoWriter(p, "corridor", start_ns=0, flush_interval_s=1e9,
                   flush_recorded_s=flush_recorded_s)
    w.begin_episode(0.0)
    worst, flushed_at_least_once = 0.0, False
    for k in range(60):
        t = 0.1 * k
        w.observation(t, np.full(24, 2.0), LIDAR, (0.01 * k, 0.0, 0.0))
        w.command(t, 0.1, 0.0)
        on_disk = _on_disk_log_times(p)
        flushed_at_least_once |= bool(on_disk)
        # everything written up to the newest message on disk is there too
        newest = max(on_disk, default=-1)
        worst = max(worst, t - newest / 1e9 if on_disk else t)
    w.finish()
    if flush_recorded_s is None:
        assert worst > 5.0  # nothing reached the disk before finish()
    else:
        assert flushed_at_least_once and worst < FLUSH_RECORDED_S
        # not a flush per message: chunks of about a second
        assert worst >= 0.8


def _progress(path):
    """(steps, sim time) of the last complete line the program wrote, or None."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    lines = text.split("\n")[:-1]  # a line cut by the kill has no newline yet
    if not lines:
        return None
    steps, t = lines[-1].split()
    return int(steps), float(t)


def test_sigkill_loses_at_most_the_last_second(tmp_path):
    """A real session in a pty, killed with SIGKILL after about 2.5 s of recorded
    time. What was recorded is known from --progress-file, a line the program
    appends after each step it hands to the writer (so it never claims more than
    the writer got; at most one more step can have been written after it)."""
    out, progress = tmp_path / "killed.mcap", tmp_path / "progress.txt"
    proc, master = start_in_pty(["--env", "corridor", "--out", str(out),
                                 "--progress-file", str(progress)])
    try:
        deadline = time.time() + 120  # imports, env build and the step's compile
        while _progress(progress) is None and time.time() < deadline and proc.poll() is None:
            _drain(master, 0.2)
        assert _progress(progress) is not None, "the session never started recording"
        for k in (b"w", b"w", b"a"):  # drive a little: the commands change over time
            os.write(master, k)
            _drain(master, 0.15)
        # kill at a recorded time, not a wall time: a loaded machine only makes it later
        deadline = time.time() + 30
        while _progress(progress)[1] < 2.5 and time.time() < deadline:
            _drain(master, 0.05)
        proc.kill()
        assert proc.wait(timeout=30) == -9
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    steps, t_written = _progress(progress)
    assert t_written >= 2.5, "the session recorded too slowly to test anything"
    with pytest.warns(RuntimeWarning, match=r"killed\.mcap: file is cut short or was not "
                                            r"finished.*recovered \d+ messages"):
        rec = read_recording(out)
    assert rec.recovered
    start_ns = rec.messages[EPISODE_TOPIC][0][0]  # the session's t = 0
    scan_t = np.array([(t - start_ns) / 1e9 for t, _, _ in rec.messages[SCAN_TOPIC]])
    cmds = rec.messages[CMD_TOPIC]
    lost = t_written - scan_t[-1]
    print(f"recorded {steps} steps to t = {t_written:.1f} s; recovered {len(cmds)} commands, "
          f"scans to t = {scan_t[-1]:.1f} s: lost {lost:.1f} s")
    # everything up to a second before the last recorded step is back ...
    assert lost <= FLUSH_RECORDED_S + 1e-6
    assert len(cmds) >= steps - round(FLUSH_RECORDED_S / 0.1)
    # ... and nothing beyond what the program had recorded (+ the step after its last line)
    assert scan_t[-1] <= t_written + 0.1 + 1e-6 and len(cmds) <= steps + 1
    assert np.allclose(np.diff(scan_t[scan_t < 1.0]), 0.1)  # one scan per 0.1 s step
