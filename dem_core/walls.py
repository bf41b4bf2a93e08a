"""Walls: planes (optionally bounded discs) and inner cylinder surfaces, fixed or moving.

A wall is rigid. Its geometry is given in world coordinates at ``t = 0`` and it
moves with a :class:`Motion`: its *body origin* revolves about an orbit axis with
angular velocity ``orbit_omega`` while the body spins with absolute angular
velocity ``spin`` about that origin. This covers a fixed wall, a drum turning
about its axis, and a planetary-mill bowl whose axis revolves about the sun axis
while the bowl spins. The wall velocity at a point ``x`` is::

    v(x) = orbit_omega × (c(t) - orbit_center) + spin × (x - c(t))

where ``c(t)`` is the body origin at time ``t``.

A motion may start gradually: its angular velocities (orbit and spin alike, so
a planetary bowl keeps its ratio to the disk) are scaled by ``s(t)``, which
rises linearly from 0 at ``ramp_start`` to 1 at ``ramp_start + ramp_time``
(0 before the start, 1 after the ramp). The angles turned are the integral of
the scaled speeds, ``θ(t) = |ω| τ(t)`` with ``τ = ∫ s dt`` (``τ = u²/(2 T)``
during the ramp, ``u - T/2`` after it, ``u = t - ramp_start``), so the wall
velocity stays the time derivative of the wall position throughout. The
default (no ramp, start 0) is ``s = 1``, ``τ = t``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from ._jit import njit
from ._validate import finite, interval, non_negative, positive, unit3, vector3
from .errors import ConfigError


class WallKind(IntEnum):
    """Wall geometry codes used by the kernels."""

    PLANE = 0  # half-space boundary; a finite ``radius`` bounds it to a disc
    CYLINDER = 1  # inner surface of a circular cylinder (particles inside)


# Layout of the packed arrays
GEOM_SLOTS = 9  # p (3, relative to body origin), n or axis (3), radius, z_lo, z_hi
MOTION_SLOTS = (
    14  # origin (3), orbit_center (3), orbit_omega (3), spin (3), ramp start, ramp time
)
FRAME_SLOTS = 15  # world p (3), n (3), centre c (3), v_c (3), spin (3)


@dataclass(frozen=True, slots=True)
class Motion:
    """Rigid-body motion of a wall.

    Parameters
    ----------
    origin : 3-vector
        Body origin at ``t = 0`` [m]; the spin axis passes through it.
    spin : 3-vector
        Absolute angular velocity of the wall body [rad/s].
    orbit_center : 3-vector
        A point on the orbit (sun) axis [m].
    orbit_omega : 3-vector
        Angular velocity of the body origin about the orbit axis [rad/s].
    ramp_start : float
        Time [s] at which the motion starts (the wall is at rest before).
    ramp_time : float
        Duration [s] of the linear speed ramp from rest to ``spin`` and
        ``orbit_omega``; 0: an impulsive start.
    """

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    spin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orbit_center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orbit_omega: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ramp_start: float = 0.0
    ramp_time: float = 0.0

    def __post_init__(self) -> None:
        for name in ("origin", "spin", "orbit_center", "orbit_omega"):
            object.__setattr__(
                self, name, vector3(f"motion.{name}", getattr(self, name))
            )
        for name in ("ramp_start", "ramp_time"):
            object.__setattr__(
                self, name, non_negative(f"motion.{name}", getattr(self, name))
            )

    @classmethod
    def rotation(
        cls,
        center,
        axis,
        omega: float,
        *,
        ramp_start: float = 0.0,
        ramp_time: float = 0.0,
    ) -> Motion:
        """Turn about the axis through ``center`` along ``axis`` at ``omega``
        [rad/s], reached from rest over ``ramp_time`` [s] from ``ramp_start`` [s]."""
        a = np.asarray(unit3("motion.axis", axis))
        return cls(
            origin=vector3("motion.center", center),
            spin=tuple(finite("omega", omega) * a),
            ramp_start=ramp_start,
            ramp_time=ramp_time,
        )

    @classmethod
    def planetary(
        cls,
        sun_center,
        sun_axis,
        disk_omega: float,
        orbit_radius: float,
        ratio: float = -2.0,
        phase: float = 0.0,
        *,
        ramp_start: float = 0.0,
        ramp_time: float = 0.0,
    ) -> Motion:
        """A planetary-mill bowl.

        Parameters
        ----------
        sun_center, sun_axis : 3-vectors
            The sun-disk axis; the bowl axis is parallel to it.
        disk_omega : float
            Sun-disk angular speed Ω [rad/s] about ``sun_axis``.
        orbit_radius : float
            Distance of the bowl axis from the sun axis [m] (P7: 0.070).
        ratio : float
            Bowl speed relative to the disk divided by Ω (P7: -2, so the bowl
            turns at -2Ω relative to the disk and -Ω in the lab frame).
        phase : float
            Angular position of the bowl at ``t = 0`` [rad].
        ramp_start, ramp_time : float
            The disk starts from rest at ``ramp_start`` [s] and reaches Ω
            linearly over ``ramp_time`` [s]; the bowl keeps its ratio to the
            disk at every instant.
        """
        o = np.asarray(vector3("motion.sun_center", sun_center))
        k = np.asarray(unit3("motion.sun_axis", sun_axis))
        r = positive("orbit_radius", orbit_radius)
        # an in-plane unit vector perpendicular to the sun axis
        helper = (
            np.array([1.0, 0.0, 0.0]) if abs(k[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        )
        e1 = helper - k * np.dot(helper, k)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(k, e1)
        ph = finite("phase", phase)
        origin = o + r * (math.cos(ph) * e1 + math.sin(ph) * e2)
        om = finite("disk_omega", disk_omega)
        rat = finite("ratio", ratio)
        return cls(
            origin=tuple(origin),
            spin=tuple((1.0 + rat) * om * k),
            orbit_center=tuple(o),
            orbit_omega=tuple(om * k),
            ramp_start=ramp_start,
            ramp_time=ramp_time,
        )

    def pack(self) -> np.ndarray:
        """Return the motion as a ``(MOTION_SLOTS,)`` array."""
        return np.array(
            [
                *self.origin,
                *self.orbit_center,
                *self.orbit_omega,
                *self.spin,
                self.ramp_start,
                self.ramp_time,
            ]
        )


STATIC = Motion()


@dataclass(frozen=True, slots=True)
class Plane:
    """A plane wall; particles live on the side ``normal`` points to.

    Parameters
    ----------
    point : 3-vector
        A point of the plane at ``t = 0`` [m].
    normal : 3-vector
        Direction into the particle side (normalised here).
    material : str
        Name of the wall material.
    radius : float
        ``inf`` for an unbounded plane, else a disc of this radius [m] centred
        at ``point`` (an end cap).
    motion : Motion
        How the wall moves (fixed by default).
    name : str
        Label used in energy reports.
    """

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    material: str
    radius: float = math.inf
    motion: Motion = STATIC
    name: str = "plane"

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", vector3(f"{self.name}.point", self.point))
        object.__setattr__(self, "normal", unit3(f"{self.name}.normal", self.normal))
        object.__setattr__(
            self, "radius", positive(f"{self.name}.radius", self.radius, allow_inf=True)
        )
        if not isinstance(self.motion, Motion):
            raise ConfigError(
                f"`{self.name}.motion` must be a Motion; got {self.motion!r}"
            )

    kind = WallKind.PLANE

    def pack_geometry(self) -> np.ndarray:
        """Return the body-frame geometry as a ``(GEOM_SLOTS,)`` array."""
        p = np.asarray(self.point) - np.asarray(self.motion.origin)
        return np.array([*p, *self.normal, self.radius, -math.inf, math.inf])


@dataclass(frozen=True, slots=True)
class Cylinder:
    """The inner surface of a circular cylinder (particles inside).

    Parameters
    ----------
    point : 3-vector
        A point on the axis at ``t = 0`` [m]; axial coordinates are measured from it.
    axis : 3-vector
        Axis direction (normalised here).
    radius : float
        Inner radius [m].
    material : str
        Name of the wall material.
    z_range : (float, float)
        Axial extent [m] relative to ``point``; ``(-inf, inf)`` for an unbounded
        (e.g. periodic) drum.
    motion : Motion
        How the wall moves.
    name : str
        Label used in energy reports.
    """

    point: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    material: str
    z_range: tuple[float, float] = (-math.inf, math.inf)
    motion: Motion = STATIC
    name: str = "cylinder"

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", vector3(f"{self.name}.point", self.point))
        object.__setattr__(self, "axis", unit3(f"{self.name}.axis", self.axis))
        object.__setattr__(self, "radius", positive(f"{self.name}.radius", self.radius))
        object.__setattr__(
            self,
            "z_range",
            interval(f"{self.name}.z_range", self.z_range, open_ends=True),
        )
        if not isinstance(self.motion, Motion):
            raise ConfigError(
                f"`{self.name}.motion` must be a Motion; got {self.motion!r}"
            )

    kind = WallKind.CYLINDER

    def pack_geometry(self) -> np.ndarray:
        """Return the body-frame geometry as a ``(GEOM_SLOTS,)`` array."""
        p = np.asarray(self.point) - np.asarray(self.motion.origin)
        return np.array([*p, *self.axis, self.radius, self.z_range[0], self.z_range[1]])


Wall = Plane | Cylinder


@dataclass(frozen=True)
class WallArrays:
    """Walls packed for the kernels."""

    kind: np.ndarray  # (W,) int32
    geom: np.ndarray  # (W, GEOM_SLOTS)
    motion: np.ndarray  # (W, MOTION_SLOTS)
    material: np.ndarray  # (W,) int32
    static: np.ndarray  # (W,) bool: geometry unchanged by the motion
    names: tuple[str, ...] = field(default=())


def pack_walls(walls, material_index) -> WallArrays:
    """Pack walls; ``material_index(name)`` maps a material name to its id."""
    walls = tuple(walls)
    for w in walls:
        if not isinstance(w, Plane | Cylinder):
            raise ConfigError(f"walls must be Plane or Cylinder; got {w!r}")
    n = len(walls)
    kind = np.array([int(w.kind) for w in walls], dtype=np.int32)
    geom = np.zeros((n, GEOM_SLOTS))
    motion = np.zeros((n, MOTION_SLOTS))
    mat = np.zeros(n, dtype=np.int32)
    for k, w in enumerate(walls):
        geom[k] = w.pack_geometry()
        motion[k] = w.motion.pack()
        mat[k] = material_index(w.material)
    static = np.array([geometry_is_static(w) for w in walls], dtype=np.bool_)
    names = tuple(w.name for w in walls)
    if len(set(names)) != len(names):
        names = tuple(f"{w.name}{k}" for k, w in enumerate(walls))
    return WallArrays(
        kind=kind, geom=geom, motion=motion, material=mat, static=static, names=names
    )


def geometry_is_static(wall: Plane | Cylinder) -> bool:
    """Whether the wall's surface stays in place while it moves (a drum turning
    about its own axis, an end cap turning about its normal through its centre)."""
    m = wall.motion
    if any(m.orbit_omega):
        return False
    spin = np.asarray(m.spin)
    s = float(np.linalg.norm(spin))
    if s == 0.0:
        return True
    k = spin / s
    p = np.asarray(wall.pack_geometry()[:3])
    axis = np.asarray(wall.normal if isinstance(wall, Plane) else wall.axis)
    parallel = abs(abs(float(np.dot(axis, k))) - 1.0) < 1e-12
    on_axis = float(np.linalg.norm(np.cross(p, k))) < 1e-12 * max(
        1.0, float(np.linalg.norm(p))
    )
    if isinstance(wall, Plane) and not math.isfinite(wall.radius):
        return parallel
    return parallel and on_axis


@njit(inline="always")
def _turn_of(ox, oy, oz, t):
    """The rotation by the angle |ω| t about ω: ``(kx, ky, kz, cos, sin, turns)``
    with k the unit axis; ``turns`` is False for no rotation."""
    w = math.sqrt(ox * ox + oy * oy + oz * oz)
    if w == 0.0 or t == 0.0:
        return 0.0, 0.0, 0.0, 1.0, 0.0, False
    th = w * t
    return ox / w, oy / w, oz / w, math.cos(th), math.sin(th), True


@njit(inline="always")
def _turned(vx, vy, vz, kx, ky, kz, c, s, turns):
    """Vector v rotated by the rotation of :func:`_turn_of` (Rodrigues)."""
    if not turns:
        return vx, vy, vz
    kv = kx * vx + ky * vy + kz * vz
    cx = ky * vz - kz * vy
    cy = kz * vx - kx * vz
    cz = kx * vy - ky * vx
    return (
        vx * c + cx * s + kx * kv * (1.0 - c),
        vy * c + cy * s + ky * kv * (1.0 - c),
        vz * c + cz * s + kz * kv * (1.0 - c),
    )


@njit(inline="always")
def _same_motion(motion, w):
    """Whether wall ``w`` moves exactly as wall ``w - 1`` (the walls of one bowl)."""
    if w == 0:
        return False
    k = 0
    while k < motion.shape[1] and motion[w, k] == motion[w - 1, k]:
        k += 1
    return k == motion.shape[1]


@njit
def motion_clock(t, ramp_start, ramp_time):
    """``(τ, s)`` at time ``t`` [s]: the speed scale ``s`` in [0, 1] of a motion
    ramped from rest at ``ramp_start`` over ``ramp_time`` [s], and its integral
    ``τ = ∫ s dt`` [s] (the time the full-speed motion would need to turn as far)."""
    u = t - ramp_start
    if u < 0.0:
        return 0.0, 0.0
    if u < ramp_time:
        return 0.5 * u * u / ramp_time, u / ramp_time
    return u - 0.5 * ramp_time, 1.0


@njit
def wall_frames(t, geom, motion, frame):
    """Write each wall's world-frame geometry and kinematics at time ``t`` (out: frame)."""
    # the orbit's and the spin's rotation, computed once for consecutive walls
    # that share a motion (the shell, floor and lid of one bowl)
    scale = 0.0
    gx = gy = gz = sx = sy = sz = 0.0
    rx = ry = rz = cx = cy = cz = 0.0
    kx = ky = kz = c = sn = 0.0
    turns = False
    for w in range(geom.shape[0]):
        if not _same_motion(motion, w):
            o0x, o0y, o0z = motion[w, 0], motion[w, 1], motion[w, 2]
            ocx, ocy, ocz = motion[w, 3], motion[w, 4], motion[w, 5]
            tau, scale = motion_clock(t, motion[w, 12], motion[w, 13])
            gx, gy, gz = motion[w, 6], motion[w, 7], motion[w, 8]
            sx, sy, sz = motion[w, 9], motion[w, 10], motion[w, 11]
            ox, oy, oz, oc, os_, oturns = _turn_of(gx, gy, gz, tau)
            rx, ry, rz = _turned(o0x - ocx, o0y - ocy, o0z - ocz, ox, oy, oz, oc, os_,
                                 oturns)  # fmt: skip
            cx, cy, cz = ocx + rx, ocy + ry, ocz + rz
            kx, ky, kz, c, sn, turns = _turn_of(sx, sy, sz, tau)
        px, py, pz = _turned(
            geom[w, 0], geom[w, 1], geom[w, 2], kx, ky, kz, c, sn, turns
        )
        nx, ny, nz = _turned(
            geom[w, 3], geom[w, 4], geom[w, 5], kx, ky, kz, c, sn, turns
        )
        frame[w, 0] = cx + px
        frame[w, 1] = cy + py
        frame[w, 2] = cz + pz
        frame[w, 3] = nx
        frame[w, 4] = ny
        frame[w, 5] = nz
        frame[w, 6] = cx
        frame[w, 7] = cy
        frame[w, 8] = cz
        frame[w, 9] = scale * (gy * rz - gz * ry)
        frame[w, 10] = scale * (gz * rx - gx * rz)
        frame[w, 11] = scale * (gx * ry - gy * rx)
        frame[w, 12] = scale * sx
        frame[w, 13] = scale * sy
        frame[w, 14] = scale * sz


