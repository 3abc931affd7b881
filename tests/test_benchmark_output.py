"""Benchmark output a reader can trust: results go to --out (quick runs to a git-ignored folder by
default), no memory slope from too few batch sizes, real versions, no empty sections."""
import pathlib
import subprocess

import pytest

from benchmarks import common, throughput

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_quick_results_default_to_a_git_ignored_folder(tmp_path):
    assert common.QUICK_DIR == common.RESULTS_DIR / "quick"
    probe = common.QUICK_DIR / "quick.json"
    r = subprocess.run(["git", "check-ignore", "-q", str(probe)], cwd=ROOT)
    assert r.returncode == 0, "benchmarks/results/quick/ must be git-ignored"
    r = subprocess.run(["git", "check-ignore", "-q", str(common.RESULTS_DIR / "cpu-2core.json")], cwd=ROOT)
    assert r.returncode == 1, "the committed full results must stay tracked"
    assert common.out_dir(str(tmp_path / "x" / "y")) == tmp_path / "x" / "y" and (tmp_path / "x" / "y").is_dir()


def test_versions_come_from_the_installed_distributions():
    v = common.versions()
    assert {"python", "jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "numpy"} <= set(v)
    assert "mujoco.mjx" not in v and all(x and x != "?" for x in v.values())


def test_memory_slope_needs_three_spread_batch_sizes():
    assert common.fit_slope([1, 64], [450.0, 452.0]) is None               # the --quick sweep: two points
    assert common.fit_slope([256, 1024, 2048], [500, 506, 514]) is not None  # spread 8x: fitted
    assert common.fit_slope([512, 1024, 2048], [500, 506, 514]) is None  # spread 4x
    assert common.fit_slope([256, 1024, 1024], [500, 506, 507]) is None    # two distinct sizes
    slope = common.fit_slope([1024, 4096, 16384], [502.0, 530.0, 625.0])
    assert abs(slope * 1000 - 7.93) < 0.01                                 # MB per 1000 envs, least squares


def _row(n, rss):
    s = {"median": 1000.0, "min": 900.0, "max": 1100.0, "n": 2}
    return {"kind": "jax", "world": "corridor", "mode": "kinematic", "n": n, "T": 10, "steps_per_s": s,
            "compile_s": 1.0, "peak_rss_mb": rss, "peak_rss_before_batch_mb": 400.0}


def _doc(results):
    doc = {"name": "t", "timestamp": "now", "machine": {"cpu_model": "cpu", "logical_cores": 2},
           "load_average_start": [1, 1, 1], "load_average_end": [1, 1, 1], "wall_s": 1.0,
           "versions": common.versions(), "results": results}
    doc["analysis"] = throughput.analyse(results)
    return doc


def test_quick_markdown_has_no_fitted_slope_and_no_empty_targets():
    md = throughput.markdown(_doc([_row(1, 450.0), _row(64, 561.7)]))
    assert "marginal not fitted" in md and "MB per 1000 envs" not in md
    assert "## Targets" not in md and "{}" not in md
    assert "mujoco-mjx" in md and "?" not in md.split("Versions:")[1].splitlines()[0]


def test_full_sweep_markdown_fits_over_the_largest_three_sizes():
    rows = [_row(n, r) for n, r in [(1, 450.0), (16, 535.0), (256, 541.0), (1024, 502.0), (4096, 530.0),
                                    (16384, 625.0)]]
    md = throughput.markdown(_doc(rows))
    assert "marginal 7.93 MB per 1000 envs (least-squares slope of peak RSS over N = [1024, 4096, 16384])" in md
    assert "## Targets" in md   # the 4096-env corridor row is a target row


@pytest.mark.slow
def test_dynamic_quick_writes_json_and_markdown_into_out(tmp_path):
    """`python -m benchmarks.dynamic --quick --out DIR` (native physics, 1 and 4 envs; 4.5 min at load 27)."""
    import json
    import sys
    r = subprocess.run([sys.executable, "-m", "benchmarks.dynamic", "--quick", "--out", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((tmp_path / "dynamic-quick.json").read_text())
    assert [(x["physics"], x["envs"]) for x in doc["results"]] == [("native", 1), ("native", 4)]
    assert all(x["steps_per_s"] > 0 for x in doc["results"]) and doc["versions"]["mujoco-mjx"]
    assert "| native | 4 |" in (tmp_path / "dynamic-quick.md").read_text()
