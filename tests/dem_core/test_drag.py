"""Still-gas drag (drag.py): terminal velocities and the energy books.

A sphere of diameter d and density ρ_p falling from rest through a still gas
reaches the speed v_t where its weight equals the Schiller–Naumann drag,
m g = ½ ρ_g C_D(Re) (π d²/4) v_t², Re = ρ_g v_t d / μ_g, solved here with
brentq independently of the engine. In the Stokes regime (Re → 0) this is
v_t = ρ_p g d² / (18 μ_g). Buoyancy (ρ_g/ρ_p ≈ 5e-4 in air) is ignored by the
engine and by both references.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from dem_core import (
    BoxRegion,
    ConfigError,
    ContactModel,
    Gas,
    Interaction,
    Material,
    Particles,
    Simulation,
    box_walls,
    insert_random,
)

G = 9.81
AIR = Gas(density=1.204, viscosity=1.81e-5)


def schiller_naumann_terminal_velocity(d, rho_p, gas):
    """Root of m g - ½ ρ_g C_D(Re) A v² [m/s] (independent of dem_core)."""
    m = rho_p * math.pi / 6.0 * d**3
    area = math.pi * d * d / 4.0

    def cd(re):
        return 24.0 / re * (1.0 + 0.15 * re**0.687) if re < 1000.0 else 0.44

    def excess(v):
        re = gas.density * v * d / gas.viscosity
        return m * G - 0.5 * gas.density * cd(re) * area * v * v

    return brentq(excess, 1e-12, 1e3, xtol=1e-15, rtol=1e-13)


def falling_sphere(d, rho_p, gas, young_modulus=1e5):
    """One sphere at rest in free space, gravity -z, a deep domain below it."""
    mat = Material("grain", young_modulus, 0.3, rho_p)
    return Simulation(
        Particles(np.zeros((1, 3)), np.array([0.5 * d]), "grain"),
        [mat],
        {("grain", "grain"): Interaction(0.5, 0.5)},
        gravity=(0.0, 0.0, -G),
        gas=gas,
        skin=0.05,
        domain=((-1.0, -1.0, -1e3), (1.0, 1.0, 1.0)),
    )


@pytest.mark.parametrize(
    "d",
    [pytest.param(1e-3, id="1mm-Re450"), pytest.param(3e-3, id="3mm-Newton-Re2700")],
)
def test_sphere_falling_in_air_reaches_the_terminal_velocity(d):
    """A 2500 kg/m³ sphere dropped from rest in air: after 8 v_t/g its speed
    is the Schiller–Naumann terminal velocity within 1 % (the intermediate
    regime at 1 mm, C_D = 0.44 at 3 mm), the path stays vertical, and the
    drag booked its work (the only dissipation) so that the books close."""
    v_t = schiller_naumann_terminal_velocity(d, 2500.0, AIR)
    sim = falling_sphere(d, 2500.0, AIR)
    sim.run(8.0 * v_t / G)
    v = -sim.vel[0, 2]
    assert v == pytest.approx(v_t, rel=1e-2)
    assert np.all(sim.vel[0, :2] == 0.0)
    rep = sim.energy()
    assert set(rep.dissipation) >= {"drag"}
    assert rep.dissipation["drag"] == pytest.approx(rep.dissipated, rel=1e-12)
    assert rep.dissipation["drag"] > 0.5 * rep.body_work
    assert abs(rep.residual) < 1e-3 * rep.body_work


def test_stokes_terminal_velocity_of_a_small_sphere_in_a_viscous_gas():
    """A 0.1 mm sphere (ρ_p = 2500 kg/m³) in a gas of μ_g = 1e-2 Pa·s settles
    at Re ≈ 2e-5: its speed after 30 relaxation times ρ_p d²/(18 μ_g) equals
    the Stokes velocity ρ_p g d²/(18 μ_g) within 2 % (buoyancy ignored)."""
    gas = Gas(density=1.204, viscosity=1e-2)
    d, rho_p = 1e-4, 2500.0
    tau = rho_p * d * d / (18.0 * gas.viscosity)
    stokes = G * tau
    assert gas.density * stokes * d / gas.viscosity < 1e-4
    sim = falling_sphere(d, rho_p, gas, young_modulus=1e7)
    sim.run(30.0 * tau)
    assert -sim.vel[0, 2] == pytest.approx(stokes, rel=2e-2)


def test_energy_balance_closes_with_drag_in_a_settling_bed():
    """60 grains dropped into a box through a dense, viscous gas (drag a
    large share of the losses): after 0.15 s the residual of the energy books
    is below 1 % of the dissipated energy, every channel booked."""
    radius = np.full(60, 1e-3)
    L = 0.012
    pos = insert_random(BoxRegion((0, 0, 0.004), (L, L, 0.03)), radius, rng=11)
    grain = Material("grain", 1e7, 0.3, 2500.0)
    steel = Material("steel", 2e11, 0.3, 7800.0)
    sim = Simulation(
        Particles(pos, radius, "grain"),
        [grain, steel],
        {
            ("grain", "grain"): Interaction(0.5, 0.5, 0.1),
            ("grain", "steel"): Interaction(0.5, 0.3, 0.1),
        },
        box_walls((0, 0, 0), (L, L, 0.032), "steel"),
        model=ContactModel(rolling="cdt"),
        gas=Gas(density=50.0, viscosity=3e-3),
        impact_speed=1.0,
    )
    sim.run(0.15)
    rep = sim.energy()
    assert rep.dissipation["drag"] > 0.2 * rep.dissipated
    for name in ("normal_damping", "sliding", "rolling"):
        assert rep.dissipation[name] > 0.0, name
    assert abs(rep.residual) < 1e-2 * rep.dissipated


def test_without_gas_there_is_no_drag_channel_and_the_fall_is_free():
    """Without a gas the energy report has no drag channel and the sphere
    falls freely (v = g t to round-off)."""
    sim = falling_sphere(1e-3, 2500.0, None)
    sim.run(0.05)
    assert "drag" not in sim.energy().dissipation
    assert -sim.vel[0, 2] == pytest.approx(G * sim.time, rel=1e-12)


def test_a_step_longer_than_the_drag_relaxation_time_is_refused():
    """dt above half the relaxation time m/k of the smallest particle (at the
    expected impact speed) risks the explicit drag update: ConfigError with the
    safe step; dt='auto' takes at most a quarter of it and runs."""
    d, rho_p = 1e-4, 2500.0
    gas = Gas(density=1.0, viscosity=1.0)
    tau = rho_p * d * d / (18.0 * gas.viscosity)  # Stokes, 1.4e-6 s
    args = (
        Particles(np.zeros((1, 3)), np.array([0.5 * d]), "grain"),
        [Material("grain", 1e5, 0.3, rho_p)],
        {("grain", "grain"): Interaction(0.5, 0.5)},
    )
    with pytest.raises(ConfigError, match=r"gas-drag relaxation time .* use `dt` <="):
        Simulation(*args, gas=gas, dt=5e-6)
    assert Simulation(*args, dt=5e-6).dt == 5e-6  # the contact limits allow it
    sim = Simulation(*args, gas=gas, dt="auto")  # 'auto' respects the drag limit
    assert sim.dt <= 0.25 * tau
    sim.run(20 * tau)
    assert -sim.vel[0, 2] == pytest.approx(G * tau, rel=2e-2)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"density": -1.0}, "`gas.density` must be in (0, 100]"),
        ({"density": 0.0}, "`gas.density` must be in (0, 100]"),
        ({"viscosity": 2.0}, "`gas.viscosity` must be in (0, 1]"),
        ({"viscosity": math.nan}, "`gas.viscosity` must be finite"),
    ],
)
def test_gas_values_are_validated(kwargs, field):
    with pytest.raises(ConfigError) as info:
        Gas(**kwargs)
    assert field in str(info.value)
