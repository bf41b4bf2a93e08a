"""Seeded particle insertion: random non-overlapping placement and a poured fill."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from ._validate import finite, in_range, interval, positive, unit3, vector3
from .errors import ConfigError


@dataclass(frozen=True, slots=True)
class BoxRegion:
    """Axis-aligned box [lo, hi] [m]."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def __post_init__(self) -> None:
        lo = vector3("region.lo", self.lo)
        hi = vector3("region.hi", self.hi)
        if not all(a < b for a, b in zip(lo, hi, strict=True)):
            raise ConfigError(
                f"`region` needs lo < hi componentwise; got {lo} and {hi}"
            )
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @property
    def volume(self) -> float:
        return float(np.prod(np.subtract(self.hi, self.lo)))


@dataclass(frozen=True, slots=True)
class CylinderRegion:
    """Circular cylinder: axis through ``point`` along ``axis``, ``radius`` and axial
    extent ``z_range`` relative to ``point`` [m]."""

    point: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    z_range: tuple[float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", vector3("region.point", self.point))
        object.__setattr__(self, "axis", unit3("region.axis", self.axis))
        object.__setattr__(self, "radius", positive("region.radius", self.radius))
        object.__setattr__(self, "z_range", interval("region.z_range", self.z_range))

    @property
    def volume(self) -> float:
        return math.pi * self.radius**2 * (self.z_range[1] - self.z_range[0])


Region = BoxRegion | CylinderRegion


def _region_arrays(region: Region) -> tuple[int, np.ndarray]:
    if isinstance(region, BoxRegion):
        return 0, np.array([*region.lo, *region.hi, 0.0, 0.0, 0.0, 0.0, 0.0])
    if isinstance(region, CylinderRegion):
        return 1, np.array(
            [*region.point, *region.axis, region.radius, *region.z_range]
        )
    raise ConfigError(f"`region` must be a BoxRegion or CylinderRegion; got {region!r}")


@njit
def _insert(kind, geom, radius, order, periodic_axis, period_lo, period_len, seeds,
            max_attempts, pos, placed, n_fixed):  # fmt: skip
    """Place spheres one by one (out: pos, placed); return the number placed.

    Spheres ``0 .. n_fixed - 1`` are obstacles already at ``pos``; ``order``
    lists the others in placement order.
    """
    n = radius.shape[0]
    r_max = radius.max()
    # bounding box of the region
    lo = np.empty(3)
    hi = np.empty(3)
    if kind == 0:
        for d in range(3):
            lo[d] = geom[d]
            hi[d] = geom[3 + d]
    else:
        for d in range(3):
            ext = geom[6] + max(abs(geom[7]), abs(geom[8])) * abs(geom[3 + d])
            lo[d] = geom[d] - ext - geom[6]
            hi[d] = geom[d] + ext + geom[6]
    # one grid for all sizes, cell = 2 r_min-ish, search range from the radii
    r_min = radius.min()
    cs = max(2.0 * r_min, (hi[0] - lo[0] + hi[1] - lo[1] + hi[2] - lo[2]) / 600.0)
    nc = np.empty(3, dtype=np.int64)
    for d in range(3):
        nc[d] = max(1, int((hi[d] - lo[d]) / cs) + 1)
    if periodic_axis >= 0:
        nc[periodic_axis] = max(1, int(period_len / cs))
    head = -np.ones(nc[0] * nc[1] * nc[2], dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    big = np.empty(n, dtype=np.int64)  # particles much larger than a cell
    n_big = 0
    count = 0
    for i in range(n_fixed):
        placed[i] = True
        count += 1
        if radius[i] > 2.0 * cs:
            big[n_big] = i
            n_big += 1
        else:
            c = np.empty(3, dtype=np.int64)
            for d in range(3):
                c[d] = min(max(int((pos[i, d] - lo[d]) / cs), 0), nc[d] - 1)
                if d == periodic_axis:
                    c[d] = int((pos[i, d] - period_lo) / cs) % nc[d]
            cell = (c[0] * nc[1] + c[1]) * nc[2] + c[2]
            nxt[i] = head[cell]
            head[cell] = i
    np.random.seed(seeds)
    for q in range(order.shape[0]):
        i = order[q]
        r = radius[i]
        ok = False
        for _ in range(max_attempts):
            if kind == 0:
                p0 = np.empty(3)
                good = True
                for d in range(3):
                    if d == periodic_axis:
                        p0[d] = period_lo + np.random.random() * period_len
                    else:
                        a = lo[d] + r
                        b = hi[d] - r
                        if a > b:
                            good = False
                        p0[d] = a + np.random.random() * (b - a)
                if not good:
                    break
                x, y, z = p0[0], p0[1], p0[2]
            else:
                rc = geom[6] - r
                zl = geom[7] + r
                zh = geom[8] - r
                if rc < 0.0 or zl > zh:
                    break
                ax, ay, az = geom[3], geom[4], geom[5]
                hx, hy, hz = (1.0, 0.0, 0.0) if abs(ax) < 0.9 else (0.0, 1.0, 0.0)
                dot = hx * ax + hy * ay + hz * az
                e1x, e1y, e1z = hx - dot * ax, hy - dot * ay, hz - dot * az
                nrm = math.sqrt(e1x * e1x + e1y * e1y + e1z * e1z)
                e1x, e1y, e1z = e1x / nrm, e1y / nrm, e1z / nrm
                e2x = ay * e1z - az * e1y
                e2y = az * e1x - ax * e1z
                e2z = ax * e1y - ay * e1x
                rr = rc * math.sqrt(np.random.random())
                th = 2.0 * math.pi * np.random.random()
                h = zl + (zh - zl) * np.random.random()
                c1 = rr * math.cos(th)
                c2 = rr * math.sin(th)
                x = geom[0] + h * ax + c1 * e1x + c2 * e2x
                y = geom[1] + h * ay + c1 * e1y + c2 * e2y
                z = geom[2] + h * az + c1 * e1z + c2 * e2z
            p = (x, y, z)
            clash = False
            # big particles: direct check
            for b in range(n_big):
                j = big[b]
                dx = x - pos[j, 0]
                dy = y - pos[j, 1]
                dz = z - pos[j, 2]
                if periodic_axis == 0:
                    dx -= period_len * math.floor(dx / period_len + 0.5)
                elif periodic_axis == 1:
                    dy -= period_len * math.floor(dy / period_len + 0.5)
                elif periodic_axis == 2:
                    dz -= period_len * math.floor(dz / period_len + 0.5)
                s = r + radius[j]
                if dx * dx + dy * dy + dz * dz < s * s:
                    clash = True
                    break
            if not clash:
                reach = math.ceil((r + min(r_max, 2.0 * cs)) / cs)
                cc = np.empty(3, dtype=np.int64)
                for d in range(3):
                    cc[d] = min(max(int((p[d] - lo[d]) / cs), 0), nc[d] - 1)
                    if d == periodic_axis:
                        cc[d] = int((p[d] - period_lo) / cs) % nc[d]
                for ox in range(-reach, reach + 1):
                    if clash:
                        break
                    gx = cc[0] + ox
                    if periodic_axis == 0:
                        gx %= nc[0]
                    elif gx < 0 or gx >= nc[0]:
                        continue
                    for oy in range(-reach, reach + 1):
                        if clash:
                            break
                        gy = cc[1] + oy
                        if periodic_axis == 1:
                            gy %= nc[1]
                        elif gy < 0 or gy >= nc[1]:
                            continue
                        for oz in range(-reach, reach + 1):
                            gz = cc[2] + oz
                            if periodic_axis == 2:
                                gz %= nc[2]
                            elif gz < 0 or gz >= nc[2]:
                                continue
                            j = head[(gx * nc[1] + gy) * nc[2] + gz]
                            while j >= 0:
                                dx = x - pos[j, 0]
                                dy = y - pos[j, 1]
                                dz = z - pos[j, 2]
                                if periodic_axis == 0:
                                    dx -= period_len * math.floor(dx / period_len + 0.5)
                                elif periodic_axis == 1:
                                    dy -= period_len * math.floor(dy / period_len + 0.5)
                                elif periodic_axis == 2:
                                    dz -= period_len * math.floor(dz / period_len + 0.5)
                                s = r + radius[j]
                                if dx * dx + dy * dy + dz * dz < s * s:
                                    clash = True
                                    break
                                j = nxt[j]
                            if clash:
                                break
            if not clash:
                pos[i, 0] = x
                pos[i, 1] = y
                pos[i, 2] = z
                placed[i] = True
                count += 1
                if r > 2.0 * cs:
                    big[n_big] = i
                    n_big += 1
                else:
                    c = np.empty(3, dtype=np.int64)
                    for d in range(3):
                        c[d] = min(max(int((p[d] - lo[d]) / cs), 0), nc[d] - 1)
                        if d == periodic_axis:
                            c[d] = int((p[d] - period_lo) / cs) % nc[d]
                    cell = (c[0] * nc[1] + c[1]) * nc[2] + c[2]
                    nxt[i] = head[cell]
                    head[cell] = i
                ok = True
                break
        if not ok:
            return count
    return count


def insert_random(
    region: Region,
    radius: np.ndarray,
    *,
    rng: int | np.random.Generator = 0,
    max_attempts: int = 10_000,
    periodic_axis: int = -1,
    period: tuple[float, float] | None = None,
    obstacles: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Place spheres at random, without overlaps, fully inside ``region``.

    Larger spheres are placed first. ``obstacles = (positions, radii)`` are
    spheres already in place (e.g. milling balls) that the new ones must not
    overlap. Along ``periodic_axis`` the region is
    replaced by the periodic interval ``period = (lo, hi)`` and overlaps are
    checked with the minimum image.

    Parameters
    ----------
    region : BoxRegion or CylinderRegion
    radius : ndarray, shape (N,), [m]
    rng : int or numpy Generator
        Seed (the same seed gives the same positions).
    max_attempts : int
        Trials per sphere before giving up.

    Returns
    -------
    ndarray, shape (N, 3), [m]

    Raises
    ------
    ConfigError
        If not all spheres fit; the message says how many did.
    """
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    if radius.ndim != 1 or radius.size == 0 or not np.all(radius > 0):
        raise ConfigError(
            "`radius` must be a non-empty 1-D array of values in (0, inf)"
        )
    kind, geom = _region_arrays(region)
    seed = (
        int(rng.integers(0, 2**31 - 1))
        if isinstance(rng, np.random.Generator)
        else int(rng) % (2**31 - 1)
    )
    if not np.all(np.isfinite(radius)):
        raise ConfigError("`radius` must be finite")
    plo, plen = 0.0, 1.0
    if isinstance(periodic_axis, bool) or periodic_axis not in (-1, 0, 1, 2):
        raise ConfigError(
            f"`periodic_axis` must be -1 (none), 0, 1 or 2; got {periodic_axis!r}"
        )
    if periodic_axis >= 0:
        if period is None:
            raise ConfigError("`period` (lo, hi) is required with `periodic_axis`")
        lo_hi = np.asarray(period, dtype=float).reshape(-1)
        if lo_hi.size != 2 or not np.all(np.isfinite(lo_hi)) or not lo_hi[0] < lo_hi[1]:
            raise ConfigError(
                f"`period` must be finite (lo, hi) with lo < hi; got {period!r}"
            )
        plo, plen = float(lo_hi[0]), float(lo_hi[1] - lo_hi[0])
    n_new = radius.size
    obs_pos = np.zeros((0, 3))
    obs_r = np.zeros(0)
    if obstacles is not None:
        obs_pos = np.ascontiguousarray(obstacles[0], dtype=np.float64).reshape(-1, 3)
        obs_r = np.ascontiguousarray(obstacles[1], dtype=np.float64).reshape(-1)
        if (
            obs_r.shape[0] != obs_pos.shape[0]
            or not np.all(obs_r > 0)
            or not np.all(np.isfinite(obs_r))
            or not np.all(np.isfinite(obs_pos))
        ):
            raise ConfigError(
                "`obstacles` must be (positions (F, 3), radii (F,) > 0), all finite"
            )
    n_fixed = obs_r.size
    order = n_fixed + np.argsort(-radius, kind="stable")
    all_r = np.concatenate([obs_r, radius])
    pos = np.zeros((all_r.size, 3))
    pos[:n_fixed] = obs_pos
    placed = np.zeros(all_r.size, dtype=np.bool_)
    count = _insert(kind, geom, all_r, order, periodic_axis, plo, plen, seed,
                    int(max_attempts), pos, placed, n_fixed) - n_fixed  # fmt: skip
    pos = pos[n_fixed:]
    if count < n_new:
        vol = float(np.sum(4.0 / 3.0 * np.pi * radius**3))
        raise ConfigError(
            f"could place only {count} of {radius.size} spheres in the region "
            f"(solid fraction asked: {vol / region.volume:.2f}); enlarge the region "
            "or insert fewer particles (random insertion jams above about 0.3)"
        )
    return pos


def poured_fill(
    base: Region,
    radius: np.ndarray,
    *,
    axis: int = 2,
    solid_fraction: float = 0.25,
    drop_speed: float = 0.0,
    rng: int | np.random.Generator = 0,
    periodic_axis: int = -1,
    period: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A rained fill: particles spread through a column above ``base`` that falls.

    The column keeps ``base``'s cross-section and extends along ``+axis`` until it
    holds the particles at ``solid_fraction``; each particle starts with velocity
    ``-drop_speed`` along ``axis``. Run the simulation with gravity to let the
    charge settle.

    Returns
    -------
    (position, velocity) : ndarrays, shape (N, 3)
    """
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    phi = in_range("solid_fraction", solid_fraction, 0.0, 0.4, lo_open=True)
    if isinstance(axis, bool) or axis not in (0, 1, 2):
        raise ConfigError(f"`axis` must be 0, 1 or 2; got {axis!r}")
    drop_speed = finite("drop_speed", drop_speed)
    vol = float(np.sum(4.0 / 3.0 * np.pi * radius**3)) / phi
    if isinstance(base, BoxRegion):
        lo = list(base.lo)
        hi = list(base.hi)
        area = base.volume / (hi[axis] - lo[axis])
        hi[axis] = lo[axis] + max(vol / area, hi[axis] - lo[axis])
        column: Region = BoxRegion(tuple(lo), tuple(hi))
    elif isinstance(base, CylinderRegion):
        if abs(base.axis[axis]) < 0.999:
            raise ConfigError(
                "a poured cylinder region must have its axis along `axis`"
            )
        area = math.pi * base.radius**2
        z0, z1 = base.z_range
        column = CylinderRegion(
            base.point, base.axis, base.radius, (z0, z0 + max(vol / area, z1 - z0))
        )
    else:
        raise ConfigError(f"`base` must be a BoxRegion or CylinderRegion; got {base!r}")
    pos = insert_random(
        column, radius, rng=rng, periodic_axis=periodic_axis, period=period
    )
    vel = np.zeros_like(pos)
    vel[:, axis] = -abs(float(drop_speed))
    return pos, vel
