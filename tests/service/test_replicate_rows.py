"""Replicate runs are spread over the measured conditions."""

from collections import Counter

from service.diagnosis import REPLICATES_MIN, REPLICATES_PER_CONDITION, replicate_rows


def test_every_condition_gets_an_even_share_of_the_replicates():
    conds = [{"rpm": r} for r in (200, 200, 200, 200, 300, 400, 400, 400)]
    rows = replicate_rows(conds, 3)
    assert len(rows) == REPLICATES_MIN == 12
    # four each: 300 rpm has one design row, repeated four times
    assert rows == [0, 1, 2, 3, 4, 4, 4, 4, 5, 5, 6, 7]


def test_many_conditions_get_the_minimum_each():
    conds = [{"rpm": float(i % 5)} for i in range(20)]
    rows = replicate_rows(conds, 3)
    per = Counter(conds[i]["rpm"] for i in rows)
    assert set(per.values()) == {REPLICATES_PER_CONDITION}


def test_a_design_at_one_condition_gets_its_minimum():
    conds = [{"h": 0.016}] * 12
    assert replicate_rows(conds, 2) == list(range(12))
    assert len(replicate_rows(conds, 20)) == 20
    assert replicate_rows(conds[:2], 3) == [0] * 6 + [1] * 6
