"""The Python driver: configuration, validation, buffers, chunked runs, energy report."""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ._validate import array_field, finite, in_range, positive, show, vector3
from .contact import SPIN_COLS, CohesionModel, RollingModel
from .drag import Gas, relaxation_time
from .errors import (
    ConfigError,
    DangerousStepWarning,
    NeighborOverflowError,
    SimulationDivergedError,
    Status,
)
from .forces import (
    LIVE,
    stored_energy,
    wall_candidates,
)
from .impacts import ImpactStats, impact_class_table, impact_stats_buffer, read_impacts
from .integrate import close_chunk, compute_forces, open_chunk, rebuild, run_chunk
from .materials import P_K_COH, Interaction, Material, pair_table
from .neighbors import assign_levels
from .pair_block import (
    block_buffers,
    near_history_width,
)
from .timestep import TimestepPolicy, TimestepReport, check_timestep, timestep_report
from .walls import (
    FRAME_SLOTS,
    Cylinder,
    Motion,
    Plane,
    geometry_is_static,
    pack_walls,
    wall_distance,
    wall_frames,
)
from .walls import wall_velocity as wall_point_velocity


@dataclass(frozen=True, slots=True)
class ContactModel:
    """Which sub-models the Hertz–Mindlin contact uses.

    Parameters
    ----------
    rolling : {"none", "cdt", "epsd"}
        Rolling resistance: constant directional torque or elastic–plastic
        spring–dashpot.
    tangential_damping : bool
        Mindlin tangential dashpot while sticking (EDEM and LIGGGHTS default: on).

    SJKR cohesion is active for every pair with a cohesion energy density > 0.
    """

    rolling: str = "cdt"
    tangential_damping: bool = True

    def __post_init__(self) -> None:
        if self.rolling not in ("none", "cdt", "epsd"):
            raise ConfigError(
                f"`model.rolling` must be one of 'none', 'cdt', 'epsd'; got {self.rolling!r}"
            )

    @property
    def rolling_code(self) -> int:
        return int(
            {
                "none": RollingModel.NONE,
                "cdt": RollingModel.CDT,
                "epsd": RollingModel.EPSD,
            }[self.rolling]
        )


@dataclass(frozen=True, slots=True)
class Periodic:
    """A periodic boundary along one Cartesian axis ``axis`` (0, 1, 2) on [lo, hi) [m]."""

    axis: int
    lo: float
    hi: float

    def __post_init__(self) -> None:
        if self.axis not in (0, 1, 2):
            raise ConfigError(f"`periodic.axis` must be 0, 1 or 2; got {self.axis!r}")
        lo = finite("periodic.lo", self.lo)
        hi = finite("periodic.hi", self.hi)
        if not lo < hi:
            raise ConfigError(
                f"`periodic` needs finite lo < hi; got lo={self.lo!r}, hi={self.hi!r}"
            )

    @property
    def length(self) -> float:
        return float(self.hi) - float(self.lo)


@dataclass(frozen=True, slots=True)
class Shake:
    """Sinusoidal frame acceleration ``amplitude · sin(2π f t)`` [m/s²] added to gravity.

    Shaking a rigid box ``x_box = A sin(ωt)`` is the same, in the box frame, as
    an extra uniform acceleration ``A ω² sin(ωt)`` on every particle, with the
    walls at rest: give ``amplitude = A ω²`` (the phase is measured from t = 0).
    """

    amplitude: tuple[float, float, float]
    frequency: float

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "amplitude", vector3("shake.amplitude", self.amplitude)
        )
        positive("shake.frequency", self.frequency)


@dataclass(frozen=True)
class Particles:
    """Initial particle state.

    Parameters
    ----------
    position : array, shape (N, 3), [m]
    radius : array, shape (N,), [m]
    material : str or sequence of str
        One material name for all particles, or one per particle.
    velocity, angular_velocity : array, shape (N, 3), optional [m/s], [rad/s]
    """

    position: np.ndarray
    radius: np.ndarray
    material: str | Sequence[str]
    velocity: np.ndarray | None = None
    angular_velocity: np.ndarray | None = None

    def __post_init__(self) -> None:
        pos = array_field("particles.position", self.position, (None, 3))
        n = pos.shape[0]
        if n == 0:
            raise ConfigError("`particles.position` must hold at least one particle")
        rad = array_field("particles.radius", self.radius, (n,))
        bad = np.nonzero(rad <= 0.0)[0]
        if bad.size:
            raise ConfigError(
                f"`particles.radius[{bad[0]}]` must be in (0, inf); got {rad[bad[0]]!r}"
            )
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "radius", rad)
        for name in ("velocity", "angular_velocity"):
            v = getattr(self, name)
            object.__setattr__(
                self,
                name,
                np.zeros((n, 3))
                if v is None
                else array_field(f"particles.{name}", v, (n, 3)),
            )
        if not isinstance(self.material, str):
            if not isinstance(self.material, Sequence) or not all(
                isinstance(m, str) for m in self.material
            ):
                raise ConfigError(
                    "`particles.material` must be a material name or a list of "
                    f"names; got {show(self.material)}"
                )
            mats = tuple(self.material)
            if len(mats) != n:
                raise ConfigError(
                    f"`particles.material` must name one material or {n}; got {len(mats)}"
                )
            object.__setattr__(self, "material", mats)

    @property
    def n(self) -> int:
        return int(self.position.shape[0])


