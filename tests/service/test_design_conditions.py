"""A diagnosis design runs every measured condition equally often."""

import json
from collections import Counter
from pathlib import Path

import pytest

from service.diagnosis import load_recording, plan_experiments
from surrogate.design import latin_hypercube

TEMPLATE = (
    Path(__file__).parents[2]
    / "examples/recordings/p7_twin_template_known_density.json"
)


@pytest.mark.parametrize("n", [15, 16, 24])
def test_unevenly_spaced_levels_get_equal_shares(n: int) -> None:
    rec = load_recording(json.loads(TEMPLATE.read_text()))
    drum = next(p for p in plan_experiments(rec, {}) if p.exp.id == "drum")
    assert drum.cond_levels["rpm"] == [10.0, 20.0, 35.0]  # 10 and 20 rpm lie close
    col = latin_hypercube(drum.dim, n, seed=3).unit[:, len(drum.theta_idx)]
    counts = Counter(drum.cond_from_unit([u])["rpm"] for u in col)
    assert set(counts) == {10.0, 20.0, 35.0}
    assert max(counts.values()) - min(counts.values()) <= 1


def test_the_ends_of_the_unit_interval_are_the_end_levels() -> None:
    rec = load_recording(json.loads(TEMPLATE.read_text()))
    drum = next(p for p in plan_experiments(rec, {}) if p.exp.id == "drum")
    assert drum.cond_from_unit([0.0])["rpm"] == 10.0
    assert drum.cond_from_unit([1.0])["rpm"] == 35.0
    assert drum.cond_from_unit([0.5])["rpm"] == 20.0
