"""Replicate runs are spread over the measured conditions."""

from service.diagnosis import replicate_rows


def test_every_condition_gets_three_replicates():
    conds = [{"rpm": r} for r in (200, 200, 200, 200, 300, 400, 400, 400)]
    rows = replicate_rows(conds, 3)
    assert rows == [0, 1, 2, 4, 4, 4, 5, 6, 7]  # 300 rpm has one design row


def test_a_design_at_one_condition_gets_its_minimum():
    conds = [{"h": 0.016}] * 12
    assert replicate_rows(conds, 2) == [0, 1, 2]
    assert replicate_rows(conds, 5) == [0, 1, 2, 3, 4]
    assert replicate_rows(conds[:2], 3) == [0, 0, 1]
