"""The diagnosis run cache trusts only runs of the engine that reads it."""

import json

from dem_core.fingerprint import engine_fingerprint
from service.diagnosis import RunCache


def test_runs_come_back_with_their_engine(tmp_path):
    cache = RunCache(tmp_path)
    cache.put("k1", {"value": 35.0})
    row = json.loads((tmp_path / "dem_runs.jsonl").read_text())
    assert row["engine"] == engine_fingerprint()
    again = RunCache(tmp_path)
    assert again.runs == {"k1": {"value": 35.0}}
    assert again.stale == 0


def test_runs_of_another_engine_or_of_none_are_not_reused(tmp_path):
    rows = [
        {"key": "old", "engine": "0123456789abcdef", "outputs": {"value": 1.0}},
        {"key": "unstamped", "outputs": {"value": 2.0}},
        {"key": "now", "engine": engine_fingerprint(), "outputs": {"value": 3.0}},
    ]
    text = "\n".join(json.dumps(r) for r in rows) + "\n" + '{"key": "cut sh'
    (tmp_path / "dem_runs.jsonl").write_text(text)
    cache = RunCache(tmp_path)
    assert cache.runs == {"now": {"value": 3.0}}
    assert cache.stale == 2


def test_the_fingerprint_is_a_stable_digest():
    fp = engine_fingerprint()
    assert len(fp) == 16
    assert int(fp, 16) >= 0
    engine_fingerprint.cache_clear()
    assert engine_fingerprint() == fp
