"""Conservation laws and the energy bookkeeping (README "Energy bookkeeping").

* Contact forces are equal and opposite and the contact torques balance the
  moment of the tangential force (lever arms c_i + c_j = |x_i - x_j|), so
  without walls and gravity the total force vanishes and linear and angular
  momentum are conserved to round-off by velocity Verlet.
* An elastic, frictionless gas in a box conserves kinetic + Hertz energy up to
  the O(dt²) Verlet error.
* With damping, friction, rolling resistance and moving walls the residual
  ΔE_kin + ΔE_stored - W_walls - W_body + D is the integration error, about 1 %
  of the dissipated energy or less at the automatic step, also where CDT rolling
  friction reverses a light grain's spin every step.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dem_core import (
    BoxRegion,
    ContactModel,
    Cylinder,
    CylinderRegion,
    Interaction,
    Material,
    Motion,
    Particles,
    Plane,
    Simulation,
    box_walls,
    insert_random,
)

GRAIN = Material("grain", 1e7, 0.3, 2500)
STEEL = Material("steel", 2e11, 0.3, 7800)


def momenta(sim):
    m = sim.mass[:, None]
    inertia = 0.4 * sim.mass * sim.radius**2
    p = np.sum(m * sim.vel, axis=0)
    orbital = np.cross(sim.pos, m * sim.vel)
    spin = inertia[:, None] * sim.omega
    L = np.sum(orbital + spin, axis=0)
    scale = float(
        np.sum(np.linalg.norm(orbital, axis=1) + np.linalg.norm(spin, axis=1))
    )
    return p, L, scale


@settings(max_examples=15)
@given(
    shape=st.tuples(st.integers(1, 4), st.integers(1, 4), st.integers(2, 4)),
    seed=st.integers(0, 2**32 - 1),
    mu=st.floats(0.0, 1.0),
    mu_r=st.floats(0.0, 0.3),
    e=st.floats(0.2, 1.0),
    rolling=st.sampled_from(["none", "cdt", "epsd"]),
    cohesion=st.sampled_from([0.0, 2e4]),
    polydisperse=st.booleans(),
)
def test_newton_third_law_and_momentum_conservation(
    shape, seed, mu, mu_r, e, rolling, cohesion, polydisperse
):
    """No walls, no gravity: Σ F = 0 every step and P, L = Σ m x×v + I ω are
    conserved (relative 1e-12 / 1e-11) for jostling, initially overlapping
    lattice clusters with friction, CDT/EPSD rolling resistance and SJKR cohesion."""
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(*[np.arange(k) for k in shape], indexing="ij"), -1)
    n = grid.size // 3
    spacing = 1.85e-3  # lattice neighbours overlap by 0.08-0.72 mm
    pos = np.array([0.1, -0.2, 0.05]) + spacing * grid.reshape(n, 3)
    pos += rng.uniform(-2e-5, 2e-5, (n, 3))
    radius = rng.uniform(1.0e-3, 1.25e-3, n) if polydisperse else np.full(n, 1e-3)
    vel = rng.normal(0.0, 0.3, (n, 3))
    omega = rng.normal(0.0, 200.0, (n, 3))
    sim = Simulation(
        Particles(pos, radius, "grain", velocity=vel, angular_velocity=omega),
        [GRAIN],
        {
            ("grain", "grain"): Interaction(
                e, mu, mu_r, cohesion_energy_density=cohesion
            )
        },
        model=ContactModel(rolling=rolling),
        gravity=(0.0, 0.0, 0.0),
        dt="auto",
        impact_speed=1.0,
        overlap_limit=0.9,
    )
    assert len(sim.contacts()) > 0
    p0, L0, scale = momenta(sim)
    for _ in range(20):
        sim.run(steps=10)
        f_scale = float(np.sum(np.linalg.norm(sim.force, axis=1))) + 1e-300
        assert np.linalg.norm(sim.force.sum(axis=0)) <= 1e-12 * f_scale
        p, L, _ = momenta(sim)
        p_scale = float(np.sum(sim.mass * np.linalg.norm(sim.vel, axis=1)))
        assert np.linalg.norm(p - p0) <= 1e-12 * p_scale
        assert np.linalg.norm(L - L0) <= 1e-11 * scale


def gas_in_box(e, mu, n=40, seed=5, speed=0.5, dt_factor=1.0):
    """``n`` 1 mm grains flying about in a fixed 12 mm box of six planes."""
    radius = np.full(n, 1e-3)
    L = 0.012
    pos = insert_random(BoxRegion((0, 0, 0), (L, L, L)), radius, rng=seed)
    vel = np.random.default_rng(seed).normal(0.0, speed, (n, 3))
    walls = []
    for ax in range(3):
        for side, sign in ((-1e-4, 1.0), (L + 1e-4, -1.0)):
            p = [0.0, 0.0, 0.0]
            nrm = [0.0, 0.0, 0.0]
            p[ax] = side
            nrm[ax] = sign
            walls.append(
                Plane(tuple(p), tuple(nrm), "steel", name=f"wall{ax}{sign:+.0f}")
            )
    args = (
        Particles(pos, radius, "grain", velocity=vel),
        [GRAIN, STEEL],
        {
            ("grain", "grain"): Interaction(e, mu),
            ("grain", "steel"): Interaction(e, mu),
        },
        walls,
    )
    kw = {
        "model": ContactModel(rolling="none"),
        "gravity": (0, 0, 0),
        "impact_speed": 2.0,
    }
    auto = Simulation(*args, dt="auto", **kw).dt
    return Simulation(*args, dt=auto * dt_factor, **kw)


def test_elastic_frictionless_gas_conserves_energy():
    """e = 1, μ = 0, no rolling, no gravity, fixed walls: kinetic + stored Hertz
    energy constant within 1e-4 (relative) at 80 steps per contact."""
    sim = gas_in_box(1.0, 0.0, dt_factor=0.25)
    e0 = sim.energy().total
    collided = 0
    for _ in range(40):
        sim.run(steps=400)
        rep = sim.energy()
        collided += rep.stored_elastic > 0.0
        assert rep.total == pytest.approx(e0, rel=1e-4)
        ke = 0.5 * float(np.sum(sim.mass * np.sum(sim.vel**2, axis=1)))
        assert rep.kinetic_translational == pytest.approx(ke, rel=1e-12)
        assert rep.dissipated == 0.0
        assert rep.kinetic_rotational == 0.0  # no friction, no spin
    assert collided >= 5  # the check saw contacts in progress
    assert sim.n_rebuilds > 10  # the grains travelled many skins


def drum(rolling, n=60, seed=3):
    """A 25 mm steel drum (cylinder + two rotating end discs) at 3 rad/s with
    60 soft 1 mm grains dropped in: gravity, damping, friction, rolling."""
    radius = np.full(n, 1e-3)
    region = CylinderRegion((0, 0, 0), (0, 1, 0), 0.011, (0.0012, 0.0048))
    pos = insert_random(region, radius, rng=seed)
    powder = Material("powder", 5e6, 0.3, 2500)
    inter = {
        ("powder", "powder"): Interaction(0.5, 0.5, 0.1),
        ("powder", "steel"): Interaction(0.5, 0.3, 0.1),
    }
    turn = Motion.rotation((0, 0, 0), (0, 1, 0), omega=3.0)
    walls = [
        Cylinder((0, 0, 0), (0, 1, 0), 0.0125, "steel", z_range=(0, 0.006), motion=turn,
                 name="drum"),
        Plane((0, 0, 0), (0, 1, 0), "steel", radius=0.0125, motion=turn, name="front"),
        Plane((0, 0.006, 0), (0, -1, 0), "steel", radius=0.0125, motion=turn, name="back"),
    ]  # fmt: skip
    return Simulation(
        Particles(pos, radius, "powder"),
        [powder, STEEL],
        inter,
        walls,
        model=ContactModel(rolling=rolling),
        dt="auto",
        impact_speed=1.0,
    )


@pytest.mark.parametrize("rolling", ["cdt", "epsd"])
def test_energy_balance_rotating_drum(rolling):
    """Damping + friction + rolling resistance + moving walls + gravity: after
    0.2 s at dt='auto' (>= 20 steps per contact) the bookkeeping residual is
    < 1 % of the dissipated energy (README), and every booked channel is
    active with the right sign."""
    sim = drum(rolling)
    sim.run(0.2)
    rep = sim.energy()
    assert rep.dissipated > 0.5 * rep.body_work > 0.0
    for name in ("normal_damping", "tangential_damping", "sliding", "rolling"):
        assert rep.dissipation[name] > 0.0, name
    assert rep.wall_work["drum"] > 0.0  # the turning drum lifts the charge
    assert abs(rep.residual) < 1e-2 * rep.dissipated


def colliding_pair(e, mu, theta_deg, dt_factor=1.0):
    """Two 1 mm grains meeting at 2 × 0.5 m/s, ``theta_deg`` off head-on, no gravity."""
    R, v = 1e-3, 0.5
    th = math.radians(theta_deg)
    u = v * np.array([math.cos(th), math.sin(th), 0.0])
    args = (
        Particles(
            np.array([[-R * 1.0001, 0, 0], [R * 1.0001, 0, 0]]), np.full(2, R), "grain",
            velocity=np.array([u, -u]),
        ),
        [GRAIN],
        {("grain", "grain"): Interaction(e, mu)},
    )  # fmt: skip
    kw = {
        "model": ContactModel(rolling="none"),
        "gravity": (0, 0, 0),
        "impact_speed": 2 * v,
    }
    auto = Simulation(*args, dt="auto", **kw).dt
    sim = Simulation(*args, dt=auto * dt_factor, **kw)
    for _ in range(100_000):
        sim.run(steps=10)
        if sim.step > 50 and len(sim.contacts()) == 0:
            return sim
    raise AssertionError("the contact did not end")


COLLISIONS = [
    pytest.param(0.5, 0.0, 0.0, id="normal-damping"),
    pytest.param(0.5, 0.3, 45.0, id="damped-slip-and-stick"),
    pytest.param(1.0, 0.1, 45.0, id="elastic-sliding"),
    pytest.param(1.0, 100.0, 45.0, id="elastic-sticking"),
]


@pytest.mark.parametrize(("e", "mu", "theta"), COLLISIONS)
def test_energy_balance_isolated_collision(e, mu, theta):
    """One two-sphere collision at dt='auto': ΔE_kin + D = 0 within 1 % of the
    dissipated energy D (the step-averaged booking is meant to make an
    isolated contact exact; README and contact.hertz_mindlin)."""
    sim = colliding_pair(e, mu, theta)
    rep = sim.energy()
    assert rep.stored_elastic == 0.0
    assert rep.dissipated > 1e-3 * rep.initial_total
    assert abs(rep.residual) < 1e-2 * rep.dissipated


@pytest.mark.parametrize(
    ("e", "mu", "theta"), [c for c in COLLISIONS if c.id != "elastic-sliding"]
)
def test_energy_residual_shrinks_with_dt(e, mu, theta):
    """The residual is time-integration error: halving dt twice shrinks it
    (at least ×0.6 per halving; O(dt) or better), so it vanishes as dt → 0.
    (Elastic sliding is left out: its residual is already ~1e-3 D at dt='auto'.)"""
    res = [
        abs(colliding_pair(e, mu, theta, f).energy().residual) for f in (1, 0.5, 0.25)
    ]
    assert res[1] < 0.6 * res[0]
    assert res[2] < 0.6 * res[1]


def balls_on_grains(dt_factor):
    """Six 5 mm balls dropped onto 200 light 1 mm grains in a steel box, CDT rolling."""
    n_balls, n_grains = 6, 200
    radius = np.concatenate([np.full(n_balls, 2.5e-3), np.full(n_grains, 0.5e-3)])
    pos = np.vstack([
        insert_random(BoxRegion((0, 0, 0.022), (0.03, 0.03, 0.03)), radius[:n_balls], rng=8),
        insert_random(BoxRegion((0, 0, 0), (0.03, 0.03, 0.02)), radius[n_balls:], rng=7),
    ])  # fmt: skip
    names = ("ball", "grain", "steel")
    inter = {(a, b): Interaction(0.5, 0.5, 0.1) for a in names for b in names}
    args = (
        Particles(pos, radius, ["ball"] * n_balls + ["grain"] * n_grains),
        [Material("ball", 2e8, 0.3, 2500), Material("grain", 5e6, 0.3, 2500), STEEL],
        inter,
        box_walls((0, 0, 0), (0.03, 0.03, 0.04), "steel"),
    )
    kw = {"model": ContactModel(rolling="cdt"), "impact_speed": 1.0}
    auto = Simulation(*args, dt="auto", **kw).dt
    return Simulation(*args, dt=auto * dt_factor, **kw)


def test_energy_books_close_when_cdt_reverses_light_grains_every_step():
    """A grain under a ball 125 times heavier: CDT's torque μ_r F_n R* reverses
    the grain's spin at every step, so last step's accelerations say nothing of
    its full-step spin. The work on the spins is booked with the true full-step
    spins, and the residual is integration error again (it was 22 % of the
    dissipation at dt='auto' and 7.5 % at half that step with estimated spins)."""
    residuals = []
    for factor in (1.0, 0.5):
        sim = balls_on_grains(factor)
        sim.run(0.15)
        rep = sim.energy()
        assert rep.dissipation["rolling"] > 0.1 * rep.dissipated
        residuals.append(abs(rep.residual) / rep.dissipated)
    assert residuals[0] < 0.02
    assert residuals[1] < 0.3 * residuals[0]
