"""Data-parallel training (jaxnav.trainer.distributed): 2 CPU devices in one process and 2 processes over
loopback (jax.distributed, gloo) against the plain single-device run with the same global batch.

Tolerance: the partitioned runs add the same numbers in another order inside the gradient and loss
reductions, so parameters agree to float32 rounding compounded over the run's few updates (measured
1.2e-5 of the scale, both ways; asserted 1e-4 relative to each parameter array's scale); the two
processes of one run hold bit-identical parameters (replicated arithmetic on all-reduced values).
"""
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from jaxnav.trainer import distributed

WORKER = os.path.join(os.path.dirname(__file__), "distributed_worker.py")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _env():
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""), JAX_PLATFORMS="cpu")
    env.pop("XLA_FLAGS", None)
    return env


def _run(args):
    return subprocess.Popen([sys.executable, WORKER, *map(str, args)], env=_env(), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait(procs, timeout=1500):  # generous: compiles take minutes on a loaded machine
    for p in procs:
        out, _ = p.communicate(timeout=timeout)
        assert p.returncode == 0, out[-3000:]


def _params(path):
    z = np.load(path)
    return [z[k] for k in sorted((k for k in z.files if k[0] == "p" and k[1:].isdigit()), key=lambda k: int(k[1:]))], z


def _close(a, b, rtol=1e-4):
    for x, y in zip(a, b):
        assert x.shape == y.shape
        if x.dtype.kind == "f":
            scale = max(float(np.max(np.abs(x))), 1e-3)
            assert float(np.max(np.abs(x.astype(np.float64) - y))) <= rtol * scale, (x.shape, scale)
        else:
            np.testing.assert_array_equal(x, y)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The reference (1 device) then 2 forced devices in one process; 2 processes x 1 device beside it."""
    d = tmp_path_factory.mktemp("dist")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    procs = [_run([d / "two.npz", 2, "--forced", 2, "--reference", d / "ref.npz"])]
    procs += [_run([d / f"proc{i}.npz", 2, "--process", i, "--processes", 2, "--port", port]) for i in range(2)]
    _wait(procs)
    return {k: _params(d / f"{k}.npz") for k in ("ref", "two", "proc0", "proc1")}


def test_two_devices_match_one(runs):
    ref, zr = runs["ref"]
    two, z2 = runs["two"]
    assert int(z2["devices"]) == 2 and "data" in str(z2["obs_spec"])
    assert int(z2["updates"]) == int(zr["updates"]) > 0
    assert list(zr["restarts"]) == list(z2["restarts"]) == [0, 1, 1]  # TrainConfig.restart_after on a sharded carry
    _close(ref, two)
    np.testing.assert_allclose(z2["critic_loss"], zr["critic_loss"], rtol=1e-4)


def test_two_processes_hold_identical_parameters_and_match_one(runs):
    p0, z0 = runs["proc0"]
    p1, z1 = runs["proc1"]
    assert int(z0["processes"]) == 2 and int(z0["devices"]) == 2
    assert int(z0["local_envs"]) == int(z1["local_envs"]) == 8   # each process steps half of the 16 envs
    for a, b in zip(p0, p1):
        np.testing.assert_array_equal(a, b)
    assert list(z0["restarts"]) == list(z1["restarts"]) == [0, 1, 1]
    _close(runs["ref"][0], p0)
    np.testing.assert_allclose(z0["critic_loss"], runs["ref"][1]["critic_loss"], rtol=1e-4)


def test_devices_flag_and_bad_input():
    assert distributed.devices_from_argv(["--num-envs", "8", "--devices", "4"]) == 4
    assert distributed.devices_from_argv(["--devices=2"]) == 2
    assert distributed.devices_from_argv(["--steps", "10"]) is None
    for bad in (["--devices", "0"], ["--devices=x"]):
        with pytest.raises(ValueError, match="--devices"):
            distributed.devices_from_argv(bad)
    with pytest.raises(ValueError, match="process"):
        distributed.initialize("127.0.0.1:1", num_processes=2, process_id=None)
    with pytest.raises(ValueError, match="not in"):
        distributed.initialize("127.0.0.1:1", num_processes=2, process_id=2)
    assert distributed.initialize() is False   # no coordinator: single process, nothing to do
    with pytest.raises(ValueError, match="available"):
        distributed.make_mesh(64)


def test_batch_must_divide_over_devices():
    class TwoDeviceMesh:   # check_divisible reads only the mesh's device count
        devices = np.zeros(2)
    distributed.check_divisible(8, 4, TwoDeviceMesh())
    with pytest.raises(ValueError, match="num_envs=7 must be a multiple"):
        distributed.check_divisible(7, 4, TwoDeviceMesh())
    with pytest.raises(ValueError, match="batch_size=5 must be a multiple"):
        distributed.check_divisible(8, 5, TwoDeviceMesh())
