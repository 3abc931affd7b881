"""Progress output: a terminal gets one line rewritten in place, a log (non-TTY) gets a plain line
every few seconds; the first compile says so and how long it took; the line shows the training
episodes' numbers as `train-ep` and any in-training evaluation (`eval_*`) columns; a run that
cannot do exactly --steps says what it will do before it starts."""
import io

import pytest

from jaxnav import agents
from jaxnav.envs.base import NAVIGATION
from jaxnav.trainer import config, records


class _Stream(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self._tty = tty

    def isatty(self):
        return self._tty


def _row(ci, steps_per_chunk=1000, **extra):
    return {"chunk": ci, "env_steps": (ci + 1) * steps_per_chunk, "steps_per_s": 500.0, "wall_s": 2.0 * (ci + 1),
            "episodes": 4, "ep_return": 10.0 + ci, "success_rate": 0.25, "collision_rate": 0.5,
            "timeout_rate": 0.25, "q_mean": 3.5, **extra}


@pytest.fixture
def clock(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(records.time, "perf_counter", lambda: now[0])
    return now


def test_terminal_rewrites_one_line_in_place(clock):
    s = _Stream(tty=True)
    bar = records.Progress(10_000, NAVIGATION, stream=s)
    for ci in range(10):
        bar.update(_row(ci), [_row(ci)])
    bar.close()
    out = s.getvalue()
    assert out.count("\r[") == 10 and out.count("\n") == 1 and out.endswith("\n")
    assert "10,000/10,000 steps" in out


def test_log_gets_a_line_every_few_seconds_not_carriage_returns(clock):
    s = _Stream(tty=False)
    bar = records.Progress(20_000, NAVIGATION, stream=s, interval_s=5.0)
    for ci in range(20):       # a chunk per second
        bar.update(_row(ci), [_row(ci)])
        clock[0] += 1.0
    bar.close()
    lines = s.getvalue().splitlines()
    assert "\r" not in s.getvalue()
    # the first chunk, then one every 5 s (chunks 5, 10, 15), and the last
    assert [ln.split("/")[0].split()[-1] for ln in lines] == ["1,000", "6,000", "11,000", "16,000", "20,000"]
    assert all(len(ln) < 300 for ln in lines)


def test_line_labels_training_episodes_and_shows_eval_columns(clock):
    s = _Stream(tty=False)
    bar = records.Progress(3000, NAVIGATION, stream=s, interval_s=0.0)
    bar.update(_row(0), [_row(0)])
    bar.update(_row(1, eval_success=0.8, eval_collision=0.1, eval_return=123.4), [_row(1)])
    bar.update(_row(2, eval_success=float("nan")), [_row(2)])   # no evaluation this chunk
    first, second, third = s.getvalue().splitlines()
    for ln in (first, second, third):
        assert "| train-ep ret" in ln and "success 0.25 collision 0.50 timeout 0.25 (4 ep)" in ln and "Q 3.50" in ln
    assert "eval" not in first
    assert second.endswith("| eval success 0.80 collision 0.10 return 123.4")
    assert third.endswith("| eval success 0.80 collision 0.10 return 123.4")   # the latest evaluation stays
    # the trainer's in-training evaluation: counts out of eval_missions, timings left out
    row = _row(2, eval_success=12, eval_collision=3, eval_timeout=5, eval_missions=20, eval_s=1.5,
               eval_elapsed_s=300.0)
    assert records.progress_line(row, 3000, [row], NAVIGATION).endswith(
        "| eval success 12/20 collision 3/20 timeout 5/20")


def test_compiling_line_on_a_log_and_on_a_terminal(clock):
    s = _Stream(tty=False)
    bar = records.Progress(1000, NAVIGATION, stream=s)
    with bar.compiling():
        clock[0] += 17.25
    assert s.getvalue() == "compiling (first call) ...\ncompiled in 17.2 s\n"
    t = _Stream(tty=True)
    bar = records.Progress(1000, NAVIGATION, stream=t)
    with bar.compiling():
        clock[0] += 3.0
    assert t.getvalue().startswith("compiling (first call) ...") and t.getvalue().endswith("done in 3.0 s\n")
    off = _Stream(tty=True)
    with records.Progress(1000, NAVIGATION, stream=off, enabled=False).compiling():
        pass
    assert off.getvalue() == ""


def test_steps_round_to_whole_iterations_not_chunks_and_say_so():
    acfg = agents.make_config("td3", "parallel")          # update_every 1
    tcfg = config.TrainConfig(num_envs=512, total_steps=100_000, chunk_steps=97)
    sched = config.schedule(tcfg, acfg)
    assert sched.num_chunks * sched.steps_per_chunk == 100_352   # 196 iterations of 512 (was 148,992)
    assert (sched.num_chunks, sched.chunk_iters) == (4, 49)
    note = records.schedule_note(100_000, sched, 512)
    assert "running 100,352 env steps, not 100,000" in note and "512 envs" in note
    exact = config.TrainConfig(num_envs=512, total_steps=512 * 97 * 3, chunk_steps=97)
    s2 = config.schedule(exact, acfg)
    assert (s2.chunk_iters, s2.num_chunks) == (97, 3) and records.schedule_note(exact.total_steps, s2, 512) is None
    hrse = agents.make_config("ddpg", "hrse")             # update_every 5
    s3 = config.schedule(config.TrainConfig(algo="ddpg", preset="hrse", num_envs=1, total_steps=80_000,
                                            chunk_steps=5000), hrse)
    assert s3.num_chunks * s3.steps_per_chunk == 80_000 and s3.chunk_iters * 5 <= 5000
