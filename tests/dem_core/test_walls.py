"""Wall kinematics: a rotating drum and a planetary-mill bowl.

walls.py: v(x) = Ω_orbit × (c(t) - o) + spin × (x - c(t)), c(t) the body origin
revolving about the sun axis; a planetary bowl with transmission ratio r spins
at (1 + r) Ω in the lab frame (PHYSICS §4.1: P7, 1 : -2, 350 rpm, 70 mm).
"""

import math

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
    Plane,
    Simulation,
)

STEEL = Material("steel", 2e11, 0.3, 7800)
BALL = Material("ball", 1e8, 0.3, 7800)
INTER = {
    ("ball", "ball"): Interaction(0.5, 0.3),
    ("ball", "steel"): Interaction(0.5, 0.3),
}
TIMES = [0.0, 0.013, 0.1, 1.7, 12.345]


def rotate(v, axis, angle):
    """Rodrigues rotation of ``v`` about the unit ``axis``."""
    k = np.asarray(axis, float)
    return (
        v * math.cos(angle)
        + np.cross(k, v) * math.sin(angle)
        + k * np.dot(k, v) * (1 - math.cos(angle))
    )


def one_ball_sim(walls, at):
    return Simulation(
        Particles(np.array([at], float), np.array([2e-3]), "ball"),
        [BALL, STEEL],
        INTER,
        walls,
        model=ContactModel(rolling="none"),
        dt="auto",
    )


def sample_points(centre, n=7, seed=0):
    return np.asarray(centre) + np.random.default_rng(seed).uniform(-0.05, 0.05, (n, 3))


@pytest.mark.parametrize(
    ("centre", "axis", "omega"),
    [
        ((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 1.05),
        ((0.01, -0.02, 0.03), (1.0, 1.0, 0.0), -7.3),
        ((0.2, 0.1, -0.1), (0.3, -0.2, 0.9), 40.0),
    ],
)
def test_rotating_drum_wall_velocity(centre, axis, omega):
    """Drum turning at ω about the axis â through c: v(x) = ω â × (x - c) at
    any point and time (rigid rotation about a fixed axis)."""
    a = np.asarray(axis) / np.linalg.norm(axis)
    drum = Cylinder(
        centre, axis, 0.04, "steel", motion=Motion.rotation(centre, axis, omega)
    )
    sim = one_ball_sim([drum], centre)
    pts = sample_points(centre)
    for t in TIMES:
        expected = np.cross(omega * a, pts - np.asarray(centre))
        np.testing.assert_allclose(
            sim.wall_velocity(0, pts, t), expected, rtol=0, atol=1e-13
        )


OMEGA_P7 = 350 * 2 * math.pi / 60  # main disk, 350 rpm = 36.65 rad/s
R_ORBIT = 0.07


def planetary_bowl(sun_center=(0.0, 0.0, 0.0), sun_axis=(0.0, 0.0, 1.0), phase=0.0,
                   ratio=-2.0):  # fmt: skip
    mot = Motion.planetary(
        sun_center, sun_axis, OMEGA_P7, R_ORBIT, ratio=ratio, phase=phase
    )
    c0 = np.asarray(mot.origin)
    k = np.asarray(sun_axis) / np.linalg.norm(sun_axis)
    walls = [
        Cylinder(tuple(c0), tuple(k), 0.025, "steel", z_range=(0.0, 0.03), motion=mot,
                 name="bowl"),
        # a lid whose reference point is off the bowl axis: it is carried round
        Plane(tuple(c0 + 0.03 * k + 0.01 * np.cross(k, [1.0, 0.2, 0.3])), tuple(-k), "steel",
              radius=0.025, motion=mot, name="lid"),
    ]  # fmt: skip
    return one_ball_sim(walls, c0 + 0.015 * k), mot, c0, k


@pytest.mark.parametrize(
    ("sun_center", "sun_axis", "phase"),
    [
        ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.0),
        ((0.05, -0.02, 0.1), (0.0, 0.0, 1.0), 1.1),
        ((0.0, 0.0, 0.0), (1.0, 0.0, 1.0), -2.5),
    ],
)
def test_planetary_bowl_wall_velocity(sun_center, sun_axis, phase):
    """P7 bowl (ratio -2, orbit 70 mm, disk 350 rpm): the bowl centre revolves
    about the sun axis at Ω and v(x) = Ω k × (c(t) - o) + (1 + ratio) Ω k × (x - c(t))."""
    sim, mot, c0, k = planetary_bowl(sun_center, sun_axis, phase)
    o = np.asarray(sun_center)
    assert np.linalg.norm(c0 - o) == pytest.approx(R_ORBIT, rel=1e-12)
    assert abs(np.dot(c0 - o, k)) < 1e-15
    np.testing.assert_allclose(
        mot.spin, -OMEGA_P7 * k, atol=1e-12
    )  # -350 rpm in the lab
    for t in TIMES:
        c = o + rotate(c0 - o, k, OMEGA_P7 * t)
        pts = sample_points(c, seed=int(t * 1000))
        expected = np.cross(OMEGA_P7 * k, c - o) + (1 - 2) * OMEGA_P7 * np.cross(
            k, pts - c
        )
        for w in (0, 1):  # bowl and lid share the motion
            np.testing.assert_allclose(sim.wall_velocity(w, pts, t), expected, rtol=0,
                                       atol=1e-12)  # fmt: skip
        # a point on the bowl axis moves with the centre: |v| = Ω R_orbit
        assert np.linalg.norm(sim.wall_velocity(0, c[None, :], t)) == pytest.approx(
            OMEGA_P7 * R_ORBIT, rel=1e-12
        )


