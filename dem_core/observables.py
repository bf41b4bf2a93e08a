"""Observables of the calibration tests, computed from particle positions and books.

Free surface and dynamic angle of repose of a rotating drum, Froude number and
flow regime, packing fraction and its radial profile in a cylinder, and the
volume of a sphere inside a slab (used to spread particle volume over bins).
All lengths in m, angles in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError

G = 9.81


def sphere_slab_volume(
    zc: np.ndarray, r: np.ndarray, z0: float, z1: float
) -> np.ndarray:
    """Volume [m³] of spheres (centre heights ``zc``, radii ``r``) between z0 and z1."""
    a = np.clip(z0 - zc, -r, r)
    b = np.clip(z1 - zc, -r, r)
    # ∫ π (r² - u²) du from a to b
    return np.pi * (r * r * (b - a) - (b**3 - a**3) / 3.0)


@dataclass(frozen=True)
class FreeSurface:
    """A free-surface profile: column centres ``x`` and surface heights ``z`` [m].

    Columns without a surface (empty, or where the surface meets the wall) are NaN.
    ``bulk_fraction`` is the solid fraction found inside the bed.
    """

    x: np.ndarray
    z: np.ndarray
    bulk_fraction: float


def _disc_area_fraction(x0, x1, z0, z1, radius, samples: int = 8) -> np.ndarray:
    """Fraction of each rectangle [x0, x1] × [z0, z1] inside the disc of ``radius``."""
    u = (np.arange(samples) + 0.5) / samples
    xs = x0[:, None, None] + (x1 - x0)[:, None, None] * u[None, :, None]
    zs = z0[:, None, None] + (z1 - z0)[:, None, None] * u[None, None, :]
    return np.mean(xs * xs + zs * zs < radius * radius, axis=(1, 2))


def drum_free_surface(
    x: np.ndarray,
    z: np.ndarray,
    radius: np.ndarray,
    drum_radius: float,
    depth: float,
    column_width: float,
    layer_height: float,
) -> FreeSurface:
    """The free surface of a drum charge by the half-bulk-fraction rule.

    The drum cross-section (centre at the origin, ``x`` horizontal, ``z`` up)
    is cut into columns of ``column_width`` and layers of ``layer_height``.
    Each sphere's volume is spread over the layers it spans (exact slab
    volumes) in the column of its centre, and divided by the part of the cell
    inside the drum times ``depth`` (the axial length): the local solid
    fraction φ. The bulk fraction φ_b is the median φ of the cells lying fully
    in the drum with φ above 0.3. In each column the surface is the height,
    from the top down, where φ first rises through φ_b / 2 (linear
    interpolation between layer centres); a column whose crossing cell touches
    the wall gets NaN (toe and shoulder).
    """
    n_col = max(1, math.ceil(2.0 * drum_radius / column_width))
    n_lay = max(1, math.ceil(2.0 * drum_radius / layer_height))
    xe = np.linspace(-drum_radius, drum_radius, n_col + 1)
    ze = np.linspace(-drum_radius, drum_radius, n_lay + 1)
    col = np.clip(np.searchsorted(xe, x, side="right") - 1, 0, n_col - 1)
    vol = np.zeros((n_col, n_lay))
    lay_lo = np.clip(np.searchsorted(ze, z - radius, side="right") - 1, 0, n_lay - 1)
    lay_hi = np.clip(np.searchsorted(ze, z + radius, side="right") - 1, 0, n_lay - 1)
    for offset in range(int(np.max(lay_hi - lay_lo, initial=0)) + 1):
        lay = lay_lo + offset
        ok = lay <= lay_hi
        if not np.any(ok):
            continue
        li = lay[ok]
        v = sphere_slab_volume(z[ok], radius[ok], ze[li], ze[li + 1])
        np.add.at(vol, (col[ok], li), v)
    X0, Z0 = np.meshgrid(xe[:-1], ze[:-1], indexing="ij")
    X1, Z1 = np.meshgrid(xe[1:], ze[1:], indexing="ij")
    inside = _disc_area_fraction(
        X0.ravel(), X1.ravel(), Z0.ravel(), Z1.ravel(), drum_radius
    )
    inside = inside.reshape(n_col, n_lay)
    cell = (xe[1] - xe[0]) * (ze[1] - ze[0]) * depth
    with np.errstate(divide="ignore", invalid="ignore"):
        phi = np.where(inside > 0.05, vol / (inside * cell), 0.0)
    core = phi[(inside > 0.999) & (phi > 0.3)]
    phi_b = float(np.median(core)) if core.size else float(np.max(phi, initial=0.0))
    half = 0.5 * phi_b
    zc = 0.5 * (ze[:-1] + ze[1:])
    xc = 0.5 * (xe[:-1] + xe[1:])
    surf = np.full(n_col, np.nan)
    if phi_b <= 0.0:
        return FreeSurface(xc, surf, phi_b)
    for c in range(n_col):
        above = np.nonzero(phi[c] >= half)[0]
        if above.size == 0:
            continue
        k = int(above[-1])
        if k + 1 >= n_lay or inside[c, k + 1] < 0.999 or inside[c, k] < 0.999:
            continue  # the surface meets the wall here
        f0, f1 = phi[c, k], phi[c, k + 1]
        surf[c] = zc[k] + (f0 - half) / (f0 - f1) * (zc[k + 1] - zc[k])
    return FreeSurface(xc, surf, phi_b)


@dataclass(frozen=True)
class SurfaceFit:
    """Straight-line fit ``z = intercept + slope x`` of the central chord."""

    angle_deg: float
    slope: float
    intercept: float
    r_squared: float
    n_points: int


def fit_angle_of_repose(
    surface: FreeSurface,
    central_fraction: float = 0.6,
    drum_radius: float | None = None,
) -> SurfaceFit:
    """Fit a line to the middle ``central_fraction`` of the surface chord.

    Without ``drum_radius`` the chord is the x-range of the columns that have
    a surface. With it, the chord is where a first line fitted to all those
    columns meets the drum circle (centred at the origin), and the fit is
    repeated twice over the central part of that chord: the window then does
    not jump with the columns that happen to be valid in a frame. The outer
    ``(1 - central_fraction) / 2`` at each end (toe and shoulder) is left out;
    the angle of repose is ``atan(|slope|)``.
    """
    if not 0.0 < central_fraction <= 1.0:
        raise ConfigError(
            f"`central_fraction` must be in (0, 1]; got {central_fraction!r}"
        )
    ok = np.isfinite(surface.z)
    x_all = surface.x[ok]
    z_all = surface.z[ok]
    if x_all.size < 3:
        return SurfaceFit(math.nan, math.nan, math.nan, math.nan, int(x_all.size))
    lo, hi = float(x_all.min()), float(x_all.max())
    sel = np.ones(x_all.size, dtype=bool)
    passes = 1
    if drum_radius is not None:
        slope, intercept = np.polyfit(x_all, z_all, 1)
        passes = 2
    for _ in range(passes):
        if drum_radius is not None:
            a2 = 1.0 + slope * slope
            b2 = 2.0 * intercept * slope
            c2 = intercept * intercept - drum_radius * drum_radius
            disc = b2 * b2 - 4.0 * a2 * c2
            if disc <= 0.0:
                break
            lo = (-b2 - math.sqrt(disc)) / (2.0 * a2)
            hi = (-b2 + math.sqrt(disc)) / (2.0 * a2)
        cut = 0.5 * (1.0 - central_fraction) * (hi - lo)
        sel = (x_all >= lo + cut - 1e-12) & (x_all <= hi - cut + 1e-12)
        if np.count_nonzero(sel) < 3:
            return SurfaceFit(
                math.nan, math.nan, math.nan, math.nan, int(np.count_nonzero(sel))
            )
        slope, intercept = np.polyfit(x_all[sel], z_all[sel], 1)
    x, z = x_all[sel], z_all[sel]
    slope, intercept = np.polyfit(x, z, 1)
    resid = z - (intercept + slope * x)
    ss = float(np.sum((z - z.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / ss if ss > 0 else 1.0
    return SurfaceFit(
        math.degrees(math.atan(abs(slope))),
        float(slope),
        float(intercept),
        r2,
        int(x.size),
    )


def froude_number(rpm: float, drum_radius: float, g: float = G) -> float:
    """Fr = ω² R / g of a drum turning at ``rpm``."""
    omega = rpm * 2.0 * math.pi / 60.0
    return omega * omega * drum_radius / g


def flow_regime(froude: float) -> str:
    """Transverse flow regime of a rotating drum from its Froude number.

    Boundaries after Mellmann (Powder Technol. 118, 2001): slumping below 1e-4,
    rolling to 3e-3, cascading to 0.1, cataracting to 1, centrifuging above.
    (The real boundaries also depend on fill and friction: a guide, not a test.)
    """
    if froude < 1e-4:
        return "slumping"
    if froude < 3e-3:
        return "rolling"
    if froude < 0.1:
        return "cascading"
    if froude < 1.0:
        return "cataracting"
    return "centrifuging"


def linear_trend(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of y(t) and its standard error (NaN if undefined)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    ok = np.isfinite(y)
    t, y = t[ok], y[ok]
    if t.size < 3:
        return math.nan, math.nan
    tm = t - t.mean()
    sxx = float(np.sum(tm * tm))
    if sxx == 0.0:
        return math.nan, math.nan
    slope = float(np.sum(tm * (y - y.mean())) / sxx)
    resid = y - y.mean() - slope * tm
    se = math.sqrt(float(np.sum(resid**2)) / (t.size - 2) / sxx)
    return slope, se


def radial_packing_profile(
    r_xy: np.ndarray,
    z: np.ndarray,
    radius: np.ndarray,
    cyl_radius: float,
    z0: float,
    z1: float,
    n_shells: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Solid fraction in coaxial shells of a cylinder between heights z0 and z1.

    Each sphere's volume between z0 and z1 is put in the shell of its centre.
    Returns the shell mid-radii [m] and the solid fractions.
    """
    edges = np.linspace(0.0, cyl_radius, n_shells + 1)
    v = sphere_slab_volume(z, radius, z0, z1)
    shell = np.clip(np.searchsorted(edges, r_xy, side="right") - 1, 0, n_shells - 1)
    vol = np.bincount(shell, weights=v, minlength=n_shells)
    shell_vol = np.pi * (edges[1:] ** 2 - edges[:-1] ** 2) * (z1 - z0)
    return 0.5 * (edges[1:] + edges[:-1]), vol / shell_vol


def shell_speed_ratio(
    x: np.ndarray,
    z: np.ndarray,
    vx: np.ndarray,
    vz: np.ndarray,
    radius: np.ndarray,
    drum_radius: float,
    omega: float,
) -> float:
    """How fast the powder touching a drum's shell moves with it: the median, over
    the particles in contact with the shell, of their speed along the shell's
    motion over the shell's speed ``omega * drum_radius`` [-].

    Coordinates [m] and velocities [m/s] are across the axis (``x``) and upwards
    (``z``), the drum's centre at the origin, ``omega`` [rad/s] its angular
    speed about the third axis (positive carrying a point at +x downwards). A
    charge that rides with the shell gives about 1; a charge slipping on it, much
    less. NaN when no particle touches the shell.
    """
    r = np.hypot(x, z)
    touching = r > drum_radius - 1.05 * radius
    if not np.any(touching) or omega == 0.0:
        return math.nan
    # the shell's direction of motion at (x, z) for a rotation about +y: (z, -x)/r
    along = (vx[touching] * z[touching] - vz[touching] * x[touching]) / r[touching]
    return float(np.median(along) / (omega * drum_radius))
