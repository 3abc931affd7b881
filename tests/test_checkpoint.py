"""Checkpoints sized for people: the replay buffer's unwritten tail and its duplicated next
observations are not stored, and everything reads back bit for bit; the smaller checkpoint
without the replay buffer says its resume is not exact; the old format still loads."""
import json
from typing import NamedTuple

import jax
import numpy as np
import pytest

from jaxnav.trainer import checkpoint


class Data(NamedTuple):
    obs: np.ndarray
    action: np.ndarray
    next_obs: np.ndarray


class Replay(NamedTuple):
    data: Data
    pos: np.ndarray
    size: np.ndarray


class Carry(NamedTuple):
    agent: dict
    replay: Replay
    key: np.ndarray


N, CAP, OBS = 16, 40_000, 28   # num_envs, capacity, observation size (obs: 4.5 MB)


def _carry(filled: int, seed=0):
    """A ring written `filled` transitions deep by N envs stepping in turn: next_obs of row i
    is obs of row i + N, except where an episode reset (and at the ring's write position)."""
    rng = np.random.default_rng(seed)
    steps = filled // N   # filled: a multiple of N
    traj = rng.normal(size=(steps + 1, N, OBS)).astype(np.float32)
    traj[3 % (steps + 1), 2, :5] = [-0.0, np.nan, np.inf, -np.inf, 1e-45]  # bit patterns that must survive
    obs = np.zeros((CAP, OBS), np.float32)
    nxt = np.zeros((CAP, OBS), np.float32)
    for t in range(steps):
        rows = (t * N + np.arange(N)) % CAP
        obs[rows] = traj[t]
        nxt[rows] = traj[t + 1]
        reset = rng.random(N) < 0.02   # a reset: the true s' is not the next row's s
        nxt[rows[reset]] = rng.normal(size=(int(reset.sum()), OBS))
    action = np.zeros((CAP, 2), np.float32)
    action[:min(filled, CAP)] = rng.uniform(-1, 1, (min(filled, CAP), 2))
    agent = {"w": rng.normal(size=(64, 64)).astype(np.float32), "step": np.int32(7)}
    return Carry(agent, Replay(Data(obs, action, nxt), np.int32(filled % CAP), np.int32(min(filled, CAP))),
                 np.array([1, 2], np.uint32))


def _meta():
    return {"train_config": {"num_envs": N}, "chunk": 3}


def _bitwise_equal(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape and x.dtype == y.dtype
        assert x.tobytes() == y.tobytes()


@pytest.mark.parametrize("filled", [0, 4000, CAP - N, 3 * CAP + N])  # empty, a tenth, nearly full, wrapped
def test_round_trip_is_bit_identical_and_small(tmp_path, filled):
    carry = _carry(filled)
    path = str(tmp_path / checkpoint.CHECKPOINT)
    sizes = checkpoint.save(path, carry, _meta())
    back, meta = checkpoint.load(path, jax.tree.map(np.zeros_like, carry))
    _bitwise_equal(carry, back)
    assert meta["chunk"] == 3 and meta["replay_saved"] is True
    plain = sum(np.asarray(x).nbytes for x in jax.tree.leaves(carry))
    used = min(filled, CAP) / CAP
    # obs and action once for the written part, next_obs only where it is not the next row's obs
    assert sizes["bytes"] < plain * (0.55 * used + 0.05), (sizes, plain)
    assert sizes["bytes"] == (tmp_path / checkpoint.CHECKPOINT).stat().st_size


def test_without_replay_is_smaller_and_warns_that_resume_is_not_exact(tmp_path):
    carry = _carry(CAP)
    path = str(tmp_path / checkpoint.CHECKPOINT)
    full = checkpoint.save(path, carry, _meta())["bytes"]
    small = checkpoint.save(path, carry, _meta(), replay=False)
    assert small["bytes"] < full / 20 and small["replay_bytes"] == 0
    assert "without the replay buffer" in checkpoint.describe(path, small)
    assert "not bit-identical" in checkpoint.describe(path, small)
    template = _carry(0, seed=1)
    with pytest.warns(UserWarning, match="not bit-identical"):
        back, meta = checkpoint.load(path, template)
    assert meta["replay_saved"] is False
    _bitwise_equal(back.replay, template.replay)   # the template's (fresh) buffer
    _bitwise_equal(back.agent, carry.agent)


def test_compressed_and_legacy_files_load(tmp_path):
    carry = _carry(4000)
    template = jax.tree.map(np.zeros_like, carry)
    path = str(tmp_path / "c.npz")
    checkpoint.save(path, carry, _meta(), compress=True)
    _bitwise_equal(checkpoint.load(path, template)[0], carry)
    legacy = str(tmp_path / "legacy.npz")   # format 1: every leaf as is, no recipe
    arrays = {f"leaf_{i:05d}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(carry))}
    np.savez(legacy, meta=np.frombuffer(json.dumps(_meta()).encode(), np.uint8), **arrays)
    _bitwise_equal(checkpoint.load(legacy, template)[0], carry)


def test_wrong_configuration_is_refused(tmp_path):
    path = str(tmp_path / checkpoint.CHECKPOINT)
    checkpoint.save(path, _carry(100), _meta())
    bad = _carry(100)._replace(key=np.zeros(3, np.uint32))
    with pytest.raises(ValueError, match=r"expected \(3,\) uint32"):
        checkpoint.load(path, bad)
