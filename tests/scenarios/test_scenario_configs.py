"""Scenario configs: JSON round trip, overrides, and errors that name the field."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from dem_core import ConfigError, Gas
from dem_core.scenarios import SCENARIOS, load_config, to_dict
from dem_core.scenarios.common import SizeDistribution

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "scenarios"


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_defaults_round_trip_through_json(name):
    cfg = load_config({"scenario": name})
    text = json.dumps(to_dict(cfg))
    again = load_config(json.loads(text))
    assert again == cfg


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.json")), ids=lambda p: p.stem)
def test_shipped_examples_load(path):
    """An example is a complete config: it loads to exactly what it says."""
    data = json.loads(path.read_text())
    assert to_dict(load_config(data)) == data


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_gas_round_trips_and_partial_gas_takes_air_defaults(name):
    cfg = load_config({"scenario": name, "gas": {"density": 1.1, "viscosity": 2e-5}})
    assert cfg.gas == Gas(density=1.1, viscosity=2e-5)
    data = json.loads(json.dumps(to_dict(cfg)))
    assert data["gas"] == {"density": 1.1, "viscosity": 2e-5}
    assert load_config(data) == cfg
    assert load_config({"scenario": name}).gas is None
    assert to_dict(load_config({"scenario": name}))["gas"] is None
    air = load_config({"scenario": name}, ["gas.density=1.3"]).gas
    assert air == Gas(density=1.3)  # the viscosity of air by default


def test_overrides_set_nested_fields():
    cfg = load_config(
        {"scenario": "drum_aor"},
        ["rpm=12.5", "particle_particle.sliding_friction=0.4", "particle.size.kind=uniform",
         "particle.size.spread=0.1", "end_walls=true"],
    )  # fmt: skip
    assert cfg.rpm == 12.5
    assert cfg.particle_particle.sliding_friction == 0.4
    assert cfg.particle.size.kind == "uniform"
    assert cfg.end_walls is True


BAD = [
    ("drum_aor", {"fill_fraction": 0.0}, "`fill_fraction` must be in (0, 0.7]"),
    ("drum_aor", {"fill_fraction": 0.75}, "`fill_fraction` must be in (0, 0.7]"),
    ("drum_aor", {"rpm": 0}, "`rpm` must be in (0, 1000]"),
    ("drum_aor", {"min_surface_frames": 0}, "`min_surface_frames` must be in (0, 1]"),
    ("drum_aor", {"rpm": -3}, "`rpm` must be in (0, 1000]"),
    ("drum_aor", {"drum_diameter": 0.015}, "`drum_diameter` must be at least 10 particle diameters"),
    ("drum_aor", {"rpm": "fast"}, "`rpm` must be a number"),
    ("drum_aor", {"rpm": math.nan}, "`rpm` must be a number, not NaN"),
    ("drum_aor", {"colour": "red"}, "unknown field 'colour'"),
    ("drum_aor", {"particle": {"size": {"diameter": -1}}}, "`particle.size.diameter` must be in (0, inf)"),
    ("drum_aor", {"particle": {"material": {"name": "p", "young_modulus": 1e7, "poisson_ratio": 0.6}}},
     "`particle.material.poisson_ratio` must be in (-1, 0.5)"),
    ("drum_aor", {"particle_drum": {"restitution": 1.5, "sliding_friction": 0.5}},
     "`particle_drum.restitution` must be in (0, 1]"),
    ("drum_aor", {"particle_particle": {"restitution": 0.5, "sliding_friction": -0.1}},
     "`particle_particle.sliding_friction` must be in [0, inf)"),
    ("drum_aor", {"rolling_model": "magic"}, "`rolling_model` must be one of"),
    ("drum_aor", {"time_step": {"steps_per_contact": 3}}, "`time_step.steps_per_contact` must be in [10, 1000]"),
    ("bulk_density", {"cylinder_diameter": 0.01}, "`cylinder_diameter` must be at least 8 particle diameters"),
    ("bulk_density", {"target_bulk_density": 0}, "`target_bulk_density` must be in (0, inf)"),
    ("planetary_mill", {"n_balls": 11}, "`n_balls` must be in [0, 10]"),
    ("planetary_mill", {"ball_diameter": 0.04}, "`ball_diameter` must be smaller than the bowl"),
    ("planetary_mill", {"bowls": 3}, "`bowls` must be 1 or 2"),
    ("planetary_mill", {"disk_rpm": 0}, "`disk_rpm` must be in (0, 1500]"),
    ("planetary_mill", {"time_step": {"young_modulus_scale": 2}}, "`time_step.young_modulus_scale` must be in (0, 1]"),
    ("drum_aor", {"gas": {"density": -1.2}}, "`gas.density` must be in (0, 100]; got -1.2"),
    ("bulk_density", {"gas": {"density": -1.2, "viscosity": 1.8e-5}}, "`gas.density` must be in (0, 100]"),
    ("planetary_mill", {"gas": {"density": -1.2}}, "`gas.density` must be in (0, 100]"),
    ("planetary_mill", {"gas": {"viscosity": 0.0}}, "`gas.viscosity` must be in (0, 1]"),
    ("planetary_mill", {"gas": {"pressure": 1e5}}, "unknown field 'pressure' in `gas`"),
    ("drum_aor", {"gas": "air"}, "`gas` must be an object"),
    ("planetary_mill", {"spin_up_s": -1.0}, "`spin_up_s` must be in [0, 60]; got -1.0"),
    ("planetary_mill", {"spin_up_s": 61}, "`spin_up_s` must be in [0, 60]"),
    ("bulk_density", {"seed": -1}, "`seed` must be an integer in [0, 2^63 - 1]; got -1"),
    ("drum_aor", {"seed": -5}, "`seed` must be an integer in [0, 2^63 - 1]"),
    ("planetary_mill", {"seed": -1}, "`seed` must be an integer in [0, 2^63 - 1]"),
    ("drum_aor", {"seed": math.nan}, "`seed` must be an integer; got nan"),
    ("bulk_density", {"cylinder_diameter": 0.5, "cylinder_height": 1.0},
     "`cylinder_diameter` and `cylinder_height` would need about 3.66e+07 particles"),
    ("drum_aor", {"drum_diameter": 1e300}, "`drum_diameter`, `drum_depth` and `fill_fraction` would need"),
    ("planetary_mill", {"powder": {"particle": {"size": {"diameter": 1e-5}}}},
     "`powder.bulk_volume` would need about"),
    ("drum_aor", {"particle": {"size": {"kind": "table", "table": [[0.002, 1], [-1, 1]]}}},
     "`particle.size.table` row 1: the diameter must be in [1e-09, 10] m; got -1"),
    ("drum_aor", {"particle": {"size": {"kind": "table", "table_basis": "mass",
                                        "table": [[0.002, 1], [1e-120, 1]]}}},
     "`particle.size.table` row 1: the diameter must be in [1e-09, 10] m"),
    ("drum_aor", {"particle": {"size": {"kind": "table", "table": [[0.002, math.inf]]}}},
     "`particle.size.table` row 0: the fraction must be in [0, inf)"),
    ("drum_aor", {"particle": {"material": {"young_modulus": math.inf}}},
     "`particle`: material.young_modulus must be in (0, inf) for particles"),
    ("drum_aor", {"particle": {"material": {"young_modulus": True}}},
     "`particle.material.young_modulus` must be a number"),
    ("drum_aor", {"end_walls": True, "end_wall_material": {"name": "steel", "young_modulus": 1e7, "poisson_ratio": 0.3, "density": 7800}},
     "`end_wall_material` is named 'steel' like `drum_material` but has other properties"),
    ("drum_aor", {"end_walls": True, "end_wall_material": {"name": "powder", "young_modulus": 1e7, "poisson_ratio": 0.3, "density": 7800}},
     "`end_wall_material.name` must differ from `particle.material.name`"),
    ("drum_aor", {"seed": math.inf}, "`seed` must be an integer; got inf"),
    ("planetary_mill", {"n_balls": -math.inf}, "`n_balls` must be an integer; got -inf"),
    ("drum_aor", {"seed": 10**5000}, "`seed` must be an integer in [0, 2^63 - 1]; got an integer of about 5000 digits"),
    ("drum_aor", {"rpm": 10**400}, "`rpm` must be a number of at most ~1.8e308 in size"),
    ("planetary_mill", {"ball_diameter": 1e-4, "n_balls": 10001}, "`n_balls` must be an integer in [0, 10000]"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("name", "patch", "message"), BAD, ids=[b[2][:40] for b in BAD]
)
def test_invalid_configs_name_the_field(name, patch, message):
    with pytest.raises(ConfigError) as info:
        load_config({"scenario": name, **patch})
    assert message in str(info.value)


def test_unknown_scenario_is_refused():
    with pytest.raises(ConfigError, match="`scenario` must be one of"):
        load_config({"scenario": "hopper"})
    with pytest.raises(ConfigError, match="`scenario` must be one of"):
        load_config({"scenario": ["drum_aor"]})


def test_room_for_the_balls_is_counted_quickly_however_small_they_are():
    """Tiny balls in a vast bowl: the check counts sites only up to n_balls."""
    cfg = load_config(
        {"scenario": "planetary_mill", "ball_diameter": 1e-4, "bowl_diameter": 1e300}
    )
    assert cfg.n_balls == 7


def test_bad_override_syntax():
    with pytest.raises(ConfigError, match="name=value"):
        load_config({"scenario": "drum_aor"}, ["rpm"])


def test_size_distributions():
    rng = np.random.default_rng(7)
    logn = SizeDistribution(kind="lognormal", diameter=0.002, sigma=0.2)
    d = logn.sample(20000, rng)
    assert np.median(d) == pytest.approx(0.002, rel=0.02)
    assert d.min() >= logn.d_min
    assert d.max() <= logn.d_max
    uni = SizeDistribution(kind="uniform", diameter=0.002, spread=0.1)
    d = uni.sample(1000, rng)
    assert d.min() >= 0.0018
    assert d.max() <= 0.0022
    # by mass, equal fractions of 1 mm and 2 mm mean 8× as many 1 mm particles
    tab = SizeDistribution(
        kind="table", table=((0.001, 0.5), (0.002, 0.5)), table_basis="mass"
    )
    d = tab.sample(18000, rng)
    assert np.mean(d == 0.001) == pytest.approx(8 / 9, abs=0.01)
    vol = tab.sample_volume(1e-6, rng)
    assert np.sum(np.pi / 6 * vol**3) == pytest.approx(1e-6, rel=0.01)
    with pytest.raises(ConfigError, match="`table`"):
        SizeDistribution(kind="table")
