"""The blinded suite's scorer on hand-made reports: what it counts as named,
tied, covered, and how it scores the baseline parameters' intervals."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _suite():
    spec = importlib.util.spec_from_file_location(
        "diagnosis_suite", ROOT / "bench" / "diagnosis" / "suite.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _report(effect: str, candidates: list[dict], base: dict, tied=None) -> dict:
    verdict = {"effect": effect, "detected": effect != "none", "blind_spots": []}
    if tied:
        verdict["candidates"] = tied
    return {
        "verdict": verdict,
        "candidates": candidates,
        "baseline": {"parameters": base},
        "before": {"chi2": 80.0, "dof": 10, "p_value": 1e-6},
        "after": {"chi2": 12.0} if effect != "none" else None,
        "located": {"experiments_alone": {"drum": {"p_value": 0.5}}},
        "provenance": {"analysis_s": 1.0},
    }


def _cohesion(value: float, lo: float, hi: float, corrected: dict) -> dict:
    return {
        "effect": "cohesion",
        "parameters": [{"value": value, "interval90": [lo, hi]}],
        "corrected_baseline": corrected,
    }


def test_score_counts_names_ties_and_the_intervals_that_hold_the_truth(tmp_path):
    suite = _suite()
    answers = {
        "case-a": {"label": "null-00", "effect": None, "phi": [],
                   "theta": {"sliding_friction": 0.5, "rolling_friction": 0.1}},
        "case-b": {"label": "cohesion-small", "effect": "cohesion", "phi": [1.0e5],
                   "theta": {"sliding_friction": 0.4, "rolling_friction": 0.1}},
        "case-c": {"label": "cohesion-large", "effect": "cohesion", "phi": [2.0e5],
                   "theta": {"sliding_friction": 0.4, "rolling_friction": 0.1}},
    }  # fmt: skip
    base = {
        "sliding_friction": {"value": 0.52, "interval90": [0.45, 0.60]},
        "rolling_friction": {"value": 0.20, "interval90": [0.15, 0.30]},  # misses 0.1
    }
    held = {
        "sliding_friction": {"with_effect": 0.41, "interval90": [0.3, 0.5]},
        "rolling_friction": {"with_effect": 0.09, "interval90": [0.05, 0.2]},
    }
    reports = {
        "case-a": _report("none", [], base),
        # named, φ interval holds 1e5, both corrected parameters held
        "case-b": _report("cohesion", [_cohesion(1.1e5, 0.9e5, 1.3e5, held)], base),
        # tied with wall friction, φ interval misses 2e5
        "case-c": _report(
            "indistinguishable",
            [_cohesion(1.5e5, 1.4e5, 1.6e5, held)],
            base,
            tied=["cohesion", "wall_friction"],
        ),
    }
    (tmp_path / "answers").mkdir()
    (tmp_path / "reports").mkdir()
    (tmp_path / "answers" / "answers.json").write_text(json.dumps(answers))
    for name, rep in reports.items():
        (tmp_path / "reports" / f"{name}.json").write_text(json.dumps(rep))

    s = suite.score(tmp_path)

    assert s["null_named_effect"] == 0
    assert s["top1_accuracy"] == 0.5
    assert s["correct_or_tied"] == 1.0
    assert s["interval_coverage"] == 0.5
    # the null's baseline holds sliding, not rolling; the named case holds both
    # (the tied case is not scored for its corrected parameters)
    assert s["theta_interval_coverage"] == {"null": [1, 2], "named": [2, 2]}
    rows = {r["label"]: r for r in s["rows"]}
    assert rows["null-00"]["theta_interval_covers_truth"] == {
        "sliding_friction": True,
        "rolling_friction": False,
    }