@dataclass(frozen=True)
class EnergyReport:
    """Energy bookkeeping since the start of the simulation [J].

    The balance ``kinetic + stored - (kinetic0 + stored0) = wall_work + body_work
    - dissipated`` closes up to the time-integration error, reported as
    ``residual`` (and ``relative_residual`` relative to the largest term).
    """

    kinetic_translational: float
    kinetic_rotational: float
    stored_elastic: float
    stored_cohesive: float
    wall_work: dict[str, float]
    body_work: float
    dissipation: dict[str, float]
    initial_total: float
    tracked: bool = True

    @property
    def kinetic(self) -> float:
        return self.kinetic_translational + self.kinetic_rotational

    @property
    def total(self) -> float:
        """Kinetic plus stored energy [J]."""
        return self.kinetic + self.stored_elastic + self.stored_cohesive

    @property
    def dissipated(self) -> float:
        return float(sum(self.dissipation.values()))

    @property
    def residual(self) -> float:
        """Unbooked energy [J]; NaN when the run did not book dissipation."""
        if not self.tracked:
            return math.nan
        inflow = sum(self.wall_work.values()) + self.body_work
        return self.total - self.initial_total - inflow + self.dissipated

    @property
    def relative_residual(self) -> float:
        scale = max(
            abs(self.total),
            abs(self.initial_total),
            self.dissipated,
            abs(self.body_work),
            sum(abs(v) for v in self.wall_work.values()),
            1e-300,
        )
        return self.residual / scale

    def as_dict(self) -> dict:
        return {
            "kinetic_translational": self.kinetic_translational,
            "kinetic_rotational": self.kinetic_rotational,
            "stored_elastic": self.stored_elastic,
            "stored_cohesive": self.stored_cohesive,
            "wall_work": dict(self.wall_work),
            "body_work": self.body_work,
            "dissipation": dict(self.dissipation),
            "residual": self.residual,
            "relative_residual": self.relative_residual,
        }


#: the near list's reach as a fraction of the Verlet skin (see forces.near_pairs);
#: with the energy books on, each near list copies full history rows, so it is
#: made to last longer
NEAR_SKIN_FRACTION = 0.0625
NEAR_SKIN_FRACTION_BOOKS = 0.25
HIST_COLS = 12  # contact history columns (see contact.hertz_mindlin; 11: contact live)
#: history columns of states saved before the spins' work was booked after the
#: step (they also held the relative angular acceleration, in 11-13)
_HIST_COLS_BEFORE_SPIN_BOOKS = 15


def _current_history(hist: np.ndarray, key: str) -> np.ndarray:
    """A saved contact history ``state[key]`` in the current column layout."""
    hist = np.asarray(hist, dtype=float)
    width = hist.shape[1] if hist.ndim == 2 else None
    if width == _HIST_COLS_BEFORE_SPIN_BOOKS:
        return np.concatenate([hist[:, :LIVE], hist[:, -1:]], axis=1)
    if width != HIST_COLS:
        raise ConfigError(
            f"`state['{key}']` must have {HIST_COLS} columns (or "
            f"{_HIST_COLS_BEFORE_SPIN_BOOKS} from older versions); got shape {hist.shape}"
        )
    return hist


N_DISS = 7  # energy books: the five dissipation channels, body work, drag

ProgressFn = Callable[["Simulation"], bool | None]


@dataclass
class _Buffers:
    pair_i: np.ndarray
    pair_j: np.ndarray
    hist: np.ndarray
    pair_i2: np.ndarray
    pair_j2: np.ndarray
    hist2: np.ndarray
    near: np.ndarray
    near_hist: np.ndarray
    near2: np.ndarray  # spare near list and history rows, swapped in by run_chunk
    near_hist2: np.ndarray
    counts: np.ndarray = field(default_factory=lambda: np.zeros(7, dtype=np.int64))


#: the entries of a saved state (see ``Simulation.save_state``)
_STATE_KEYS = ("pos", "vel", "omega", "force", "torque", "pos_build", "pair_i",
               "pair_j", "hist", "wall_hist", "diss", "wall_work", "step",
               "initial_energy", "ids")  # fmt: skip


