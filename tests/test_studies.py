"""The study scripts kept in ``studies/`` still run: the learning curve's fit reproduces its committed output."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def study_output(script: str, *args: str) -> str:
    """What ``studies/script args…`` prints, run from the repository's root (it must exit 0)."""
    done = subprocess.run(
        [sys.executable, f"studies/{script}", *args], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return done.stdout


def test_the_learning_curve_fit_reproduces_its_committed_output() -> None:
    expected = ROOT / "reports" / "studies" / "refine" / "learning_curve_output.txt"
    assert study_output("learning_curve_fit.py") == expected.read_text()


@pytest.mark.parametrize("script", ["learning_curve.py", "executable_cv.py", "edge_margin_probe.py"])
def test_a_study_without_arguments_says_how_to_run_it(script: str) -> None:
    done = subprocess.run([sys.executable, f"studies/{script}"], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode != 0 and "studies/" in (done.stdout + done.stderr)


def test_the_clutter_collisions_count_reproduces_its_committed_output() -> None:
    """The runs it counted are the ones its committed table names (a run reported later does not change it)."""
    expected = (ROOT / "reports" / "studies" / "collision_probe" / "clutter_collisions.md").read_text()
    summaries = [line.split("`")[1] for line in expected.splitlines() if line.startswith("| `")]
    assert len(summaries) >= 17
    assert study_output("clutter_collisions.py", *summaries) == expected


def test_the_clutter_first_tries_tally_reproduces_its_committed_output() -> None:
    """The plan of ``reports/studies/baxter_span/`` cites this tally; its first line is the command that made it."""
    committed = (ROOT / "reports" / "studies" / "baxter_span" / "first_tries_v0009.txt").read_text()
    command, expected = committed.split("\n", 1)
    summaries = command.split("studies/clutter_first_tries.py ", 1)[1].split()
    assert len(summaries) == 6 and "first try: 473/531 = 89.1%" in expected
    assert study_output("clutter_first_tries.py", *summaries) == expected


def test_paired_tables_checks_that_only_marked_tables_differ(tmp_path: Path) -> None:
    """``studies/paired_tables.py``: a table answered from the split may differ; any other table must not."""
    import json

    def attempt(cause: str, probability: float, split: str | None = None) -> dict:
        return {"cause": cause, "object": 0, "probability": probability, "touching_split": split}

    before = {"per_table": [
        {"seed": 1, "attempts": [attempt("success", 0.5)]},
        {"seed": 2, "attempts": [attempt("no_detection", 0.0)] * 2},
    ]}  # fmt: skip
    after = {"per_table": [
        {"seed": 1, "attempts": [attempt("success", 0.5, "none")]},
        {"seed": 2, "attempts": [attempt("slip", 0.3, "fallback"), attempt("success", 0.4, "fallback")]},
    ]}  # fmt: skip
    paths = [tmp_path / "before.json", tmp_path / "after.json", tmp_path / "changed.json"]
    changed = {"per_table": [{"seed": 1, "attempts": [attempt("slip", 0.5, "none")]}, after["per_table"][1]]}
    for path, summary in zip(paths, (before, after, changed), strict=True):
        path.write_text(json.dumps(summary))
    report = study_output("paired_tables.py", str(paths[0]), str(paths[1]))
    assert "marked ('fallback' in the second run): 1" in report
    assert "marked seeds: before 0/2 attempts lifted, after 1/2" in report
    assert "unmarked seeds that differ: 0" in report
    assert "per attempt, after minus before: +33.3 points" in report  # 1/3 lifted before, 2/3 after
    done = subprocess.run([sys.executable, "studies/paired_tables.py", str(paths[0]), str(paths[2])], cwd=ROOT,
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 1 and "unmarked seeds that differ: 1 [1]" in done.stdout
    # Marked by exclusions sent instead: no attempt of these sent any, so table 2 differs unmarked.
    done = subprocess.run([sys.executable, "studies/paired_tables.py", str(paths[0]), str(paths[1]), "excluded"],
                          cwd=ROOT, capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 1 and "unmarked seeds that differ: 1 [2]" in done.stdout


def test_paired_tables_marks_an_attempt_whose_executed_grasp_was_squared(tmp_path: Path) -> None:
    """``studies/paired_tables.py … squared``: an attempt is marked by its checks' ``squared_turn_deg``."""
    import json

    def attempt(cause: str, turn_deg: float | None) -> dict:
        return {"cause": cause, "object": 0, "probability": 0.5, "checks": {"squared_turn_deg": turn_deg}}

    before = {"per_table": [{"seed": 1, "attempts": [attempt("slip", None), attempt("success", None)]}]}
    after = {"per_table": [{"seed": 1, "attempts": [attempt("success", -12.5)]}]}
    paths = [tmp_path / "before.json", tmp_path / "after.json"]
    for path, summary in zip(paths, (before, after), strict=True):
        path.write_text(json.dumps(summary))
    report = study_output("paired_tables.py", str(paths[0]), str(paths[1]), "squared")
    assert "marked ('squared' in the second run): 1" in report and "success*" in report
    assert "per attempt, after minus before: +50.0 points" in report


def test_the_answer_reranker_fit_reproduces_its_committed_file(tmp_path: Path) -> None:
    """``reports/studies/state_candidates/reranker.json`` is what the fit makes of the committed states."""
    import json

    folder = ROOT / "reports" / "studies" / "state_candidates"
    states = sorted(str(p.relative_to(ROOT)) for p in folder.glob("states_*.json"))
    assert len(states) == 4
    out = tmp_path / "reranker.json"
    printed = study_output("fit_answer_reranker.py", "--out", str(out), *states)
    fitted, committed = json.loads(out.read_text()), json.loads((folder / "reranker.json").read_text())
    assert fitted["features"] == committed["features"] and fitted["seeds"] == committed["seeds"]
    for name in ("weights", "means", "scales"):
        assert fitted[name] == pytest.approx(committed[name], rel=1e-6, abs=1e-9)
    assert fitted["cross_validated"] == committed["cross_validated"]
    assert "the first answer 336" in printed and len(fitted["seeds"]) == 120
    command, expected = (folder / "fit_output.txt").read_text().split("\n", 1)
    assert "studies/fit_answer_reranker.py" in command and printed == expected
