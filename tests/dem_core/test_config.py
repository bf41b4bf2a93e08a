"""Time-step guard, input validation and divergence detection.

Time step (PHYSICS §2, timestep.py): T_R = π R sqrt(ρ/G)/(0.1631 ν + 0.8766),
t_c = 2.87 (m*²/(R* E*² v))^(1/5); dt is refused above min(0.35 T_R, t_c/10);
dt = 'auto' is min(0.2 T_R, t_c/20). Seed set (PHYSICS §2.1): steel balls
R = 7.5 mm, E = 1.8e11 Pa, ν = 0.27, ρ = 7700 at dt = 1.01e-4 s.
"""

import math
import re

import numpy as np
import pytest

from dem_core import (
    ConfigError,
    ContactModel,
    Cylinder,
    Interaction,
    Material,
    Motion,
    Particles,
    Periodic,
    Plane,
    Simulation,
    SimulationDivergedError,
    TimeStepError,
    TimestepPolicy,
    hertz_contact_time,
    rayleigh_time,
)

R_BALL = 7.5e-3
DT_SEED = 1.01e-4


def steel(E=1.8e11):
    return Material("steel", E, 0.27, 7700)


def bowl_steel(E=1.8e11):
    return Material("bowl_steel", E, 0.27, 7700)


def seed_mill(dt, E=1.8e11, **kw):
    """Three seed balls in a 45 ml-like steel bowl with a floor."""
    pos = np.array([[0.0, 0.0, 0.01], [0.0, 0.016, 0.01], [0.016, 0.0, 0.01]])
    return Simulation(
        Particles(pos, np.full(3, R_BALL), "steel"),
        [steel(E), bowl_steel(E)],
        {("steel", "steel"): Interaction(0.6, 0.3), ("steel", "bowl_steel"): Interaction(0.6, 0.3)},
        [Cylinder((0, 0, 0), (0, 0, 1), 0.025, "bowl_steel", z_range=(0.0, 0.03), name="bowl"),
         Plane((0, 0, 0), (0, 0, 1), "bowl_steel", name="floor")],
        model=ContactModel(rolling="none"),
        dt=dt,
        **kw,
    )  # fmt: skip


def seed_limits(E=1.8e11):
    """Independent (T_R, shortest t_c at 1 m/s) for the seed set."""
    mat = steel(E)
    t_r = (
        math.pi
        * R_BALL
        * math.sqrt(mat.density / mat.shear_modulus)
        / (0.1631 * 0.27 + 0.8766)
    )
    m = mat.density * 4 / 3 * math.pi * R_BALL**3
    e_star = 1 / (2 * (1 - 0.27**2) / E)  # steel on steel, balls and bowl alike
    tc_ball_ball = 2.87 * ((m / 2) ** 2 / (R_BALL / 2 * e_star**2 * 1.0)) ** 0.2
    tc_ball_wall = 2.87 * (m**2 / (R_BALL * e_star**2 * 1.0)) ** 0.2
    return t_r, min(tc_ball_ball, tc_ball_wall)


def test_rayleigh_time_of_seed_ball():
    """T_R of the 7.5 mm steel ball is 8.44 µs (PHYSICS §2.1)."""
    assert rayleigh_time(R_BALL, steel()) == pytest.approx(8.44e-6, rel=1e-2)
    assert rayleigh_time(R_BALL, steel()) == pytest.approx(seed_limits()[0], rel=1e-12)


def test_hertz_contact_time_matches_hertz_theory():
    """t_c = 2.87 (m*²/(R* E*² v))^(1/5) equals 2.943 δ_max / v with
    δ_max = (15 m* v² / (16 E* √R*))^(2/5) (PHYSICS §2), and the seed
    ball-ball contact lasts 48.0 µs at 1 m/s, 30.3 µs at 10 m/s (§2.1 table)."""
    m = 7700 * 4 / 3 * math.pi * R_BALL**3
    e_star = 1 / (2 * (1 - 0.27**2) / 1.8e11)
    for v in (0.5, 1.0, 10.0):
        d = (15 * (m / 2) * v**2 / (16 * e_star * math.sqrt(R_BALL / 2))) ** 0.4
        assert hertz_contact_time(m / 2, R_BALL / 2, e_star, v) == pytest.approx(
            2.943 * d / v, rel=2e-3
        )
    assert hertz_contact_time(m / 2, R_BALL / 2, e_star, 1.0) == pytest.approx(
        48.0e-6, rel=5e-3
    )
    assert hertz_contact_time(m / 2, R_BALL / 2, e_star, 10.0) == pytest.approx(
        30.3e-6, rel=5e-3
    )


