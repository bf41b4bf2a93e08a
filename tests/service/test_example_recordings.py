"""Every example recordings file loads, and each of its experiments builds a
simulation (walls, particles, time step) at the middle of the parameter box."""

import json
from pathlib import Path

import numpy as np
import pytest

from dem_core.scenarios import bulk_density, drum_aor, load_config, planetary_mill
from service.diagnosis import (
    _config,
    _distinct_conditions,
    free_parameters,
    load_recording,
    plan_experiments,
)

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples/recordings").glob("*.json"))
BUILD = {
    "bulk_density": bulk_density.build,
    "drum_aor": drum_aor.build,
    "planetary_mill": planetary_mill.build,
}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_recording_builds_every_experiment(path: Path):
    rec = load_recording(json.loads(path.read_text()))
    free, fields = free_parameters(rec)
    middle = np.full(len(free), 0.5)
    built = 0
    for plan in plan_experiments(rec, {}):
        if plan.empty:
            continue
        cfg = load_config(
            _config(
                plan, free, middle, _distinct_conditions(plan)[0], None, 0.0, 0, fields
            )
        )
        out = BUILD[cfg.scenario](cfg)
        sim = out[0] if isinstance(out, tuple) else out
        assert sim.n > 0, plan.exp.id
        built += 1
    assert built > 0