class Simulation:
    """A DEM simulation of spheres with Hertz–Mindlin contacts.

    Parameters
    ----------
    particles : Particles
    materials : sequence of Material
        Particle and wall materials.
    interactions : mapping (name, name) -> Interaction
        Contact parameters of every material pair that can meet.
    walls : sequence of Plane or Cylinder
    model : ContactModel
    gravity : 3-vector [m/s²]
    dt : float or "auto"
        Time step [s]; checked against the Rayleigh and Hertz limits.
    impact_speed : float
        Expected relative impact speed [m/s] for the Hertz contact-time limit.
    skin : float, optional
        Verlet skin [m]; default 0.2 × the smallest diameter. The pair list
        reaches this far beyond contact; the force loop visits the shorter
        near list of pairs within a sixteenth of it (both rebuilt as needed).
    periodic : Periodic, optional
    shake : Shake, optional
    gas : Gas, optional
        A still gas (at rest in the lab frame) whose Schiller–Naumann drag acts
        on every particle; its work is booked as the ``drag`` dissipation
        channel. None (default): no gas, and no drag pass in the step.
    domain : (lo, hi) 3-vectors, optional
        A particle leaving this box stops the run; by default the box of the
        initial particles and walls enlarged by its size (at least 0.5 m).
    overlap_limit : float
        Largest accepted overlap as a fraction of the smaller radius.
    timestep_policy : TimestepPolicy
    hierarchical_grid : bool
        One neighbour grid per size level (default) or a single grid sized for
        the largest particle (for comparison).
    sort_every : int, optional
        Reorder the particle rows by neighbour cell every this many steps, for
        memory locality (0: never). Default: every 2000 steps when N >= 4096,
        never for smaller systems. Rows then no longer follow the input order:
        ``ids[r]`` is the input index of row ``r``, and :meth:`in_input_order`
        returns an array in the input order.
    track_energy : bool
        Book the dissipation channels every step (default). Without it the
        run is faster; ``energy()`` then reports kinetic, stored and wall or
        body work, with the dissipation channels at zero.
    impact_classes : mapping (material, material) -> label, optional
        Book the start of every contact between these materials (a wall's
        material for wall contacts) under the label: see :meth:`impacts`.
    """

    def __init__(
        self,
        particles: Particles,
        materials: Sequence[Material],
        interactions: Mapping[tuple[str, str], Interaction],
        walls: Sequence[Plane | Cylinder] = (),
        *,
        model: ContactModel | None = None,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        dt: float | str = "auto",
        impact_speed: float = 1.0,
        skin: float | None = None,
        periodic: Periodic | None = None,
        shake: Shake | None = None,
        gas: Gas | None = None,
        domain: tuple[Sequence[float], Sequence[float]] | None = None,
        overlap_limit: float = 0.5,
        timestep_policy: TimestepPolicy | None = None,
        hierarchical_grid: bool = True,
        sort_every: int | None = None,
        track_energy: bool = True,
        impact_classes: Mapping[tuple[str, str], str] | None = None,
    ) -> None:
        if not isinstance(particles, Particles):
            raise ConfigError(
                f"`particles` must be a Particles; got {type(particles).__name__}"
            )
        for name, value, kind in (
            ("model", model, ContactModel), ("periodic", periodic, Periodic),
            ("shake", shake, Shake), ("timestep_policy", timestep_policy, TimestepPolicy),
        ):  # fmt: skip
            if value is not None and not isinstance(value, kind):
                raise ConfigError(
                    f"`{name}` must be a {kind.__name__} or None; got {type(value).__name__}"
                )
        if isinstance(materials, str | bytes) or not all(
            isinstance(m, Material) for m in materials
        ):
            raise ConfigError("`materials` must be a sequence of Material")
        if not isinstance(interactions, Mapping):
            raise ConfigError(
                "`interactions` must map (material, material) name pairs to Interaction"
            )
        self.model = model or ContactModel()
        self.table = pair_table(materials, interactions)
        self.policy = timestep_policy or TimestepPolicy()
        n = particles.n
        self.n = n
        if isinstance(particles.material, str):
            mat_id = np.full(n, self.table.index(particles.material), dtype=np.int32)
        else:
            names = {m: self.table.index(m) for m in set(particles.material)}
            mat_id = np.array([names[m] for m in particles.material], dtype=np.int32)
        self.mat_id = mat_id
        self.walls = tuple(walls)
        self._walls = pack_walls(self.walls, self.table.index)
        used = sorted({int(m) for m in np.unique(mat_id)})
        for k in used:
            if math.isinf(self.table.materials[k].young_modulus):
                raise ConfigError(
                    f"particle material {self.table.materials[k].name!r} has "
                    "`young_modulus` = inf; only wall materials may be rigid"
                )
        for a in used:
            for b in used:
                self.table.require(a, b, "particle–particle contacts")
            for w, wm in zip(self.walls, self._walls.material, strict=True):
                self.table.require(a, int(wm), f"wall {w.name!r}")

        self.radius = particles.radius.copy()
        self.pos = particles.position.copy()
        self.vel = particles.velocity.copy()
        self.omega = particles.angular_velocity.copy()
        rho = np.array([self.table.materials[k].density for k in mat_id])
        self.mass = rho * 4.0 / 3.0 * np.pi * self.radius**3
        self.inv_mass = 1.0 / self.mass
        self.inv_inertia = 1.0 / (0.4 * self.mass * self.radius**2)

        self.gravity = np.asarray(vector3("gravity", gravity))
        self.shake = shake
        self._shake_acc = np.asarray(shake.amplitude) if shake else np.zeros(3)
        self._shake_omega = 2.0 * math.pi * shake.frequency if shake else 0.0
        if gas is not None and not isinstance(gas, Gas):
            raise ConfigError(f"`gas` must be a Gas or None; got {gas!r}")
        self.gas = gas
        self._gas_density = 0.0 if gas is None else gas.density
        self._gas_viscosity = 1.0 if gas is None else gas.viscosity
        self.periodic = periodic
        self.hierarchical_grid = bool(hierarchical_grid)
        self.track_energy = bool(track_energy)
        self._flags = int(self.model.tangential_damping) | (
            2 if self.track_energy else 0
        )
        if sort_every is None:
            sort_every = 2000 if n >= 4096 else 0
        if not isinstance(sort_every, int | np.integer) or sort_every < 0:
            raise ConfigError(
                f"`sort_every` must be an integer >= 0; got {sort_every!r}"
            )
        self.sort_every = int(sort_every)
        self._steps_since_sort = 0
        self.ids = np.arange(n)
        self.overlap_limit = in_range(
            "overlap_limit", overlap_limit, 0.0, 1.0, lo_open=True
        )
        self.skin = (
            0.4 * float(self.radius.min()) if skin is None else positive("skin", skin)
        )
        #: gap [m] below which a listed pair enters the near list that the
        #: force loop visits (rebuilt when a particle has moved half of it)
        self.near_skin = self.skin * (
            NEAR_SKIN_FRACTION_BOOKS if self.track_energy else NEAR_SKIN_FRACTION
        )
        if periodic is not None:
            cut = 2.0 * float(self.radius.max()) + self.skin
            if periodic.length < 2.0 * cut:
                raise ConfigError(
                    f"`periodic` length {periodic.length:g} m must be at least "
                    f"{2 * cut:g} m (twice the largest diameter plus skin)"
                )

        # time step
        radii = {}
        for k in used:
            r = self.radius[mat_id == k]
            radii[k] = (float(r.min()), float(r.max()))
        self.timestep: TimestepReport = timestep_report(
            self.table,
            radii,
            {int(m) for m in self._walls.material},
            impact_speed,
            self.policy,
        )
        # the explicit drag update needs dt well below the relaxation time m/k
        tau_drag, drag_of = self._drag_time(radii, impact_speed)
        if isinstance(dt, str):
            if dt != "auto":
                raise ConfigError(
                    f"`dt` must be a number of seconds or 'auto'; got {dt!r}"
                )
            self.dt = min(self.timestep.auto, 0.25 * tau_drag)
        else:
            self.dt = positive("dt", dt)
            check_timestep(self.dt, self.timestep, self.policy)
            if self.dt > 0.5 * tau_drag:
                raise ConfigError(
                    f"time step {self.dt:.3g} s exceeds half the gas-drag relaxation "
                    f"time {tau_drag:.3g} s of the {drag_of} particles (`gas.viscosity` "
                    f"{self.gas.viscosity:g} Pa·s); use `dt` <= {0.5 * tau_drag:.3g} s "
                    "or dt='auto'"
                )

        self._pp = np.ascontiguousarray(self.table.values)
        self._cohesion = int(
            CohesionModel.SJKR
            if np.any(self._pp[..., P_K_COH] > 0)
            else CohesionModel.NONE
        )
        self._rolling = self.model.rolling_code
        self._impact_class, self.impact_labels = impact_class_table(
            impact_classes, self.table.index, len(self.table.materials)
        )
        self._impact_stats = impact_stats_buffer(len(self.impact_labels))
        if self.track_energy or np.any(self._impact_class >= 0):
            self._flags |= 4  # the full-step velocity estimates are read

        self.time = 0.0
        self.step = 0
        self._frame = np.zeros((len(self.walls), FRAME_SLOTS))
        self._check_wall_overlaps()
        self._setup_domain(domain)
        self._setup_neighbors()
        # normal damping, tangential damping, sliding, rolling, spring release,
        # body work, drag
        self.diss = np.zeros(N_DISS)
        self.wall_work = np.zeros(len(self.walls))
        self._initial_forces()
        self.initial_energy = self.energy().total

    # ------------------------------------------------------------------ setup
    def _drag_time(self, radii: Mapping[int, tuple[float, float]], speed: float):
        """Shortest gas-drag relaxation time m/k [s] (smallest particle of each
        material at the expected impact speed) and its material; inf without gas."""
        best, name = math.inf, ""
        if self.gas is not None:
            for k, (r_min, _) in radii.items():
                mat = self.table.materials[k]
                tau = relaxation_time(self.gas, r_min, mat.density, speed)
                if tau < best:
                    best, name = tau, f"{2 * r_min:.3g} m {mat.name!r}"
        return best, name

    def _inside_another_cylinder(self, i: int, w: int) -> bool:
        """Whether particle ``i`` lies wholly inside a cylinder other than wall ``w``
        (in a mill with two bowls, each bowl's balls lie behind the other's walls)."""
        for c, wall in enumerate(self.walls):
            if c == w or not isinstance(wall, Cylinder):
                continue
            geom = self._walls.geom[c]
            rel = self.pos[i] - self._frame[c, 0:3]
            h = float(np.dot(rel, self._frame[c, 3:6]))
            rho = float(np.linalg.norm(rel - h * self._frame[c, 3:6]))
            if geom[7] <= h <= geom[8] and rho <= geom[6] - self.radius[i]:
                return True
        return False

    def _check_wall_overlaps(self) -> None:
        wall_frames(0.0, self._walls.geom, self._walls.motion, self._frame)
        for w, wall in enumerate(self.walls):
            bounded = isinstance(wall, Cylinder) or math.isfinite(wall.radius)
            for i in range(self.n):
                d, _, _, _, inside = wall_distance(
                    self._walls.kind, self._walls.geom, self._frame, w, *self.pos[i]
                )
                if inside and -self.radius[i] < d < self.radius[i]:
                    raise ConfigError(
                        f"particle {i} (radius {self.radius[i]:g} m at {self.pos[i].tolist()}) "
                        f"overlaps wall {wall.name!r} at start by {self.radius[i] - d:.3g} m; "
                        "move it inside the walls"
                    )
                if (
                    inside
                    and d <= -self.radius[i]
                    and not (bounded and self._inside_another_cylinder(i, w))
                ):
                    raise ConfigError(
                        f"particle {i} (radius {self.radius[i]:g} m at {self.pos[i].tolist()}) "
                        f"starts behind wall {wall.name!r}, which it would never touch; "
                        "move it inside the walls"
                    )

    def _setup_domain(self, domain) -> None:
        if domain is None:
            pts = [self.pos.min(axis=0), self.pos.max(axis=0)]
            for w in self.walls:
                p = np.asarray(w.point)
                extent = w.radius if math.isfinite(w.radius) else 0.0
                pts += [p - extent, p + extent]
                if isinstance(w, Cylinder) or w.motion.orbit_omega != (0.0, 0.0, 0.0):
                    c = np.asarray(w.motion.orbit_center)
                    reach = np.linalg.norm(p - c) + extent
                    pts += [c - reach, c + reach]
            lo = np.min(pts, axis=0)
            hi = np.max(pts, axis=0)
            pad = max(float(np.max(hi - lo)), 0.5) + 4.0 * float(self.radius.max())
            lo = lo - pad
            hi = hi + pad
        else:
            if not isinstance(domain, Sequence | np.ndarray) or len(domain) != 2:
                raise ConfigError(
                    f"`domain` must be two corners (lo, hi); got {show(domain)}"
                )
            lo = np.asarray(vector3("domain[0]", domain[0]))
            hi = np.asarray(vector3("domain[1]", domain[1]))
            if not np.all(lo < hi):
                raise ConfigError(
                    f"`domain` must satisfy lo < hi componentwise; got {domain!r}"
                )
            outside = np.nonzero(np.any((self.pos < lo) | (self.pos > hi), axis=1))[0]
            if outside.size:
                raise ConfigError(f"particle {outside[0]} starts outside `domain`")
        if self.periodic is not None:
            lo[self.periodic.axis] = -math.inf
            hi[self.periodic.axis] = math.inf
        self.domain_lo = lo.astype(np.float64)
        self.domain_hi = hi.astype(np.float64)

    def _setup_neighbors(self) -> None:
        self.level, self.level_cell = assign_levels(
            self.radius, self.skin, hierarchical=self.hierarchical_grid
        )
        self._meta = np.zeros((len(self.level_cell), 10))
        self._cell_of = np.zeros(self.n, dtype=np.int64)
        self._cell_sorted = np.zeros(self.n, dtype=np.int64)
        self._cell_start = np.zeros(max(8 * self.n, 4096) + 1, dtype=np.int64)
        self._pos_build = self.pos.copy()
        self._pos_near = self.pos.copy()
        self._block = block_buffers()
        cap = max(64, 8 * self.n)
        self._buf = self._alloc_pairs(cap)
        n_wall = len(self.walls)
        self.wall_hist = np.zeros((self.n * max(n_wall, 1), HIST_COLS))
        self._cand_i = np.zeros(self.n * max(n_wall, 1), dtype=np.int32)
        self._cand_w = np.zeros(self.n * max(n_wall, 1), dtype=np.int32)
        self._cand_hist = np.zeros_like(self.wall_hist)
        self._rebuild()

    def _alloc_pairs(self, cap: int) -> _Buffers:
        width = near_history_width(self._rolling, self.track_energy)
        return _Buffers(
            pair_i=np.zeros(cap, dtype=np.int32),
            pair_j=np.zeros(cap, dtype=np.int32),
            hist=np.zeros((cap, HIST_COLS)),
            pair_i2=np.zeros(cap, dtype=np.int32),
            pair_j2=np.zeros(cap, dtype=np.int32),
            hist2=np.zeros((cap, HIST_COLS)),
            near=np.zeros((cap, 3), dtype=np.int32),
            near_hist=np.zeros((cap, width)),
            near2=np.zeros((cap, 3), dtype=np.int32),
            near_hist2=np.zeros((cap, width)),
        )

    def _grow_pairs(self, needed: int) -> None:
        cap = int(needed * 1.5) + 64
        if cap > 200 * self.n + 10_000:
            raise NeighborOverflowError(
                f"the pair list would need {needed} pairs for {self.n} particles; "
                "the skin or the particle packing is unreasonable"
            )
        old = self._buf
        new = self._alloc_pairs(cap)
        n_old = int(old.counts[0])
        new.pair_i[:n_old] = old.pair_i[:n_old]
        new.pair_j[:n_old] = old.pair_j[:n_old]
        new.hist[:n_old] = old.hist[:n_old]
        new.counts[:] = old.counts
        self._buf = new

    def _periodic_args(self) -> tuple[int, float, float]:
        if self.periodic is None:
            return -1, 0.0, 1.0
        return self.periodic.axis, float(self.periodic.lo), self.periodic.length

    def _rebuild(self) -> None:
        ax, plo, plen = self._periodic_args()
        while True:
            b = self._buf
            n_new = rebuild(
                self.pos, self.radius, self.level, self.level_cell, self.skin, ax, plo, plen,
                self._meta, self._cell_of, self._cell_start, self._cell_sorted,
                self._pos_build, b.pair_i, b.pair_j, int(b.counts[0]), b.hist,
                b.pair_i2, b.pair_j2, b.hist2,
            )  # fmt: skip
            if n_new <= b.pair_i2.shape[0]:
                b.counts[0] = n_new
                b.counts[1] += 1
                b.counts[3] = wall_candidates(
                    self.pos, self.radius, self.skin, self._walls.kind, self._walls.geom,
                    self._frame, self._walls.static, self.wall_hist, self._cand_i, self._cand_w,
                )  # fmt: skip
                return
            self._grow_pairs(n_new)

    def _initial_forces(self) -> None:
        ax, _, plen = self._periodic_args()
        b = self._buf
        self.force = np.zeros((self.n, 3))
        self.torque = np.zeros((self.n, 3))
        self._vel_est = self.vel.copy()
        self._spin_books = np.zeros((self.n, SPIN_COLS))  # zero between steps
        scratch_diss = np.zeros(N_DISS)
        scratch_work = np.zeros(len(self.walls))
        hist = b.hist.copy()
        wall_hist = self.wall_hist.copy()
        n_walls = self._walls.kind.shape[0]
        open_chunk(
            self.pos, self.radius, b.pair_i, b.pair_j, b.counts, hist, self.near_skin,
            ax, plen, b.near, self._pos_near, b.near_hist, self._cand_i, self._cand_w,
            n_walls, wall_hist, self._cand_hist,
        )  # fmt: skip
        n_near, n_cand = int(b.counts[5]), int(b.counts[3])
        status, bad = compute_forces(
            self.time, 0.0, self.pos, self.vel, self.omega, self.vel, self._spin_books,
            self.radius, self.mass,
            self.inv_mass, self.inv_inertia, self.mat_id, self.gravity, self._shake_acc, self._shake_omega,
            self._gas_density, self._gas_viscosity, b.near, n_near, b.near_hist,
            *self._block, self._walls.kind,
            self._walls.geom, self._walls.motion, self._frame, self._walls.material,
            self._walls.static, self._cand_i, self._cand_w, n_cand, self._cand_hist,
            wall_hist, self._pp,
            self._rolling, self._cohesion, self._flags, ax, plen,
            self.overlap_limit, self.force, self.torque, scratch_diss, scratch_work,
            self._impact_class, impact_stats_buffer(len(self.impact_labels)),
        )  # fmt: skip
        if status:
            self._raise_diverged(status, 0, bad)
        close_chunk(
            b.counts, b.near, b.near_hist, hist, self._cand_i, self._cand_w, n_walls,
            self._cand_hist, wall_hist,
        )  # fmt: skip
        # contacts present at the start are not impacts
        b.hist[:, LIVE] = hist[:, LIVE]
        self.wall_hist[:, LIVE] = wall_hist[:, LIVE]

    # ------------------------------------------------------------------ state
    def save_state(self) -> dict[str, np.ndarray]:
        """The dynamic state (positions, velocities, contact history, energy books)."""
        n = self.n_pairs
        b = self._buf
        return {
            "pos": self.pos.copy(), "vel": self.vel.copy(), "omega": self.omega.copy(),
            "force": self.force.copy(), "torque": self.torque.copy(),
            "pos_build": self._pos_build.copy(), "pair_i": b.pair_i[:n].copy(),
            "pair_j": b.pair_j[:n].copy(), "hist": b.hist[:n].copy(),
            "wall_hist": self.wall_hist.copy(), "diss": self.diss.copy(),
            "wall_work": self.wall_work.copy(), "step": np.array(self.step),
            "initial_energy": np.array(self.initial_energy), "ids": self.ids.copy(),
        }  # fmt: skip

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore a state saved by :meth:`save_state` of an identical set-up."""
        missing = [k for k in _STATE_KEYS if k not in state]
        if missing:
            raise ConfigError(f"`state` lacks {', '.join(missing)}")
        for name in ("pos", "vel", "omega", "force", "torque"):
            value = np.asarray(state[name], dtype=float)
            if value.shape != (self.n, 3) or not np.all(np.isfinite(value)):
                raise ConfigError(
                    f"`state[{name!r}]` must be finite with shape ({self.n}, 3)"
                )
        ids = np.asarray(state["ids"])
        if ids.shape != self.ids.shape or not np.array_equal(
            np.sort(ids), np.arange(self.n)
        ):
            raise ConfigError("`state` belongs to a different set of particles")
        # bring the rows into the saved order: row r holds input particle ids[r]
        where = np.empty(self.n, dtype=np.int64)
        where[self.ids] = np.arange(self.n)
        self._permute_particles(where[ids])
        for name in ("pos", "vel", "omega", "force", "torque"):
            getattr(self, name)[:] = state[name]
        self._pos_build[:] = state["pos_build"]
        self.wall_hist[:] = _current_history(state["wall_hist"], "wall_hist")
        diss = np.asarray(state["diss"])  # states saved before the drag channel have 6
        self.diss[:] = 0.0
        self.diss[: diss.shape[0]] = diss
        self.wall_work[:] = state["wall_work"]
        n = len(state["pair_i"])
        if n > self._buf.pair_i.shape[0]:
            self._grow_pairs(n)
        b = self._buf
        b.pair_i[:n] = state["pair_i"]
        b.pair_j[:n] = state["pair_j"]
        b.hist[:n] = _current_history(state["hist"], "hist")
        b.counts[0] = n
        self.step = int(state["step"])
        self.time = self.step * self.dt
        self.initial_energy = float(state["initial_energy"])
        b.counts[3] = wall_candidates(
            self.pos, self.radius, self.skin, self._walls.kind, self._walls.geom,
            self.wall_frame(), self._walls.static, self.wall_hist, self._cand_i,
            self._cand_w,
        )  # fmt: skip

    def shake_with(self, shake: Shake | None) -> None:
        """Start (or stop, with None) a sinusoidal frame shake (phase from t = 0)."""
        if shake is not None and not isinstance(shake, Shake):
            raise ConfigError(f"`shake` must be a Shake or None; got {shake!r}")
        self.shake = shake
        self._shake_acc = np.asarray(shake.amplitude) if shake else np.zeros(3)
        self._shake_omega = 2.0 * math.pi * shake.frequency if shake else 0.0

    def set_wall_motion(self, name: str, motion: Motion) -> None:
        """Give wall ``name`` a new motion from now on (e.g. start a drum after settling).

        Only for walls whose surface stays in place under both motions (a drum
        turning about its axis, an end cap about its normal), so that contacts
        and neighbour candidates stay valid. The motion's phase is measured
        from t = 0, which such walls do not see.
        """
        if not isinstance(motion, Motion):
            raise ConfigError(f"`motion` must be a Motion; got {motion!r}")
        names = list(self._walls.names)
        if name not in names:
            raise ConfigError(f"unknown wall {name!r}; walls are {names}")
        k = names.index(name)
        moved = dataclasses.replace(self.walls[k], motion=motion)
        if not (self._walls.static[k] and geometry_is_static(moved)):
            raise ConfigError(
                f"wall {name!r} would change place under the new motion; only walls "
                "turning about their own axis can change motion during a run"
            )
        self.walls = (*self.walls[:k], moved, *self.walls[k + 1 :])
        self._walls.motion[k] = motion.pack()
        wall_frames(self.time, self._walls.geom, self._walls.motion, self._frame)

    def _permute_particles(self, perm: np.ndarray) -> None:
        """Reorder the rows: new row ``r`` is old row ``perm[r]``; history follows."""
        n = self.n
        inv = np.empty(n, dtype=np.int64)
        inv[perm] = np.arange(n)
        for name in (
            "pos", "vel", "omega", "force", "torque", "radius", "mass", "inv_mass",
            "inv_inertia", "mat_id", "level", "ids", "_pos_build", "_vel_est",
        ):  # fmt: skip
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[perm]))
        n_w = max(len(self.walls), 1)
        self.wall_hist = np.ascontiguousarray(
            self.wall_hist.reshape(n, n_w, -1)[perm].reshape(n * n_w, -1)
        )
        b = self._buf
        p = self.n_pairs
        pi = inv[b.pair_i[:p]]
        pj = inv[b.pair_j[:p]]
        # canonical order: finer level first, else the lower index
        swap = (self.level[pi] == self.level[pj]) & (pi > pj)
        first = np.where(swap, pj, pi)
        second = np.where(swap, pi, pj)
        hist = b.hist[:p].copy()
        hist[swap, :6] *= -1.0  # spring displacement and torque are those of `first`
        hist[swap, 8:11] *= -1.0  # so is the relative acceleration
        order = np.lexsort((second, first))
        b.pair_i[:p] = first[order]
        b.pair_j[:p] = second[order]
        b.hist[:p] = hist[order]
        self._rebuild()
        self._steps_since_sort = 0

    def _sort_particles(self) -> None:
        """Reorder rows by their neighbour cell (memory locality)."""
        self._permute_particles(np.argsort(self._cell_of, kind="stable"))

    def memory_bytes(self) -> int:
        """Bytes held in the simulation's arrays (state, neighbour and history buffers)."""
        arrays = [v for v in vars(self).values() if isinstance(v, np.ndarray)]
        arrays += [v for v in vars(self._buf).values() if isinstance(v, np.ndarray)]
        return int(sum(a.nbytes for a in arrays))

    def in_input_order(self, values: np.ndarray) -> np.ndarray:
        """Return per-row ``values`` rearranged into the input particle order."""
        out = np.empty_like(values)
        out[self.ids] = values
        return out

    # ------------------------------------------------------------------ running
    def run(
        self,
        duration: float | None = None,
        *,
        steps: int | None = None,
        progress: ProgressFn | None = None,
        chunk_seconds: float = 1.0,
    ) -> None:
        """Advance by ``duration`` [s] or by ``steps`` steps.

        ``progress(sim)`` is called after every chunk (about ``chunk_seconds`` of
        wall time); returning True stops the run early.
        """
        if (duration is None) == (steps is None):
            raise ConfigError("give exactly one of `duration` [s] or `steps`")
        if steps is None:
            steps = math.ceil(positive("duration", duration) / self.dt - 1e-9)
        elif (
            not isinstance(steps, int | np.integer)
            or isinstance(steps, bool)
            or steps < 0
        ):
            raise ConfigError(f"`steps` must be a non-negative integer; got {steps!r}")
        dangerous0 = self.dangerous_steps
        remaining = int(steps)
        chunk = 64
        resume = False
        ax, plo, plen = self._periodic_args()
        while remaining > 0:
            if (
                not resume
                and self.sort_every
                and self._steps_since_sort >= self.sort_every
            ):
                self._sort_particles()
            n_now = min(chunk, remaining)
            if self.sort_every:
                n_now = min(n_now, max(1, self.sort_every - self._steps_since_sort))
            b = self._buf
            t_wall = time.perf_counter()
            n_walls = self._walls.kind.shape[0]
            open_chunk(
                self.pos, self.radius, b.pair_i, b.pair_j, b.counts, b.hist,
                self.near_skin, ax, plen, b.near, self._pos_near, b.near_hist,
                self._cand_i, self._cand_w, n_walls, self.wall_hist, self._cand_hist,
            )  # fmt: skip
            status, done, bad = run_chunk(
                n_now, self.step, self.dt, resume,
                self.pos, self.vel, self.omega, self._vel_est, self._spin_books,
                self.force, self.torque, self.radius,
                self.mass, self.inv_mass, self.inv_inertia, self.mat_id,
                self.gravity, self._shake_acc, self._shake_omega, self._gas_density,
                self._gas_viscosity, self.domain_lo, self.domain_hi,
                self.level, self.level_cell, self.skin, ax, plo, plen,
                self._meta, self._cell_of, self._cell_start, self._cell_sorted, self._pos_build,
                b.near, self._pos_near, self.near_skin, b.near_hist, b.near2, b.near_hist2,
                b.pair_i, b.pair_j, b.counts, b.hist, b.pair_i2, b.pair_j2, b.hist2,
                *self._block,
                self._walls.kind, self._walls.geom, self._walls.motion, self._frame,
                self._walls.material, self._walls.static, self._cand_i, self._cand_w,
                self._cand_hist, self.wall_hist, self._pp, self._rolling,
                self._cohesion, self._flags, self.overlap_limit,
                self.diss, self.wall_work, self._impact_class, self._impact_stats,
            )  # fmt: skip
            close_chunk(
                b.counts, b.near, b.near_hist, b.hist, self._cand_i, self._cand_w,
                n_walls, self._cand_hist, self.wall_hist,
            )  # fmt: skip
            elapsed = time.perf_counter() - t_wall
            self.step += done
            self.time = self.step * self.dt
            remaining -= done
            self._steps_since_sort += done
            resume = False
            if status == Status.PAIR_OVERFLOW:
                self._grow_pairs(int(b.counts[2]))
                resume = True
                continue
            if status:
                self._raise_diverged(status, self.step, bad)
            if elapsed < 0.5 * chunk_seconds:
                chunk = min(chunk * 2, 1 << 22)
            elif elapsed > 2.0 * chunk_seconds and chunk > 1:
                chunk //= 2
            if progress is not None and progress(self):
                break
        if self.dangerous_steps > dangerous0:
            warnings.warn(
                f"{self.dangerous_steps - dangerous0} steps moved a particle more than "
                f"half the skin ({self.skin:.3g} m): contacts may have been missed; "
                "raise `skin` or lower `dt`",
                DangerousStepWarning,
                stacklevel=2,
            )

    def _raise_diverged(self, status: int, step: int, particle: int) -> None:
        st = Status(status)
        detail = {
            "status": st.name,
            "position": self.pos[particle].tolist(),
            "velocity": self.vel[particle].tolist(),
            "angular_velocity": self.omega[particle].tolist(),
            "radius": float(self.radius[particle]),
            "time": step * self.dt,
        }
        if Status.NONFINITE in st:
            what = "its state became non-finite"
        elif Status.PARTICLE_ESCAPED in st:
            what = f"it left the domain {self.domain_lo.tolist()}..{self.domain_hi.tolist()}"
        else:
            what = (
                f"an overlap exceeded {self.overlap_limit:g} × its radius "
                "(tunnelling through a wall or a blow-up)"
            )
        advice = (
            "The run starts that way: check the initial positions (particles that "
            "overlap each other or a wall, or lie outside the domain)."
            if step == 0
            else f"Reduce `dt` (now {self.dt:.3g} s) or check the set-up."
        )
        raise SimulationDivergedError(
            f"simulation diverged at step {step} (t = {step * self.dt:.6g} s): particle "
            f"{particle} {what}; position {detail['position']}, velocity "
            f"{detail['velocity']} m/s. {advice}",
            step=step,
            particle=int(particle),
            detail=detail,
        )

    # ------------------------------------------------------------------ observables
    @property
    def n_pairs(self) -> int:
        return int(self._buf.counts[0])

    @property
    def dangerous_steps(self) -> int:
        """Steps in which a particle moved more than half the skin, so that a
        contact could have been missed; raise ``skin`` or lower ``dt`` if > 0."""
        return int(self._buf.counts[4])

    @property
    def n_rebuilds(self) -> int:
        return int(self._buf.counts[1])

    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """The current Verlet pair list (copies)."""
        n = self.n_pairs
        return self._buf.pair_i[:n].copy(), self._buf.pair_j[:n].copy()

    def contacts(self) -> np.ndarray:
        """Indices ``(i, j)`` of the touching particle pairs, shape (C, 2)."""
        i, j = self.pairs()
        d = self.pos[i] - self.pos[j]
        if self.periodic is not None:
            a, L = self.periodic.axis, self.periodic.length
            d[:, a] -= L * np.floor(d[:, a] / L + 0.5)
        touch = np.einsum("ij,ij->i", d, d) < (self.radius[i] + self.radius[j]) ** 2
        return np.stack([i[touch], j[touch]], axis=1)

    def coordination_number(self) -> float:
        """Mean particle–particle contacts per particle (each contact counted twice)."""
        return 2.0 * len(self.contacts()) / self.n

    def energy(self) -> EnergyReport:
        """The energy bookkeeping since the start (see :class:`EnergyReport`)."""
        ax, _, plen = self._periodic_args()
        b = self._buf
        wall_frames(self.time, self._walls.geom, self._walls.motion, self._frame)
        u_el, u_coh = stored_energy(
            self.pos, self.radius, self.mat_id, b.pair_i, b.pair_j, int(b.counts[0]), b.hist,
            self._walls.kind, self._walls.geom, self._frame, self._walls.material,
            self.wall_hist, self._pp, self._rolling, self._cohesion, ax, plen,
        )  # fmt: skip
        ke_t = 0.5 * float(
            np.sum(self.mass * np.einsum("ij,ij->i", self.vel, self.vel))
        )
        inertia = 0.4 * self.mass * self.radius**2
        ke_r = 0.5 * float(
            np.sum(inertia * np.einsum("ij,ij->i", self.omega, self.omega))
        )
        dissipation = {
            "normal_damping": float(self.diss[0]),
            "tangential_damping": float(self.diss[1]),
            "sliding": float(self.diss[2]),
            "rolling": float(self.diss[3]),
            "spring_release": float(self.diss[4]),
        }
        if self.gas is not None:
            dissipation["drag"] = float(self.diss[6])
        return EnergyReport(
            kinetic_translational=ke_t,
            kinetic_rotational=ke_r,
            stored_elastic=float(u_el),
            stored_cohesive=float(u_coh),
            wall_work={
                name: float(w)
                for name, w in zip(self._walls.names, self.wall_work, strict=True)
            },
            body_work=float(self.diss[5]),
            dissipation=dissipation,
            initial_total=getattr(self, "initial_energy", 0.0),
            tracked=self.track_energy,
        )

    def impacts(self) -> dict[str, ImpactStats]:
        """Contacts started since the start or the last :meth:`reset_impacts`,
        per impact class (see ``impact_classes``)."""
        return read_impacts(self._impact_stats, self.impact_labels)

    def reset_impacts(self) -> None:
        """Zero the impact statistics."""
        self._impact_stats[:] = 0.0

    def wall_velocity(
        self, wall: int, points: np.ndarray, t: float | None = None
    ) -> np.ndarray:
        """Velocity [m/s] of wall ``wall`` at world ``points`` (shape (K, 3)) at time ``t``."""
        n_walls = len(self.walls)
        if isinstance(wall, bool) or not isinstance(wall, int | np.integer):
            raise ConfigError(f"`wall` must be a wall index; got {show(wall)}")
        if n_walls == 0:
            raise ConfigError(f"`wall` {wall}: this simulation has no walls")
        if not 0 <= wall < n_walls:
            raise ConfigError(f"`wall` must be in [0, {n_walls - 1}]; got {wall}")
        t = self.time if t is None else finite("t", t)
        frame = np.zeros_like(self._frame)
        wall_frames(t, self._walls.geom, self._walls.motion, frame)
        pts = array_field("points", np.atleast_2d(points), (None, 3))
        return np.array([wall_point_velocity(frame, wall, *p) for p in pts])

    def wall_frame(self, t: float | None = None) -> np.ndarray:
        """World-frame wall geometry at time ``t`` (see ``walls.FRAME_SLOTS``)."""
        t = self.time if t is None else float(t)
        frame = np.zeros_like(self._frame)
        wall_frames(t, self._walls.geom, self._walls.motion, frame)
        return frame
