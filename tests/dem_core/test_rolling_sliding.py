"""Single-sphere rigid-body checks on planes: incline roll/slide, rolling
resistance stop distance, static Hertz overlap.

Rigid-body mechanics of a solid sphere (I = 2/5 m R²) on a plane with Coulomb
friction; CDT/EPSD rolling torque μ_r F_n R* (PHYSICS §1.4, README "Contact
model"); Hertz static overlap δ = (3 m g / (4 E* √R))^(2/3) (PHYSICS §1.2).
"""

import math

import numpy as np
import pytest

from dem_core import ContactModel, Interaction, Material, Particles, Plane, Simulation

G = 9.81
BEAD = Material("bead", 5e7, 0.3, 2500)
RIGID = Material("rigid", math.inf, 0.3, 1.0)
R_BEAD = 5e-3


def static_overlap(m, R, E_eff, load):
    return (3 * load / (4 * E_eff * math.sqrt(R))) ** (2 / 3)


def sphere_on_plane(normal, *, mu, mu_r=0.0, rolling="none", e=0.3, vel=(0, 0, 0),
                    omega=(0, 0, 0), eta_r=0.3):  # fmt: skip
    """A bead just touching a rigid plane through the origin (a start overlap
    is refused), at rest unless ``vel``/``omega`` are given."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    inter = Interaction(e, mu, mu_r, rolling_damping=eta_r)
    return Simulation(
        Particles(
            (R_BEAD * (1 + 1e-9) * n)[None, :], np.array([R_BEAD]), "bead",
            velocity=np.array([vel], float), angular_velocity=np.array([omega], float),
        ),
        [BEAD, RIGID],
        {("bead", "bead"): inter, ("bead", "rigid"): inter},
        [Plane((0, 0, 0), tuple(n), "rigid", name="incline")],
        model=ContactModel(rolling=rolling),
        gravity=(0.0, 0.0, -G),
        dt="auto",
        impact_speed=0.1,
    )  # fmt: skip


def fit_acceleration(t, s):
    """Least-squares s = s0 + v0 t + a t²/2; returns a."""
    return 2.0 * np.polyfit(t, s, 2)[0]


MU_INCLINE = 0.3  # rolling without slip iff tan θ <= 3.5 μ  (θ_c = 46.4°)


@pytest.mark.parametrize("theta", [10.0, 30.0, 45.0, 48.0, 60.0, 70.0])
def test_incline_rolls_iff_tan_theta_below_3p5_mu(theta):
    """Sphere released on a plane inclined at θ: rolls without slipping with
    a = 5/7 g sin θ iff tan θ <= 3.5 μ, else slides with a = g (sin θ - μ cos θ)
    and spins up at ω̇ = 5/2 μ g cos θ / R."""
    th = math.radians(theta)
    n = np.array([-math.sin(th), 0.0, math.cos(th)])
    down = np.array([-math.cos(th), 0.0, -math.sin(th)])
    sim = sphere_on_plane(n, mu=MU_INCLINE)
    t, s = [], []
    while sim.time < 0.08:
        sim.run(steps=20)
        if sim.time > 0.01:
            t.append(sim.time)
            s.append(float(sim.pos[0] @ down))
    a = fit_acceleration(np.array(t), np.array(s))
    v = float(sim.vel[0] @ down)
    lever = -float(sim.pos[0] @ n) * n  # centre -> contact point
    v_contact = sim.vel[0] + np.cross(sim.omega[0], lever)
    rolls = math.tan(th) <= 3.5 * MU_INCLINE
    if rolls:
        assert a == pytest.approx(5 / 7 * G * math.sin(th), rel=1e-3)
        assert np.linalg.norm(v_contact) < 1e-3 * v
    else:
        assert a == pytest.approx(
            G * (math.sin(th) - MU_INCLINE * math.cos(th)), rel=1e-3
        )
        spin = float(sim.omega[0] @ np.cross(n, down))
        assert spin * R_BEAD == pytest.approx(2.5 * MU_INCLINE * G * math.cos(th) * sim.time,
                                              rel=5e-3)  # fmt: skip
        slip = float(v_contact @ down)
        expected_slip = (math.sin(th) - 3.5 * MU_INCLINE * math.cos(th)) * G * sim.time
        assert slip == pytest.approx(expected_slip, rel=2e-2)
    assert abs(float(sim.pos[0] @ n) - R_BEAD) < 1e-3 * R_BEAD  # stays on the plane


def roll_until_stopped(rolling, mu_r, v0, eta_r=0.3):
    """A bead rolling (ω = v0/R) along +x on the floor; return (stop distance, sim)."""
    sim = sphere_on_plane((0, 0, 1), mu=0.5, mu_r=mu_r, rolling=rolling,
                          vel=(v0, 0, 0), omega=(0, v0 / R_BEAD, 0), eta_r=eta_r)  # fmt: skip
    x0 = float(sim.pos[0, 0])
    t_stop = 1.4 * v0 / (mu_r * G)
    while sim.vel[0, 0] > 0.0:
        sim.run(steps=5)
        assert sim.time < 2 * t_stop, "did not stop"
    return float(sim.pos[0, 0]) - x0, sim


@pytest.mark.parametrize(("mu_r", "v0"), [(0.05, 0.2), (0.1, 0.3), (0.2, 0.5)])
def test_cdt_rolling_friction_stop_distance(mu_r, v0):
    """CDT rolling torque μ_r F_n R against ω: v̇ = -μ_r g / 1.4 while rolling
    without slip, so the sphere stops after s = 0.7 v0² / (μ_r g), at t = 1.4 v0/(μ_r g)."""
    s, sim = roll_until_stopped("cdt", mu_r, v0)
    assert s == pytest.approx(0.7 * v0**2 / (mu_r * G), rel=1e-2)  # spec: 3 %
    assert sim.time == pytest.approx(1.4 * v0 / (mu_r * G), rel=1e-2)
    # all the kinetic energy 1/2 (1.4 m) v0² goes into rolling dissipation
    ke0 = 0.5 * 1.4 * sim.mass[0] * v0**2
    assert sim.energy().dissipation["rolling"] == pytest.approx(ke0, rel=2e-3)


@pytest.mark.parametrize(("mu_r", "v0"), [(0.05, 0.2), (0.1, 0.3), (0.2, 0.5)])
def test_epsd_rolling_friction_stop_distance(mu_r, v0):
    """EPSD: the spring saturates at μ_r |F_n| R while rolling, so the stop
    distance is the CDT one, 0.7 v0² / (μ_r g); then the sphere
    comes to rest (the dashpot kills the rocking)."""
    s, sim = roll_until_stopped("epsd", mu_r, v0)
    assert s == pytest.approx(0.7 * v0**2 / (mu_r * G), rel=1e-2)  # spec: ~5 %
    x = float(sim.pos[0, 0])
    sim.run(0.2)
    assert abs(float(sim.pos[0, 0]) - x) < 0.01 * s
    assert abs(sim.vel[0, 0]) < 1e-3 * v0


@pytest.mark.parametrize(
    ("ball", "wall", "R"),
    [
        pytest.param(Material("steel", 1.8e11, 0.27, 7700), Material("bowl", 1.8e11, 0.27, 7700),
                     7.5e-3, id="steel-on-steel"),
        pytest.param(Material("powder", 1e7, 0.3, 2500), RIGID, 1e-3, id="powder-on-rigid"),
        pytest.param(Material("nylon", 2.5e9, 0.4, 1000), Material("glass", 4.8e10, 0.2, 2800),
                     0.01, id="nylon-on-glass"),
    ],
)  # fmt: skip
def test_static_overlap_of_resting_sphere(ball, wall, R):
    """A sphere settled on a plane (e = 0.3) carries its weight with the Hertz
    overlap δ = (3 m g / (4 E* √R))^(2/3), 1/E* = (1-ν_b²)/E_b + (1-ν_w²)/E_w."""
    inter = Interaction(0.3, 0.5)
    sim = Simulation(
        Particles(np.array([[0.0, 0.0, R]]), np.array([R]), ball.name),
        [ball, wall],
        {(ball.name, ball.name): inter, (ball.name, wall.name): inter},
        [Plane((0, 0, 0), (0, 0, 1), wall.name)],
        model=ContactModel(rolling="none"),
        dt="auto",
    )
    inv_e = (1 - ball.poisson_ratio**2) / ball.young_modulus
    if math.isfinite(wall.young_modulus):
        inv_e += (1 - wall.poisson_ratio**2) / wall.young_modulus
    m = ball.density * 4 / 3 * math.pi * R**3
    delta = static_overlap(m, R, 1 / inv_e, m * G)
    # ~10 damped oscillation periods of the linearised contact
    period = 2 * math.pi / math.sqrt(1.5 * G / delta)
    sim.run(30 * period)
    assert R - sim.pos[0, 2] == pytest.approx(delta, rel=1e-3)
    assert abs(sim.force[0, 2]) < 1e-3 * m * G


@pytest.mark.parametrize("twist", [0.0, 1.0, 3.0])
def test_cdt_torque_follows_the_full_relative_spin_with_torsion_removed(twist):
    """CDT (LIGGGHTS cdt, the rolling part of EDEM's standard torque):
    M = -μ_r F_n R* (ω - (ω·n) n) / |ω| for a relative spin ω with a twisting part."""
    R, delta, mu_r = 0.005, 1e-5, 0.2
    mat = Material("m", 1e8, 0.3, 2500.0)
    omega = np.array([[2.0, 0.0, twist], [0.0, 0.0, 0.0]])
    sim = Simulation(
        Particles(np.array([[0, 0, R - delta / 2], [0, 0, -R + delta / 2]]), np.full(2, R), "m",
                  angular_velocity=omega),
        [mat], {("m", "m"): Interaction(0.5, 0.5, mu_r)}, gravity=(0, 0, 0),
        model=ContactModel(rolling="cdt", tangential_damping=False),
    )  # fmt: skip
    e_eff = mat.young_modulus / (2 * (1 - mat.poisson_ratio**2))
    r_eff = R / 2
    f_el = 4 / 3 * e_eff * math.sqrt(r_eff) * delta**1.5
    expected = -mu_r * f_el * r_eff * 2.0 / math.hypot(2.0, twist)
    assert sim.torque[0, 0] == pytest.approx(expected, rel=1e-6)
    assert sim.torque[0, 2] == pytest.approx(0.0, abs=1e-15)
    assert sim.torque[1, 0] == pytest.approx(-expected, rel=1e-6)
