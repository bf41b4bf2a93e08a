"""Chung & Ooi (2011) impact benchmarks, Tests 1-4 and 7.

Inputs and expected numbers: /work/shared/design/PHYSICS.md sections 2 and 3
(Y.C. Chung, J.Y. Ooi, Granular Matter 13 (2011) 643-656; LIGGGHTS-PFM, Yade and
PySPH implementations of the benchmark).
"""

import math

import numpy as np
import pytest

from dem_core import ContactModel, Interaction, Material, Particles, Plane, Simulation

RIGID = Material("rigid", math.inf, 0.3, 1.0)


def hertz_impact(m_eff, R_eff, E_eff, v):
    """Elastic Hertz impact (PHYSICS §2): (delta_max, F_max, t_c)."""
    delta = (15.0 * m_eff * v**2 / (16.0 * E_eff * math.sqrt(R_eff))) ** 0.4
    force = 4.0 / 3.0 * E_eff * math.sqrt(R_eff) * delta**1.5
    t_c = 2.87 * (m_eff**2 / (R_eff * E_eff**2 * v)) ** 0.2
    return delta, force, t_c


def sphere_mass(material, R):
    return material.density * 4.0 / 3.0 * math.pi * R**3


def track_contact(sim, overlap, chunk=1, max_steps=10**6):
    """Step until a contact has begun and ended; return (max overlap, max |F|, duration).

    ``overlap(sim)`` gives the current overlap [m]; the force is that on particle 0.
    """
    d_max = 0.0
    f_max = 0.0
    n_in = 0
    for _ in range(max_steps // chunk):
        sim.run(steps=chunk)
        d = overlap(sim)
        if d > 0.0:
            n_in += chunk
            d_max = max(d_max, d)
            f_max = max(f_max, float(np.linalg.norm(sim.force[0])))
        elif n_in:
            return d_max, f_max, n_in * sim.dt
    raise AssertionError("the contact did not end")


def plane_impact(material, R, speed, e, mu, dt, theta_deg=0.0):
    """A sphere hitting a rigid plane z = 0 at ``theta_deg`` from the normal, no gravity."""
    th = math.radians(theta_deg)
    sim = Simulation(
        Particles(
            np.array([[0.0, 0.0, R * (1.0 + 1e-7)]]),
            np.array([R]),
            material.name,
            velocity=np.array([[speed * math.sin(th), 0.0, -speed * math.cos(th)]]),
        ),
        [material, RIGID],
        {
            (material.name, material.name): Interaction(e, mu),
            (material.name, "rigid"): Interaction(e, mu),
        },
        [Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "rigid", name="floor")],
        model=ContactModel(rolling="none"),
        gravity=(0.0, 0.0, 0.0),
        dt=dt,
        impact_speed=speed,
    )
    result = track_contact(sim, lambda s: R - s.pos[0, 2])
    return sim, result


# ---------------------------------------------------------------- Test 1
@pytest.mark.parametrize(
    ("E", "nu", "rho", "f_paper", "d_paper", "t_paper"),
    [
        pytest.param(4.8e10, 0.20, 2800, 10.70e3, 274e-6, 40.4e-6, id="glass"),
        pytest.param(2.0e10, 0.25, 2500, 7.11e3, 368e-6, 54.2e-6, id="limestone"),
    ],
)
def test_test1_two_sphere_elastic_normal_impact(E, nu, rho, f_paper, d_paper, t_paper):
    """Chung & Ooi Test 1: R = 10 mm spheres at ±10 m/s, e = 1: Hertz peak force,
    overlap and duration (PHYSICS §3.1), m* = m/2, R* = R/2."""
    R = 0.010
    mat = Material("ball", E, nu, rho)
    sim = Simulation(
        Particles(
            np.array([[-R * (1 + 1e-5), 0.0, 0.0], [R * (1 + 1e-5), 0.0, 0.0]]),
            np.full(2, R),
            "ball",
            velocity=np.array([[10.0, 0.0, 0.0], [-10.0, 0.0, 0.0]]),
        ),
        [mat],
        {("ball", "ball"): Interaction(1.0, 0.35)},
        model=ContactModel(rolling="none"),
        gravity=(0.0, 0.0, 0.0),
        dt=1e-8,
        impact_speed=20.0,
    )
    d_max, f_max, t_c = track_contact(
        sim, lambda s: 2 * R - float(np.linalg.norm(s.pos[0] - s.pos[1]))
    )
    m = sphere_mass(mat, R)
    d_th, f_th, t_th = hertz_impact(m / 2, R / 2, E / (2 * (1 - nu**2)), 20.0)
    # the analytic formulas reproduce the benchmark table
    assert f_th == pytest.approx(f_paper, rel=1e-3)
    assert d_th == pytest.approx(d_paper, rel=2e-3)
    assert t_th == pytest.approx(t_paper, rel=2e-3)
    # the engine reproduces both
    for got, th, paper in (
        (f_max, f_th, f_paper),
        (d_max, d_th, d_paper),
        (t_c, t_th, t_paper),
    ):
        assert got == pytest.approx(th, rel=5e-3)
        assert got == pytest.approx(paper, rel=1e-2)
    # elastic and symmetric: the spheres leave with the approach speed
    np.testing.assert_allclose(
        sim.vel, [[-10.0, 0, 0], [10.0, 0, 0]], rtol=0, atol=1e-6
    )