@njit
def wall_velocity(frame, w, x, y, z):
    """Velocity [m/s] of wall ``w`` at the world point (x, y, z)."""
    dx = x - frame[w, 6]
    dy = y - frame[w, 7]
    dz = z - frame[w, 8]
    sx, sy, sz = frame[w, 12], frame[w, 13], frame[w, 14]
    return (
        frame[w, 9] + sy * dz - sz * dy,
        frame[w, 10] + sz * dx - sx * dz,
        frame[w, 11] + sx * dy - sy * dx,
    )


@njit
def wall_distance(kind, geom, frame, w, x, y, z):
    """Distance [m] from a point to wall ``w`` and the unit normal into the particle side.

    Returns ``(d, nx, ny, nz, inside)``; ``inside`` is False where the point lies
    beyond a disc's rim or a cylinder's axial extent (no contact possible).
    """
    px = x - frame[w, 0]
    py = y - frame[w, 1]
    pz = z - frame[w, 2]
    ax, ay, az = frame[w, 3], frame[w, 4], frame[w, 5]
    h = px * ax + py * ay + pz * az
    if kind[w] == 0:
        inside = True
        rad = geom[w, 6]
        if rad < math.inf:
            qx = px - h * ax
            qy = py - h * ay
            qz = pz - h * az
            inside = qx * qx + qy * qy + qz * qz <= rad * rad
        return h, ax, ay, az, inside
    qx = px - h * ax
    qy = py - h * ay
    qz = pz - h * az
    rho = math.sqrt(qx * qx + qy * qy + qz * qz)
    inside = geom[w, 7] <= h <= geom[w, 8]
    if rho > 0.0:
        return geom[w, 6] - rho, -qx / rho, -qy / rho, -qz / rho, inside
    return geom[w, 6], 0.0, 0.0, 0.0, False


def box_walls(lo, hi, material: str, *, lid: bool = True) -> list[Plane]:
    """The six planes (five without ``lid``) bounding the box ``[lo, hi]`` [m],
    normals pointing inwards, named x0, x1, y0, y1, z0 (floor) and z1 (lid)."""
    lo = np.asarray(vector3("lo", lo))
    hi = np.asarray(vector3("hi", hi))
    if not np.all(lo < hi):
        raise ConfigError(
            f"box needs lo < hi componentwise; got {lo.tolist()}, {hi.tolist()}"
        )
    walls = []
    for axis, name in enumerate("xyz"):
        n = np.zeros(3)
        n[axis] = 1.0
        walls.append(Plane(tuple(lo), tuple(n), material, name=f"{name}0"))
        if axis < 2 or lid:
            walls.append(Plane(tuple(hi), tuple(-n), material, name=f"{name}1"))
    return walls
