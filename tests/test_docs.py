"""The documentation: generated tables equal their committed JSON, links resolve, the README stays
short and free of run logs, its Train example runs, and the API reference builds."""
import json
import os
import pathlib
import re
import subprocess
import sys

import pytest

from experiments import reproduce

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
# what a user document must not hold: run logs (dates, times, loads), issue numbers, who ran what
LOG_WORDS = re.compile(r"this session|last session|previous session|the lead|UTC|load [0-9]|issue [0-9]")


def test_committed_tables_equal_what_reproduce_docs_generates(tmp_path):
    """`python -m experiments.reproduce --docs` would change nothing: every table is its JSON's."""
    results = json.loads((ROOT / "docs" / "results" / "results.json").read_text())
    stale = [str(p.relative_to(ROOT)) for p in PAGES if reproduce.render(p.read_text(), results) != p.read_text()]
    if reproduce.write_report(results, str(tmp_path)) != (ROOT / "docs" / "results" / "report.md").read_text():
        stale.append("docs/results/report.md")
    assert not stale, f"run python -m experiments.reproduce --docs: tables out of date in {stale}"


def test_every_table_marker_is_known_and_closed():
    for page in PAGES:
        names = re.findall(r"^<!-- table: (.*?) -->$", page.read_text(), re.M)
        assert len(names) == page.read_text().count("\n<!-- /table -->"), page
        unknown = [n for n in names if n not in reproduce.TABLES]
        assert not unknown, f"{page.relative_to(ROOT)}: no generator for tables {unknown}"


def test_page_tables_say_which_json_is_missing(monkeypatch, tmp_path):
    """A study page's generator without its JSON gives a one-line note naming the file, not a traceback."""
    from experiments import docs_tables
    monkeypatch.setattr(docs_tables, "ROOT", str(tmp_path))
    for name, make in docs_tables.PAGE_TABLES.items():
        text = make({})
        assert text.startswith("(") and "\n" not in text and ".json" in text, (name, text)


def test_docs_hold_no_run_logs():
    hits = [f"{p.relative_to(ROOT)}: {m.group(0)!r}" for p in PAGES for m in LOG_WORDS.finditer(p.read_text())]
    assert not hits, hits




def test_relative_links_resolve():
    missing = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            if not path.exists():
                missing.append(f"{page.relative_to(ROOT)} -> {target}")
    assert not missing, missing


def test_readme_is_short_and_keeps_its_sections():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    for heading in ("## Install and run", "## Studies", "## Environments", "## Train", "## Use from Gymnasium / SB3",
                    "## Scaling", "## Extending jaxnav", "## Layout"):
        assert heading in text, heading
    assert ".venv/bin/pip install -e '.[test]' && .venv/bin/python -m pytest -q" in text  # what .ci/run does


def test_readme_train_block_runs():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Train"):]
    section = section[:section.index("\n## ", 1)]
    (block,) = re.findall(r"```python\n(.*?)```", section, re.S)
    scope = {}
    exec(compile(block, "README.md (Train)", "exec"), scope)
    ev = scope["ev"]
    assert ev["success"] + ev["collision"] + ev["timeout"] == 20


def test_api_reference_builds(tmp_path):
    """pdoc renders the docstrings as docs/README.md says (not committed: it is regenerated from the code,
    and a committed copy would only go stale)."""
    pytest.importorskip("pdoc")
    text = (ROOT / "docs" / "README.md").read_text()
    (command,) = re.findall(r"PDOC_ALLOW_EXEC=1 python -m pdoc (.*?) -o docs/api", text)
    r = subprocess.run([sys.executable, "-m", "pdoc", *command.split(), "-o", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=900,
                       env={**os.environ, "PDOC_ALLOW_EXEC": "1"})   # mujoco's glfw probes a library at import
    assert r.returncode == 0, r.stderr[-2000:]
    for page in ("jaxnav.html", "jaxnav/trainer.html", "jaxnav/envs.html", "jaxnav/baselines.html"):
        assert (tmp_path / page).exists(), page
    assert "random_policy" in (tmp_path / "jaxnav" / "baselines.html").read_text()