# ---------------------------------------------------------------- Test 2
@pytest.mark.parametrize(
    ("E", "nu", "rho", "f_paper", "t_paper"),
    [
        pytest.param(7.0e10, 0.30, 2699, 11.37e3, 732e-6, id="Al-alloy"),
        pytest.param(4.0e10, 0.35, 1800, 7.23e3, 768e-6, id="Mg-alloy"),
    ],
)
def test_test2_sphere_rigid_plane_elastic_impact(E, nu, rho, f_paper, t_paper):
    """Chung & Ooi Test 2: R = 0.1 m sphere on a rigid plane at 0.2 m/s, e = 1:
    E* = E/(1-ν²), m* = m, R* = R (PHYSICS §3.1)."""
    R = 0.10
    mat = Material("ball", E, nu, rho)
    sim, (d_max, f_max, t_c) = plane_impact(mat, R, 0.2, 1.0, 0.0, dt=1e-7)
    d_th, f_th, t_th = hertz_impact(sphere_mass(mat, R), R, E / (1 - nu**2), 0.2)
    assert f_th == pytest.approx(f_paper, rel=2e-3)
    assert t_th == pytest.approx(t_paper, rel=2e-3)
    for got, th in ((f_max, f_th), (d_max, d_th), (t_c, t_th)):
        assert got == pytest.approx(th, rel=5e-3)
    assert f_max == pytest.approx(f_paper, rel=1e-2)
    assert t_c == pytest.approx(t_paper, rel=1e-2)
    assert sim.vel[0, 2] == pytest.approx(0.2, rel=1e-5)


# ---------------------------------------------------------------- Test 3
AL_OXIDE = Material("al_oxide", 3.8e11, 0.23, 4000)
CAST_IRON = Material("cast_iron", 1.0e11, 0.25, 7000)


@pytest.mark.parametrize("e", [0.2, 0.4, 0.6, 0.8, 1.0])
@pytest.mark.parametrize("mat", [AL_OXIDE, CAST_IRON], ids=lambda m: m.name)
def test_test3_restitution_sweep(mat, e):
    """Chung & Ooi Test 3: R = 2.5 mm at 3.9 m/s on a rigid plane; with the
    unclipped Tsuji damping the rebound COR v_out/v_in equals the input e
    (PHYSICS §1.3, §3.1)."""
    sim, _ = plane_impact(mat, 2.5e-3, 3.9, e, 0.0, dt=1e-8)
    assert sim.vel[0, 2] / 3.9 == pytest.approx(e, rel=5e-3)  # benchmark: 1 %
    np.testing.assert_allclose(sim.vel[0, :2], 0.0, atol=1e-12)


# ---------------------------------------------------------------- Test 4
AL_ALLOY_T4 = Material("al_alloy", 7.0e10, 0.33, 2700)
E_T4, MU_T4, V_T4, R_T4 = 0.98, 0.092, 3.9, 2.5e-3


def oblique(mat, theta_deg):
    sim, _ = plane_impact(mat, R_T4, V_T4, E_T4, MU_T4, dt=1e-8, theta_deg=theta_deg)
    th = math.radians(theta_deg)
    e_t = sim.vel[0, 0] / (V_T4 * math.sin(th))
    return sim, e_t