def test_planetary_phase_sets_start_angle():
    """``phase`` is the bowl's angular position about the sun axis at t = 0,
    and phase φ at t = 0 is the bowl of phase 0 at t = φ/Ω."""
    _, _, c0, k = planetary_bowl()
    _, _, c1, _ = planetary_bowl(phase=0.8)
    cos = np.dot(c0, c1) / R_ORBIT**2
    assert cos == pytest.approx(math.cos(0.8), abs=1e-12)
    assert np.dot(np.cross(c0, c1), k) > 0  # counter-clockwise about k
    sim0, _, _, _ = planetary_bowl()
    sim1, _, _, _ = planetary_bowl(phase=0.8)
    pts = sample_points(c1)
    np.testing.assert_allclose(sim1.wall_velocity(0, pts, 0.0),
                               sim0.wall_velocity(0, pts, 0.8 / OMEGA_P7), atol=1e-12)  # fmt: skip


@pytest.mark.parametrize("ratio", [-2.0, -1.0, 0.0, 1.5])
def test_wall_frame_moves_with_wall_velocity(ratio):
    """The rendered geometry and the wall velocity agree: the lid's body-fixed
    reference point p(t) (wall_frame slots 0-2) has dp/dt = v(p(t)) (central
    difference), and its normal stays the rotated body normal."""
    sim, _, _, k = planetary_bowl(sun_axis=(0.2, 0.0, 1.0), ratio=ratio)
    h = 1e-6
    for t in TIMES[1:]:
        p = sim.wall_frame(t)[1, :3]
        dp = (sim.wall_frame(t + h)[1, :3] - sim.wall_frame(t - h)[1, :3]) / (2 * h)
        v = sim.wall_velocity(1, p[None, :], t)[0]
        np.testing.assert_allclose(dp, v, rtol=0, atol=1e-7 * np.linalg.norm(v))
        np.testing.assert_allclose(sim.wall_frame(t)[1, 3:6], -k, atol=1e-12)


RAMP = 0.4  # s
RAMP_TIMES = [0.0, 0.013, 0.1, 0.25, 0.399, 0.4, 0.41, 1.7]


def ramp_clock(t, start=0.0, ramp=RAMP):
    """Analytic speed scale s(t) and turned time τ(t) = ∫ s dt of a linear ramp."""
    u = t - start
    if u < 0:
        return 0.0, 0.0
    if u < ramp:
        return u / ramp, 0.5 * u * u / ramp
    return 1.0, u - 0.5 * ramp


def ramped_bowl(ratio=-2.0, start=0.0):
    mot = Motion.planetary(
        (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), OMEGA_P7, R_ORBIT, ratio=ratio,
        ramp_start=start, ramp_time=RAMP,
    )  # fmt: skip
    c0 = np.asarray(mot.origin)
    k = np.array([0.0, 0.0, 1.0])
    walls = [
        Cylinder(tuple(c0), tuple(k), 0.025, "steel", z_range=(0.0, 0.03), motion=mot, name="bowl"),
        Plane(tuple(c0 + 0.03 * k + [0.01, -0.004, 0.0]), tuple(-k), "steel", radius=0.025,
              motion=mot, name="lid"),
    ]  # fmt: skip
    return one_ball_sim(walls, c0 + 0.015 * k), c0, k


@pytest.mark.parametrize("start", [0.0, 0.3])
def test_ramped_planetary_bowl_turns_by_the_integral_of_its_speed(start):
    """Disk speed rising linearly from 0 to Ω over 0.4 s from ``start``: the
    bowl centre has turned by Ω τ(t), τ = ∫ s dt, and the wall velocity is
    s(t) × the full-speed kinematics (the bowl keeps ratio -2 to the disk)."""
    sim, c0, k = ramped_bowl(start=start)
    for t in [start + x for x in RAMP_TIMES] + [0.5 * start]:
        s, tau = ramp_clock(t, start)
        c = rotate(c0, k, OMEGA_P7 * tau)
        np.testing.assert_allclose(sim.wall_frame(t)[0, 6:9], c, rtol=0, atol=1e-14)
        pts = sample_points(c, seed=int(t * 1000))
        expected = s * (np.cross(OMEGA_P7 * k, c) - OMEGA_P7 * np.cross(k, pts - c))
        for w in (0, 1):
            np.testing.assert_allclose(
                sim.wall_velocity(w, pts, t), expected, rtol=0, atol=1e-12
            )


@pytest.mark.parametrize("ratio", [-2.0, 1.5])
def test_ramped_wall_frame_moves_with_wall_velocity(ratio):
    """During and after the ramp the lid's body-fixed point has dp/dt = v(p)
    (central difference), so contact velocities match the moving surface."""
    sim, _, _ = ramped_bowl(ratio=ratio)
    h = 1e-6
    for t in [0.013, 0.1, 0.25, 0.399, 0.41, 1.7]:
        p = sim.wall_frame(t)[1, :3]
        dp = (sim.wall_frame(t + h)[1, :3] - sim.wall_frame(t - h)[1, :3]) / (2 * h)
        v = sim.wall_velocity(1, p[None, :], t)[0]
        np.testing.assert_allclose(dp, v, rtol=0, atol=1e-6 * np.linalg.norm(v))


def test_motion_ramp_values_are_validated():
    with pytest.raises(ConfigError, match=r"`motion\.ramp_time` must be in"):
        Motion.rotation((0, 0, 0), (0, 1, 0), 1.0, ramp_time=-1.0)
    with pytest.raises(ConfigError, match=r"`motion\.ramp_start` must be finite"):
        Motion(ramp_start=math.inf)
