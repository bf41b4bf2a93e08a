"""Observables on synthetic beds whose answer is known."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dem_core.observables import (
    drum_free_surface,
    fit_angle_of_repose,
    flow_regime,
    froude_number,
    linear_trend,
    radial_packing_profile,
    sphere_slab_volume,
)


def tilted_bed(angle_deg, drum_r=0.04, d=0.002, depth=0.006, seed=0):
    """Spheres on a jittered cubic lattice filling the drum below z = tan(θ) x - 0.01."""
    rng = np.random.default_rng(seed)
    g = np.arange(-drum_r, drum_r, d) + 0.5 * d
    y = np.arange(0.0, depth, d) + 0.5 * d
    X, Y, Z = np.meshgrid(g, y, g, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    pts[:, [0, 2]] += rng.uniform(-0.05 * d, 0.05 * d, (len(pts), 2))
    inside = np.hypot(pts[:, 0], pts[:, 2]) < drum_r - 0.5 * d
    below = pts[:, 2] < math.tan(math.radians(angle_deg)) * pts[:, 0] - 0.01
    pts = pts[inside & below]
    return pts, np.full(len(pts), 0.5 * d)


@pytest.mark.parametrize("angle", [20.0, 30.0, 40.0])
def test_fit_recovers_the_angle_of_a_tilted_bed(angle):
    pts, r = tilted_bed(angle)
    surface = drum_free_surface(pts[:, 0], pts[:, 2], r, 0.04, 0.006, 0.005, 0.002)
    assert 0.45 < surface.bulk_fraction < 0.6  # simple cubic: π/6
    fit = fit_angle_of_repose(surface, 0.6)
    assert fit.n_points >= 5
    assert fit.angle_deg == pytest.approx(angle, abs=1.5)
    chord = fit_angle_of_repose(surface, 0.6, drum_radius=0.04)  # chord from the line
    assert chord.angle_deg == pytest.approx(angle, abs=1.5)


def test_empty_drum_has_no_angle():
    surface = drum_free_surface(
        np.zeros(0), np.zeros(0), np.zeros(0), 0.04, 0.006, 0.005, 0.002
    )
    assert math.isnan(fit_angle_of_repose(surface).angle_deg)


@given(zc=st.floats(-1.0, 1.0), r=st.floats(0.01, 1.0), cut=st.floats(-1.5, 1.5))
def test_slab_volumes_add_up_to_the_sphere(zc, r, cut):
    zc_a, r_a = np.array([zc]), np.array([r])
    full = 4.0 / 3.0 * math.pi * r**3
    below = sphere_slab_volume(zc_a, r_a, -10.0, cut)[0]
    above = sphere_slab_volume(zc_a, r_a, cut, 10.0)[0]
    assert below + above == pytest.approx(full, rel=1e-9)
    assert below >= -1e-12 * full
    assert above >= -1e-12 * full


def test_froude_and_regimes():
    assert froude_number(60.0, 9.81 / (2 * math.pi) ** 2) == pytest.approx(1.0)
    assert [flow_regime(f) for f in (1e-5, 1e-3, 0.05, 0.5, 2.0)] == [
        "slumping", "rolling", "cascading", "cataracting", "centrifuging",
    ]  # fmt: skip


def test_linear_trend_of_a_line_and_of_noise():
    t = np.linspace(0, 1, 20)
    slope, se = linear_trend(t, 3.0 * t + 1.0)
    assert slope == pytest.approx(3.0)
    assert se == pytest.approx(0.0, abs=1e-9)
    assert math.isnan(linear_trend(t[:2], t[:2])[0])


def test_radial_profile_of_a_uniform_column():
    rng = np.random.default_rng(3)
    n = 20000
    rr = 0.01 * np.sqrt(rng.random(n))
    z = rng.uniform(0.0, 0.01, n)
    r = np.full(n, 1e-5)
    shells, phi = radial_packing_profile(rr, z + 0.0, r, 0.01, -1.0, 1.0, 4)
    expected = n * 4 / 3 * math.pi * 1e-15 / (math.pi * 1e-4 * 2.0)
    assert np.allclose(phi, expected, rtol=0.05)
    assert shells.tolist() == pytest.approx([0.00125, 0.00375, 0.00625, 0.00875])


def test_shell_speed_ratio_of_a_rigidly_turning_charge_is_one():
    from dem_core.observables import shell_speed_ratio

    rng = np.random.default_rng(4)
    R, omega, r = 0.02, 3.0, 0.001
    theta = rng.uniform(0.0, 2.0 * np.pi, 200)
    rho = np.where(rng.random(200) < 0.5, R - r, rng.uniform(0.0, R - 3 * r, 200))
    x, z = rho * np.cos(theta), rho * np.sin(theta)
    # rigid rotation about +y: v = ω ŷ × (x, 0, z) = ω (z, 0, -x)
    ratio = shell_speed_ratio(x, z, omega * z, -omega * x, np.full(200, r), R, omega)
    assert ratio == pytest.approx((R - r) / R)
    at_rest = shell_speed_ratio(x, z, 0 * x, 0 * z, np.full(200, r), R, omega)
    assert at_rest == 0.0
