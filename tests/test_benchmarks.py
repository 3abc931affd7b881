"""Smoke test: `python -m benchmarks.throughput --quick` runs end to end and writes its three outputs.

It checks that the script works and its output is well formed, not how fast anything is: the
numbers depend on the machine and its load.
"""
import json
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    proc = subprocess.run([sys.executable, "-m", "benchmarks.throughput", "--quick", "--name", "smoke",
                           "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    return proc, out


def test_quick_exits_cleanly(quick_run):
    proc, _ = quick_run
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]


def test_quick_writes_json_md_png(quick_run):
    _, out = quick_run
    doc = json.loads((out / "smoke.json").read_text())
    assert doc["quick"] is True
    assert doc["machine"]["logical_cores"] >= 1 and doc["machine"]["cpu_model"]
    assert len(doc["load_average_start"]) == 3
    kinds = {r["kind"] for r in doc["results"]}
    assert {"jax", "native", "pyloop"} <= kinds
    for r in doc["results"]:
        assert "error" not in r, r
        s = r["steps_per_s"]
        assert 0 < s["min"] <= s["median"] <= s["max"]
    jax_rows = [r for r in doc["results"] if r["kind"] == "jax"]
    assert all(r["compile_s"] > 0 and r["peak_rss_mb"] > 0 for r in jax_rows)
    assert doc["analysis"]["ratios"] and doc["analysis"]["memory"]
    md = (out / "smoke.md").read_text()
    assert "| corridor | kinematic |" in md
    assert (out / "smoke.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_native_peer_sees_the_same_scan(quick_run):
    """The rangefinder model used by the native baseline reproduces jaxnav's lidar at the start pose."""
    _, out = quick_run
    doc = json.loads((out / "smoke.json").read_text())
    native = [r for r in doc["results"] if r["kind"] == "native"]
    assert native
    for r in native:
        assert r["start_scan_max_abs_diff_vs_jaxnav"] < 1e-3, r


def test_training_quick(tmp_path):
    """`python -m benchmarks.training --quick` (one small TD3 row) runs and writes its outputs."""
    proc = subprocess.run([sys.executable, "-m", "benchmarks.training", "--quick", "--algos", "td3",
                           "--name", "tsmoke", "--out", str(tmp_path)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    doc = json.loads((tmp_path / "tsmoke.json").read_text())
    (row,) = doc["results"]
    assert row["algo"] == "td3" and row["steps_per_s"]["median"] > 0 and row["updates"] > 0
    assert (tmp_path / "tsmoke.md").exists() and (tmp_path / "tsmoke.png").exists()


def test_scaling_quick_env_and_update_rows(tmp_path):
    """`python -m benchmarks.scaling --quick --kinds env,update --one-core`: env rows on one device, on two
    devices as one global batch (gspmd) and as one batch per device (shard_map), and on one device pinned to
    one core; the TD3 learner alone (update rows) on one and two devices and pinned to one core. Each is a
    measured row with its ratio to one device and the cores it kept busy."""
    proc = subprocess.run([sys.executable, "-m", "benchmarks.scaling", "--quick", "--kinds", "env,update",
                           "--devices", "1,2", "--draws", "exact", "--one-core", "--name", "smoke",
                           "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads((tmp_path / "smoke.json").read_text())
    rows = {(t["kind"], t["devices"], t["partition"], t["cores"]): t for t in doc["table"]}
    assert set(rows) == {("env", 1, "gspmd", None), ("env", 2, "gspmd", None), ("env", 2, "shard_map", None),
                         ("env", 1, "gspmd", 1), ("update", 1, "-", None), ("update", 2, "-", None),
                         ("update", 1, "-", 1)}
    assert all(t["env_steps_per_s"] > 0 and t["vs_one_device"] > 0 for t in rows.values())
    assert rows[("env", 1, "gspmd", None)]["vs_one_device"] == 1.0
    assert rows[("update", 1, "-", None)]["vs_one_device"] == 1.0
    # the reference rows pinned to one core keep at most that core busy
    assert 0 < rows[("env", 1, "gspmd", 1)]["cpu_per_wall"] <= 1.05
    assert 0 < rows[("update", 1, "-", 1)]["cpu_per_wall"] <= 1.05
    # an update row states its learner-bound rate from the updates it timed: updates/s x envs x update_every
    # / updates_per_step (parallel: every vector step, 2 updates)
    (update_row,) = [r for r in doc["rows"] if r["kind"] == "update" and r["devices"] == 2]
    assert update_row["batch_size"] == 1024
    assert update_row["env_steps_per_s"]["median"] == pytest.approx(update_row["updates_per_s"]["median"] * 4096 / 2)
    md = (tmp_path / "smoke.md").read_text()
    assert "| shard_map |" in md and "| update | - | 2 |" in md
    assert "- update: one device pinned to 1 core runs" in md


def test_study_scale_quick_and_its_arithmetic(tmp_path):
    """`python -m benchmarks.study_scale --quick` times the DDPG update and projects the comparison;
    the multiply-adds of the study's 500-wide nets are counted layer by layer."""
    from benchmarks import study_scale
    # actor 28*500 + 2*500^2 + 500*2 = 515,000; critic 28*500 + 2*500 + 2*500^2 + 500 = 515,500
    assert study_scale.macs_per_sample(500) == 515_000 * 4 + 515_500 * 6
    proc = subprocess.run([sys.executable, "-m", "benchmarks.study_scale", "--quick", "--runs", "1,2",
                           "--out", str(tmp_path), "--name", "smoke"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads((tmp_path / "smoke.json").read_text())
    assert doc["updates_per_run"] == 15_898 and [r["runs"] for r in doc["rows"]] == [1, 2]
    for r in doc["rows"]:
        assert r["run_updates_per_s"] > 0
        assert abs(r["comparison_min"] - 2 * 5 * 15_898 / r["run_updates_per_s"] / 60) < 1e-6
    assert "| 2 |" in (tmp_path / "smoke.md").read_text()