def test_seed_timestep_is_refused_with_an_actionable_message():
    """dt = 1.01e-4 s is ~12 T_R for the steel balls: TimeStepError naming the
    step, the limit, dt='auto' and the modulus factor f = min((0.35 T_R/dt)²,
    (t_c/(10 dt))^2.5) that would make it stable."""
    with pytest.raises(TimeStepError) as info:
        seed_mill(DT_SEED)
    assert isinstance(info.value, ConfigError)
    msg = str(info.value)
    t_r, t_c = seed_limits()
    limit = min(0.35 * t_r, t_c / 10)
    f = min((0.35 * t_r / DT_SEED) ** 2, (t_c / (10 * DT_SEED)) ** 2.5)
    assert f"{DT_SEED:.3g}" in msg
    assert f"{limit:.3g}" in msg
    assert "dt='auto'" in msg
    assert "Young's modulus" in msg
    assert f"factor {f:.3g}" in msg


def test_suggested_modulus_reduction_makes_seed_timestep_stable():
    """Following the advice works: with E × 0.99 f the seed dt is accepted,
    with E × 1.05 f it is still refused."""
    t_r, t_c = seed_limits()
    f = min((0.35 * t_r / DT_SEED) ** 2, (t_c / (10 * DT_SEED)) ** 2.5)
    sim = seed_mill(DT_SEED, E=1.8e11 * f * 0.99)
    assert sim.dt == DT_SEED
    with pytest.raises(TimeStepError):
        seed_mill(DT_SEED, E=1.8e11 * f * 1.05)


def test_auto_timestep_is_accepted_and_below_limit():
    """dt='auto' = min(0.2 T_R, t_c/20) (1.69 µs here), below the limit."""
    sim = seed_mill("auto")
    t_r, t_c = seed_limits()
    assert sim.dt == pytest.approx(min(0.2 * t_r, t_c / 20), rel=1e-9)
    assert sim.dt == pytest.approx(1.69e-6, rel=1e-2)
    assert sim.dt < sim.timestep.limit
    assert sim.timestep.limit == pytest.approx(min(0.35 * t_r, t_c / 10), rel=1e-9)
    seed_mill(sim.timestep.limit)  # the limit itself is accepted
    with pytest.raises(TimeStepError):
        seed_mill(sim.timestep.limit * 1.01)
    sim.run(steps=50)  # and it runs


@pytest.mark.parametrize(
    ("kw", "field", "allowed"),
    [
        ({"rayleigh_fraction": 2.0}, "timestep_policy.rayleigh_fraction", "(0, 1]"),
        ({"min_steps_per_contact": 0.5}, "timestep_policy.min_steps_per_contact",
         "[1, inf]"),
        ({"auto_rayleigh_fraction": 0.5}, "timestep_policy.auto_rayleigh_fraction",
         "(0, 0.35]"),
        ({"auto_steps_per_contact": 5.0}, "timestep_policy.auto_steps_per_contact",
         "[10, inf]"),
        ({"checked": 1}, "timestep_policy.checked", "true or false"),
    ],
)  # fmt: skip
def test_a_loosened_policy_is_bounded(kw, field, allowed):
    """A checked policy accepts at most one Rayleigh time and at least one step per
    contact, and its automatic step is no longer than the accepted one."""
    with pytest.raises(ConfigError) as info:
        TimestepPolicy(**kw)
    assert f"`{field}`" in str(info.value)
    assert allowed in str(info.value)