@pytest.mark.parametrize("theta", [35, 40, 50, 60, 70, 80, 85])
@pytest.mark.parametrize("mat", [AL_OXIDE, AL_ALLOY_T4], ids=lambda m: m.name)
def test_test4_oblique_impact_sliding_regime(mat, theta):
    """Chung & Ooi Test 4, gross sliding (tan θ > 3.5 μ(1+e), θ > 32.5°):
    e_t = 1 - μ(1+e)/tan θ and rebound spin 2.5 μ(1+e) v cos θ / R, turned so
    that it opposes the slip (PHYSICS §3.2)."""
    sim, e_t = oblique(mat, theta)
    th = math.radians(theta)
    assert math.tan(th) > 3.5 * MU_T4 * (1 + E_T4)
    assert e_t == pytest.approx(1 - MU_T4 * (1 + E_T4) / math.tan(th), rel=2e-2)
    # slide along +x on the floor z = 0: the spin about +y rolls the sphere forward
    spin = 2.5 * MU_T4 * (1 + E_T4) * V_T4 * math.cos(th) / R_T4
    assert sim.omega[0, 1] == pytest.approx(spin, rel=2e-2)
    np.testing.assert_allclose(sim.omega[0, [0, 2]], 0.0, atol=1e-9)
    assert sim.vel[0, 2] == pytest.approx(E_T4 * V_T4 * math.cos(th), rel=1e-3)
    assert abs(sim.vel[0, 1]) < 1e-12


# digitised Chung & Ooi curves in the sticking regime (PHYSICS §3.2 table):
# theta -> (e_t Al2O3, e_t Al alloy, omega' [rad/s])
PAPER_STICK = {
    10: (0.688, 0.671, 211.0),
    15: (0.624, 0.611, 373.0),
    20: (0.614, 0.606, 506.0),
    25: (0.636, 0.634, 593.0),
    30: (0.680, 0.678, 609.0),
}


@pytest.mark.parametrize("theta", sorted(PAPER_STICK))
@pytest.mark.parametrize("mat", [AL_OXIDE, AL_ALLOY_T4], ids=lambda m: m.name)
def test_test4_oblique_impact_sticking_regime_matches_paper(mat, theta):
    """Chung & Ooi Test 4 below θ_c: the tangentially compliant Mindlin contact
    gives e_t below the rigid 5/7 and follows the digitised paper curves
    (loose tolerance: the curves are read off figures)."""
    sim, e_t = oblique(mat, theta)
    et_al2o3, et_al, omega_paper = PAPER_STICK[theta]
    paper = et_al2o3 if mat is AL_OXIDE else et_al
    assert e_t == pytest.approx(paper, rel=3e-2)
    assert sim.omega[0, 1] == pytest.approx(omega_paper, rel=6e-2)


# ---------------------------------------------------------------- Test 7
@pytest.mark.parametrize("w", [0.175, 1.0, 4.0, 10.0, 21.0])
def test_test7_opposite_spins_give_no_tangential_velocity(w):
    """Chung & Ooi Test 7: equal spheres (Al alloy, R = 0.1 m, ±0.2 m/s, e = 0.5,
    μ = 0.4) spinning +w and -w about the same axis normal to the line of
    centres have equal contact-point surface velocities: no slip, so no
    tangential velocity and unchanged spins after impact (PHYSICS §3.2)."""
    R = 0.10
    mat = Material("al", 7.0e10, 0.33, 2700)

    def collide(spins):
        sim = Simulation(
            Particles(
                np.array([[-R * (1 + 1e-6), 0.0, 0.0], [R * (1 + 1e-6), 0.0, 0.0]]),
                np.full(2, R),
                "al",
                velocity=np.array([[0.2, 0.0, 0.0], [-0.2, 0.0, 0.0]]),
                angular_velocity=np.array([[0.0, 0.0, spins[0]], [0.0, 0.0, spins[1]]]),
            ),
            [mat],
            {("al", "al"): Interaction(0.5, 0.4)},
            model=ContactModel(rolling="none"),
            gravity=(0.0, 0.0, 0.0),
            dt=5e-7,
            impact_speed=0.4,
        )
        track_contact(sim, lambda s: 2 * R - float(np.linalg.norm(s.pos[0] - s.pos[1])))
        return sim

    sim = collide((w, -w))
    assert sim.vel[0, 0] == pytest.approx(-0.1, rel=1e-3)  # e = 0.5
    assert np.all(np.abs(sim.vel[:, 1:]) < 1e-6 * 0.2)
    np.testing.assert_allclose(sim.omega, [[0, 0, w], [0, 0, -w]], rtol=1e-9, atol=0)
    # control: equal spins (+w, +w) do slip, so a sign error would show
    same = collide((w, w))
    assert abs(same.vel[0, 1]) > 0.1 * min(w * R, 0.1)
    assert same.vel[0, 1] == pytest.approx(-same.vel[1, 1], rel=1e-9)
