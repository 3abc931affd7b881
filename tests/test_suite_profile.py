"""benchmarks.suite: the profile's sitecustomize charges JAX's compile events to the running test (in the
process and in subprocesses), and the summary adds them up per file."""
import json
import os
import subprocess
import sys

from benchmarks import suite


def test_summary_charges_subprocesses_to_the_test_that_started_them(tmp_path):
    (tmp_path / "tests.json").write_text(json.dumps({"tests/test_a.py::t1": 3.0, "tests/test_a.py::t2": 1.0,
                                                    "tests/test_b.py::t": 4.0}))
    ev = {"trace_s": 0.5, "lower_s": 0.25, "compile_s": 1.0, "compilations": 2, "cache_hits": 1}
    # a worker: events during two tests of two files
    (tmp_path / "proc-1.json").write_text(json.dumps({"started_in_test": "", "cpu_s": 9.0, "by_test": {
        "tests/test_a.py::t1": ev, "tests/test_b.py::t": ev}}))
    # a subprocess started by test_b's test: its events are test_b's whatever they are keyed by
    (tmp_path / "proc-2.json").write_text(json.dumps({"started_in_test": "tests/test_b.py::t", "cpu_s": 2.5,
                                                      "by_test": {"tests/test_b.py::t": ev}}))
    doc = suite.summarize(tmp_path)
    a, b = doc["files"]["tests/test_a.py"], doc["files"]["tests/test_b.py"]
    assert (a["tests"], a["test_s"], a["jax_s"], a["compilations"], a["subprocesses"]) == (2, 4.0, 1.75, 2, 0)
    assert (b["tests"], b["test_s"], b["jax_s"], b["compile_s"], b["cache_hits"]) == (1, 4.0, 3.5, 2.0, 2)
    assert (b["subprocesses"], b["subprocess_cpu_s"]) == (1, 2.5)
    assert a["share_of_tests"] == b["share_of_tests"] == 0.5
    assert doc["totals"]["compilations"] == 6
    assert "| tests/test_a.py | 2 | 4 | 50% | 2 (1) | 2 (1) | 0 |" in suite.markdown(
        dict(doc, pytest="python -m pytest -q", wall_s=5.0, returncode=0))
    assert [r["file"] for r in doc["rows"]] == ["tests/test_a.py", "tests/test_b.py", "all"]
    assert doc["rows"][-1]["jax_share"] == round(5.25 / 8.0, 3)


def test_sitecustomize_records_a_jit_compile_under_the_current_test(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(suite.SITECUSTOMIZE)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]),
               JAXNAV_SUITE_PROFILE=str(tmp_path), PYTEST_CURRENT_TEST="tests/test_x.py::t (call)")
    code = "import jax, jax.numpy as jnp; jax.jit(lambda x: x * 2 + 1)(jnp.ones(3)).block_until_ready()"
    subprocess.run([sys.executable, "-c", code], env=env, check=True)
    (proc,) = [json.loads(p.read_text()) for p in tmp_path.glob("proc-*.json")]
    assert proc["started_in_test"] == "tests/test_x.py::t"
    row = proc["by_test"]["tests/test_x.py::t"]
    assert row["compilations"] >= 1 and row["compile_s"] > 0 and row["trace_s"] > 0