def test_an_unchecked_policy_lets_an_unstable_step_run():
    """``checked=False`` is the one way past the guard; the limit is still reported."""
    with pytest.raises(TimeStepError):
        seed_mill(DT_SEED)
    sim = seed_mill(DT_SEED, timestep_policy=TimestepPolicy(checked=False))
    assert sim.dt == DT_SEED > sim.timestep.limit


# ---------------------------------------------------------------- bad input
GOOD_MAT = Material("m", 1e7, 0.3, 2500)
GOOD_INTER = {("m", "m"): Interaction(0.5, 0.5)}


def two_grains(**over):
    kw = {
        "position": np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]]),
        "radius": np.array([1e-3, 1e-3]),
        "material": "m",
    }
    kw.update(over)
    return Particles(**kw)


def build(particles=None, materials=None, inter=None, walls=(), **kw):
    return Simulation(
        particles if particles is not None else two_grains(),
        materials if materials is not None else [GOOD_MAT],
        inter if inter is not None else GOOD_INTER,
        walls,
        **kw,
    )


@pytest.mark.parametrize(
    ("make", "field"),
    [
        pytest.param(lambda: two_grains(radius=np.array([1e-3, -1e-3])), "radius", id="neg-radius"),
        pytest.param(lambda: two_grains(radius=np.array([0.0, 1e-3])), "radius", id="zero-radius"),
        pytest.param(lambda: two_grains(radius=np.array([1e-3, np.nan])), "radius", id="nan-radius"),
        pytest.param(lambda: two_grains(position=np.array([[0, 0, 0], [np.nan, 0, 0]])), "position",
                     id="nan-position"),
        pytest.param(lambda: two_grains(position=np.array([[0, 0, 0], [np.inf, 0, 0]])), "position",
                     id="inf-position"),
        pytest.param(lambda: two_grains(position=np.zeros((2, 2))), "position", id="shape"),
        pytest.param(lambda: two_grains(velocity=np.array([[0, 0, 0], [0, np.nan, 0]])), "velocity",
                     id="nan-velocity"),
        pytest.param(lambda: two_grains(angular_velocity=np.full((2, 3), np.inf)),
                     "angular_velocity", id="inf-spin"),
        pytest.param(lambda: Material("x", -1e7, 0.3, 2500), "young_modulus", id="neg-E"),
        pytest.param(lambda: Material("x", 0.0, 0.3, 2500), "young_modulus", id="zero-E"),
        pytest.param(lambda: Material("x", np.nan, 0.3, 2500), "young_modulus", id="nan-E"),
        pytest.param(lambda: Material("x", 1e7, 0.5, 2500), "poisson_ratio", id="nu-0.5"),
        pytest.param(lambda: Material("x", 1e7, 0.7, 2500), "poisson_ratio", id="nu-0.7"),
        pytest.param(lambda: Material("x", 1e7, -1.0, 2500), "poisson_ratio", id="nu--1"),
        pytest.param(lambda: Material("x", 1e7, 0.3, 0.0), "density", id="zero-rho"),
        pytest.param(lambda: Material("x", 1e7, 0.3, -2500), "density", id="neg-rho"),
        pytest.param(lambda: Material("x", 1e7, 0.3, math.inf), "density", id="inf-rho"),
        pytest.param(lambda: Interaction(0.0, 0.5), "restitution", id="e-0"),
        pytest.param(lambda: Interaction(1.01, 0.5), "restitution", id="e-1.01"),
        pytest.param(lambda: Interaction(-0.5, 0.5), "restitution", id="e-neg"),
        pytest.param(lambda: Interaction(np.nan, 0.5), "restitution", id="e-nan"),
        pytest.param(lambda: Interaction(0.5, -0.1), "sliding_friction", id="neg-mu"),
        pytest.param(lambda: Interaction(0.5, 0.5, -0.1), "rolling_friction", id="neg-mu_r"),
        pytest.param(lambda: Interaction(0.5, 0.5, cohesion_energy_density=-1.0),
                     "cohesion_energy_density", id="neg-cohesion"),
        pytest.param(lambda: Interaction(0.5, 0.5, rolling_damping=-0.3), "rolling_damping",
                     id="neg-eta_r"),
        pytest.param(lambda: build(dt=-1e-6), "dt", id="neg-dt"),
        pytest.param(lambda: build(dt="fast"), "dt", id="dt-string"),
        pytest.param(lambda: build(impact_speed=0.0), "impact_speed", id="impact-speed"),
        pytest.param(lambda: build(skin=-1e-4), "skin", id="skin"),
        pytest.param(lambda: ContactModel(rolling="sticky"), "rolling", id="rolling-model"),
        pytest.param(lambda: build(inter={}), "interaction", id="missing-pair"),
        pytest.param(lambda: build(particles=two_grains(material="steel")), "steel",
                     id="unknown-material"),
        pytest.param(lambda: build(materials=[Material("m", math.inf, 0.3, 2500)]),
                     "young_modulus", id="rigid-particle"),
        pytest.param(lambda: build(periodic=Periodic(0, 0.0, 0.003)), "periodic",
                     id="short-period"),
        pytest.param(lambda: Periodic(3, 0.0, 1.0), "axis", id="periodic-axis"),
        pytest.param(lambda: Plane((0, 0, 0), (0, 0, 0), "m"), "normal", id="zero-normal"),
        pytest.param(lambda: Cylinder((0, 0, 0), (0, 0, 1), -0.1, "m"), "radius",
                     id="neg-cyl-radius"),
        pytest.param(lambda: build(gravity=(0, 0, np.nan)), "gravity", id="nan-gravity"),
        pytest.param(lambda: Cylinder((0, 0, 0), (0, 0, 1), 0.1, "m", z_range=(0, 1, 2)),
                     "z_range", id="cyl-z-range-3"),
        pytest.param(lambda: Cylinder((0, 0, 0), (0, 0, 1), 0.1, "m", z_range=None), "z_range",
                     id="cyl-z-range-none"),
        pytest.param(lambda: Periodic(1, "a", 1.0), "periodic.lo", id="periodic-lo-text"),
        pytest.param(lambda: Motion.planetary((0, 0, 0), (0, 0, 1), 10.0, 0.07, phase=math.inf),
                     "phase", id="planetary-phase-inf"),
        pytest.param(lambda: two_grains(material=5), "material", id="material-number"),
        pytest.param(lambda: two_grains(radius=[1e-3, "big"]), "radius", id="radius-text"),
        pytest.param(lambda: build(domain=((0, 0, 0),)), "domain", id="domain-one-corner"),
        pytest.param(lambda: hertz_contact_time(1.0, 0.01, 1e9, 0.0), "speed",
                     id="hertz-zero-speed"),
        pytest.param(lambda: build().wall_velocity(0, np.zeros((1, 3))), "wall",
                     id="wall-index-no-walls"),
        pytest.param(lambda: build().run(steps=True), "steps", id="steps-bool"),
    ],
)  # fmt: skip
def test_bad_input_raises_config_error_naming_the_field(make, field):
    """Invalid configuration fails early with ConfigError naming the field."""
    with pytest.raises(ConfigError, match=field):
        make()


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"model": "cdt"}, "`model` must be a ContactModel or None; got str"),
        ({"shake": {"amplitude": 1}}, "`shake` must be a Shake or None; got dict"),
        ({"periodic": (1, 0.0, 1.0)}, "`periodic` must be a Periodic or None"),
        ({"timestep_policy": {}}, "`timestep_policy` must be a TimestepPolicy or None"),
        ({"materials": ["m"]}, "`materials` must be a sequence of Material"),
    ],
)
def test_arguments_of_the_wrong_type_are_named(kw, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        build(**kw)
    with pytest.raises(ConfigError, match="`interactions` must map"):
        Simulation(two_grains(), [GOOD_MAT], None)


def test_particle_overlapping_wall_at_start():
    """A particle cutting a wall at t = 0 is a ConfigError naming the particle
    and the wall; one just clear of it is fine."""
    floor = Plane((0, 0, 0), (0, 0, 1), "m", name="floor")
    with pytest.raises(ConfigError, match=r"particle 1 .*overlaps wall 'floor'"):
        build(
            two_grains(position=np.array([[0, 0, 0.01], [0.01, 0, 0.5e-3]])),
            walls=[floor],
        )
    build(
        two_grains(position=np.array([[0, 0, 0.01], [0.01, 0, 1.0001e-3]])),
        walls=[floor],
    )
    with pytest.raises(ConfigError, match=r"particle 1 .*starts behind wall 'floor'"):
        build(
            two_grains(position=np.array([[0, 0, 0.01], [0.01, 0, -0.05]])),
            walls=[floor],
        )


def test_particle_outside_a_cylinder_is_refused_unless_inside_another():
    """Outside a lone drum a particle never touches it: refused. In a mill with
    two bowls each bowl's particles lie behind the other bowl's wall, which is
    fine while they lie inside their own."""
    left = Cylinder(
        (-0.1, 0, 0), (0, 0, 1), 0.03, "m", z_range=(-0.05, 0.05), name="left"
    )
    right = Cylinder(
        (0.1, 0, 0), (0, 0, 1), 0.03, "m", z_range=(-0.05, 0.05), name="right"
    )
    apart = two_grains(position=np.array([[-0.1, 0, 0.0], [0.1, 0, 0.0]]))
    with pytest.raises(ConfigError, match=r"particle 1 .*starts behind wall 'left'"):
        build(apart, walls=[left])
    build(apart, walls=[left, right])
    between = two_grains(position=np.array([[-0.1, 0, 0.0], [0.0, 0, 0.0]]))
    with pytest.raises(ConfigError, match=r"particle 1 .*starts behind wall 'left'"):
        build(between, walls=[left, right])


# ---------------------------------------------------------------- divergence
NO_GUARD = TimestepPolicy(checked=False)


def test_heavy_initial_overlap_diverges_at_step_zero():
    """Two spheres almost on top of each other (overlap 1.8 R > overlap_limit)."""
    pos = np.array([[0.05, 0, 0], [0.0, 0, 0], [0.0002, 0, 0]])
    with pytest.raises(SimulationDivergedError) as info:
        build(two_grains(position=pos, radius=np.full(3, 1e-3)))
    assert info.value.step == 0
    assert info.value.particle in (1, 2)
    assert "overlap" in str(info.value)
    assert "check the initial positions" in str(info.value)


def test_step_far_too_large_diverges_with_step_and_particle():
    """Particle 2 flies at the floor and moves 0.7 R per step (guard bypassed):
    free in steps 0 and 1, overlap 0.65 R > 0.5 R in step 2."""
    R = 1e-3
    v = 10.0
    dt = 0.7 * R / v
    pos = np.array([[0.0, 0.0, 0.01], [0.01, 0.0, 0.01], [0.02, 0.0, 2.45 * R]])
    vel = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -v]])
    sim = build(
        two_grains(position=pos, radius=np.full(3, R), velocity=vel),
        walls=[Plane((0, 0, 0), (0, 0, 1), "m", name="floor")],
        gravity=(0.0, 0.0, 0.0),
        dt=dt,
        timestep_policy=NO_GUARD,
    )
    with pytest.raises(SimulationDivergedError) as info:
        sim.run(steps=10)
    err = info.value
    assert (err.step, err.particle) == (2, 2)
    assert f"{dt:.3g}" in str(err)
    assert err.detail["radius"] == R


def test_escaping_particle_diverges_with_step_and_particle():
    """A particle leaving the domain box at 95 m/s and dt = 1 ms: x = 0.095 (s+1)
    first exceeds 1 m in step s = 10."""
    vel = np.array([[0.0, 0.0, 0.0], [95.0, 0.0, 0.0]])
    sim = build(
        two_grains(position=np.array([[0.0, 0.5, 0.0], [0.0, 0.0, 0.0]]), velocity=vel),
        gravity=(0.0, 0.0, 0.0),
        dt=1e-3,
        timestep_policy=NO_GUARD,
        domain=((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)),
    )
    with pytest.raises(SimulationDivergedError) as info:
        sim.run(steps=100)
    assert (info.value.step, info.value.particle) == (10, 1)
    assert "domain" in str(info.value)
