"""The corridor command as two processes over loopback (jax.distributed, gloo; the README's "Scaling"
example, at a tiny size): one run spread over both, with and without --devices, and only process 0
writes the run directory. Before: with --devices 2 process 1 failed in jax.make_array_from_callback
(its devices held no shard) and both aborted at the shutdown barrier; without --devices each process
trained on its own and both wrote the same directory."""
import csv
import json
import os
import pathlib
import socket
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
TINY = ["--num-envs", "4", "--steps", "32", "--chunk-steps", "4", "--eval-missions", "1", "--eval-steps", "3",
        "--no-progress", "--set", "batch_size=8", "buffer_size=256", "learning_starts=8", "random_steps=8",
        "actor_hidden=8,8", "critic_hidden=8,8"]
TIMEOUT_S = 480  # both processes, compile included (about 3 min on a loaded 2-core machine)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("devices", [[], ["--devices", "2"]], ids=["no-devices-flag", "devices-2"])
def test_two_processes_train_one_run_and_process_0_writes_it(tmp_path, devices):
    out = tmp_path / "run"
    port = _free_port()
    procs = []
    for i in range(2):
        env = dict(os.environ, PYTHONPATH=str(ROOT), JAXNAV_COMPILE_CACHE="off", JAX_PLATFORMS="cpu",
                   JAXNAV_COORDINATOR=f"127.0.0.1:{port}", JAXNAV_NUM_PROCESSES="2", JAXNAV_PROCESS_ID=str(i))
        env.pop("XLA_FLAGS", None)
        procs.append(subprocess.Popen([sys.executable, "-m", "experiments.corridor", *TINY, *devices,
                                       "--out", str(out)], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True))
    try:
        logs = [p.communicate(timeout=TIMEOUT_S)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    assert [p.returncode for p in procs] == [0, 0], "\n---\n".join(log[-3000:] for log in logs)
    assert f"process 1 of 2: trained 32 env steps; process 0 writes {out}" in logs[1]
    assert f"wrote {out}" in logs[0] and "wrote " not in logs[1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["processes"] == 2 and summary["devices"] == 2 and summary["env_steps"] == 32
    with open(out / "metrics.csv") as f:
        chunks = [r["chunk"] for r in csv.DictReader(f)]
    assert chunks == ["0", "1"]  # one writer: each chunk once
    assert len(list((out / "tb").iterdir())) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # nothing else written (e.g. runs/)
