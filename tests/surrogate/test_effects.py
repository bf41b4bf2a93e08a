"""How the constitutive effects of the library change a scenario's fields."""

from __future__ import annotations

import math

import pytest
from scipy.optimize import brentq

from dem_core import ConfigError
from surrogate.effects import (
    LIBRARY,
    air_drag_note,
    air_drag_scale,
    effective,
    terminal_speed,
)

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


POWDER = {
    "material": {"name": "powder", "young_modulus": 1e7, "poisson_ratio": 0.3,
                 "density": 4000.0},
    "size": {"kind": "uniform", "diameter": 0.003, "spread": 0.2},
}  # fmt: skip


def test_air_drag_scale_is_that_of_the_finest_grains():
    """The terminal speed quoted for a powder is its finest grains' (2.4 mm of a
    3 mm ± 20 % band), with the fitted density where one is given; the drag at
    1 m/s in the densest gas is the Newton-regime estimate within 40 %."""
    s = air_drag_scale(POWDER)
    assert s["diameter"] == pytest.approx(0.0024)
    assert s["particle_density"] == 4000.0
    assert s["terminal_speed_at_bound"] < s["terminal_speed_air"]
    # Newton's C_D = 0.44 bounds the speed from above above Re ~ 1000
    rho_g = LIBRARY["air_drag"].parameters[0].upper
    newton = math.sqrt(4 * 9.81 * 0.0024 * 4000.0 / (3 * 0.44 * rho_g))
    assert s["terminal_speed_at_bound"] == pytest.approx(newton, rel=0.1)
    newton_ratio = 0.44 * rho_g * 3.0 / (4.0 * 0.0024 * 4000.0 * 9.81)
    assert s["drag_to_weight_at_1_m_s"] == pytest.approx(newton_ratio, rel=0.4)
    lighter = air_drag_scale(POWDER, density=2000.0)
    assert lighter["particle_density"] == 2000.0
    assert lighter["terminal_speed_air"] < s["terminal_speed_air"]
    note = air_drag_note(s)
    assert "2.4 mm at 4000 kg/m³" in note
    assert f"{s['terminal_speed_air']:.3g} m/s in lab air" in note


def test_air_drag_scale_needs_a_declared_powder():
    assert air_drag_scale({}) is None
    assert air_drag_scale({"size": POWDER["size"]}) is None
    bad = {**POWDER, "size": {"kind": "uniform", "diameter": 0.003, "spread": 2.0}}
    assert air_drag_scale(bad) is None


def schiller_naumann_terminal_speed(d, rho_p, rho_g, mu, g=9.81):
    """Root of m g = ½ ρ_g C_D(Re) (π d²/4) v² [m/s], written out apart from
    the engine's drag law."""
    m = rho_p * math.pi / 6.0 * d**3

    def excess(v):
        re = rho_g * v * d / mu
        cd = 24.0 / re * (1.0 + 0.15 * re**0.687) if re < 1000.0 else 0.44
        return m * g - 0.5 * rho_g * cd * math.pi * d * d / 4.0 * v * v

    return brentq(excess, 1e-12, 1e4, xtol=1e-15, rtol=1e-13)


@pytest.mark.parametrize(
    ("d", "rho_p", "rho_g", "mu"),
    [
        pytest.param(1e-4, 2500.0, 1.204, 1.81e-5, id="0.1mm-Re3"),
        pytest.param(1e-3, 2500.0, 1.204, 1.81e-5, id="1mm-Re450"),
        pytest.param(3e-3, 4000.0, 1.204, 1.81e-5, id="3mm-Newton"),
        pytest.param(3e-3, 4000.0, 6.0, 1.81e-5, id="3mm-dense-gas"),
        pytest.param(0.015, 7800.0, 1.204, 1.81e-5, id="steel-ball"),
        pytest.param(1e-5, 1000.0, 1.0, 1.0, id="Stokes"),
    ],
)
def test_terminal_speed_is_the_schiller_naumann_root(d, rho_p, rho_g, mu):
    """From creeping flow to the Newton regime; deep in the Stokes regime the
    speed is ρ_p g d² / (18 μ_g)."""
    v = terminal_speed(rho_g, mu, d, rho_p)
    assert v == pytest.approx(
        schiller_naumann_terminal_speed(d, rho_p, rho_g, mu), rel=1e-9
    )
    if mu == 1.0:
        assert v == pytest.approx(rho_p * 9.81 * d * d / (18.0 * mu), rel=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"diameter": 0.0}, "`diameter` must be in (0, 10]"),
        ({"density": -5.0}, "`density` must be in (0, 1e+06]"),
        ({"gravity": math.inf}, "`gravity` must be finite"),
        ({"viscosity": 2.0}, "`viscosity` must be in (0, 1]"),
    ],
)
def test_terminal_speed_refuses_what_is_not_a_falling_sphere(kwargs, field):
    args = {"density_gas": 1.204, "viscosity": 1.81e-5, "diameter": 1e-3,
            "density": 2500.0, **kwargs}  # fmt: skip
    with pytest.raises(ConfigError) as info:
        terminal_speed(**args)
    assert field in str(info.value)
