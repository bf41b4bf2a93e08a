"""How the constitutive effects of the library change a scenario's fields."""

from __future__ import annotations

import pytest

from surrogate.effects import LIBRARY, effective

GLASS = {
    "name": "glass",
    "young_modulus": 6.3e10,
    "poisson_ratio": 0.24,
    "density": 2500.0,
}
WALLED = {"scenario": "drum_aor", "end_walls": True, "drum_depth": 0.012}
GLASS_ENDS = {
    **WALLED,
    "end_wall_material": GLASS,
    "particle_end_wall": {
        "restitution": 0.6,
        "sliding_friction": 0.3,
        "rolling_friction": 0.1,
    },
}


def _apply(effect: str, config: dict, phi: list[float]) -> dict:
    return effective(LIBRARY[effect].apply(config, "drum_aor", phi))


def test_wall_friction_shifts_the_drum_and_its_declared_end_walls():
    out = _apply("wall_friction", GLASS_ENDS, [-0.2])
    declared = effective(GLASS_ENDS)
    assert out["particle_drum"]["sliding_friction"] == pytest.approx(
        declared["particle_drum"]["sliding_friction"] - 0.2
    )
    assert out["particle_end_wall"]["sliding_friction"] == pytest.approx(0.1)
    # the powder's own friction is the baseline's, not the effect's
    assert out["particle_particle"] == declared["particle_particle"]


def test_end_walls_not_declared_apart_follow_the_drum():
    out = _apply("wall_friction", WALLED, [0.2])
    assert out["particle_end_wall"] is None
    assert out["particle_drum"]["sliding_friction"] == pytest.approx(
        effective(WALLED)["particle_drum"]["sliding_friction"] + 0.2
    )


def test_wall_friction_never_goes_below_zero():
    out = _apply("wall_friction", GLASS_ENDS, [-0.3])
    assert out["particle_end_wall"]["sliding_friction"] == 0.0


def test_cohesion_acts_on_every_declared_powder_interaction():
    out = _apply("cohesion", GLASS_ENDS, [5.0e4])
    for name in ("particle_particle", "particle_drum", "particle_end_wall"):
        assert out[name]["cohesion_energy_density"] == 5.0e4
    assert _apply("cohesion", WALLED, [5.0e4])["particle_end_wall"] is None


def test_bulk_density_wall_friction_is_shifted():
    cfg = {"scenario": "bulk_density"}
    out = effective(LIBRARY["wall_friction"].apply(cfg, "bulk_density", [0.1]))
    assert out["particle_wall"]["sliding_friction"] == pytest.approx(
        effective(cfg)["particle_wall"]["sliding_friction"] + 0.1
    )
