"""Materials, per-pair interaction parameters and the mixed pair table.

The mixing rules are those of EDEM and LIGGGHTS (see the README, *Contact model*):

* ``1/E* = (1-ν_i²)/E_i + (1-ν_j²)/E_j``
* ``1/G* = 2(2-ν_i)(1+ν_i)/E_i + 2(2-ν_j)(1+ν_j)/E_j``
* ``β = ln e / sqrt(ln² e + π²)`` and the damping prefactor ``-2 sqrt(5/6) β``.

A wall material may have ``young_modulus=math.inf``: a rigid wall, so that
``E* = E_i/(1-ν_i²)`` as in the Chung & Ooi rigid-plane benchmarks.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from ._validate import in_range, non_negative, positive
from .errors import ConfigError

# Slots of the last axis of the pair table (see ``PairTable.values``).
P_E_EFF = 0  # effective Young's modulus E* [Pa]
P_G_EFF = 1  # effective shear modulus G* [Pa]
P_DAMP = 2  # -2 sqrt(5/6) beta  [-], >= 0
P_MU_S = 3  # sliding friction coefficient [-]
P_MU_R = 4  # rolling friction coefficient [-]
P_K_COH = 5  # SJKR cohesion energy density [J/m^3]
P_ETA_R = 6  # EPSD rolling viscous damping ratio [-]
P_T_RATIO = 7  # sqrt(S_t / S_n) = sqrt(4 G* / E*)  [-]
N_PAIR_SLOTS = 8


@dataclass(frozen=True, slots=True)
class Material:
    """Bulk properties of a particle or wall material (SI units).

    Parameters
    ----------
    name : str
        Unique name used in the interaction table.
    young_modulus : float
        Young's modulus E [Pa]; ``math.inf`` marks a rigid wall material.
    poisson_ratio : float
        Poisson's ratio ν, in (-1, 0.5).
    density : float
        Solid density ρ [kg/m³] (irrelevant for walls but validated alike).
    """

    name: str
    young_modulus: float
    poisson_ratio: float
    density: float = 1000.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(
                f"`material.name` must be a non-empty string; got {self.name!r}"
            )
        p = f"material[{self.name}]"
        object.__setattr__(
            self,
            "young_modulus",
            positive(f"{p}.young_modulus", self.young_modulus, allow_inf=True),
        )
        object.__setattr__(
            self,
            "poisson_ratio",
            in_range(
                f"{p}.poisson_ratio",
                self.poisson_ratio,
                -1.0,
                0.5,
                lo_open=True,
                hi_open=True,
            ),
        )
        object.__setattr__(self, "density", positive(f"{p}.density", self.density))

    @property
    def shear_modulus(self) -> float:
        """Shear modulus G = E / (2 (1 + ν)) [Pa]."""
        return self.young_modulus / (2.0 * (1.0 + self.poisson_ratio))


@dataclass(frozen=True, slots=True)
class Interaction:
    """Contact parameters of one pair of materials.

    Parameters
    ----------
    restitution : float
        Normal coefficient of restitution e, in (0, 1].
    sliding_friction : float
        Coulomb coefficient μ_s >= 0.
    rolling_friction : float
        Rolling friction coefficient μ_r >= 0 (dimensionless, torque = μ_r F_n R*).
    cohesion_energy_density : float
        SJKR cohesion energy density k [J/m³] >= 0 (force = k × contact area).
    rolling_damping : float
        EPSD rolling viscous damping ratio η_r >= 0 (only used by the EPSD model).
    """

    restitution: float
    sliding_friction: float
    rolling_friction: float = 0.0
    cohesion_energy_density: float = 0.0
    rolling_damping: float = 0.3

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "restitution",
            in_range("restitution", self.restitution, 0.0, 1.0, lo_open=True),
        )
        for name in (
            "sliding_friction",
            "rolling_friction",
            "cohesion_energy_density",
            "rolling_damping",
        ):
            object.__setattr__(self, name, non_negative(name, getattr(self, name)))


def damping_prefactor(restitution: float) -> float:
    """Return ``-2 sqrt(5/6) β`` with ``β = ln e / sqrt(ln² e + π²)`` (>= 0)."""
    ln_e = math.log(restitution)
    beta = ln_e / math.sqrt(ln_e * ln_e + math.pi * math.pi)
    return -2.0 * math.sqrt(5.0 / 6.0) * beta


def effective_moduli(a: Material, b: Material) -> tuple[float, float]:
    """Return (E*, G*) [Pa] of two materials; a rigid partner adds nothing."""
    inv_e = 0.0
    inv_g = 0.0
    for m in (a, b):
        if math.isinf(m.young_modulus):
            continue
        nu = m.poisson_ratio
        inv_e += (1.0 - nu * nu) / m.young_modulus
        inv_g += 2.0 * (2.0 - nu) * (1.0 + nu) / m.young_modulus
    if inv_e == 0.0:
        raise ConfigError(
            f"materials {a.name!r} and {b.name!r} are both rigid; at least one "
            "partner of every pair needs a finite `young_modulus`"
        )
    return 1.0 / inv_e, 1.0 / inv_g


@dataclass(frozen=True)
class PairTable:
    """Materials and their mixed pair parameters, ready for the kernels.

    Attributes
    ----------
    materials : tuple of Material
        Index ``k`` of a material is its id in ``mat_id`` and ``Wall.material``.
    values : ndarray, shape (M, M, N_PAIR_SLOTS)
        Symmetric table of mixed parameters (slots ``P_*`` of this module).
    """

    materials: tuple[Material, ...]
    values: np.ndarray = field(repr=False)
    defined: np.ndarray = field(repr=False)

    def index(self, name: str) -> int:
        """Return the id of the material called ``name``."""
        for k, m in enumerate(self.materials):
            if m.name == name:
                return k
        names = [m.name for m in self.materials]
        raise ConfigError(f"unknown material {name!r}; defined materials are {names}")

    def require(self, a: int, b: int, what: str) -> None:
        """Raise unless an interaction is defined for material ids ``a`` and ``b``."""
        if not self.defined[a, b]:
            na, nb = self.materials[a].name, self.materials[b].name
            raise ConfigError(
                f"no interaction defined for the pair ({na!r}, {nb!r}) needed by {what}; "
                "add it to `interactions`"
            )


def pair_table(
    materials: Iterable[Material],
    interactions: Mapping[tuple[str, str], Interaction],
) -> PairTable:
    """Mix materials and interactions into a :class:`PairTable`.

    Parameters
    ----------
    materials : iterable of Material
        Every particle and wall material of the simulation (unique names).
    interactions : mapping (name_a, name_b) -> Interaction
        Symmetric: ``(a, b)`` also defines ``(b, a)``. Pairs that never meet
        may be left out; the simulation checks the pairs it needs.
    """
    mats = tuple(materials)
    if not mats:
        raise ConfigError("`materials` must list at least one material")
    names = [m.name for m in mats]
    if len(set(names)) != len(names):
        raise ConfigError(f"material names must be unique; got {names}")
    n = len(mats)
    values = np.zeros((n, n, N_PAIR_SLOTS))
    defined = np.zeros((n, n), dtype=bool)
    index = {name: k for k, name in enumerate(names)}
    for key, inter in interactions.items():
        if not (isinstance(key, tuple) and len(key) == 2):
            raise ConfigError(
                f"interaction keys must be (material, material); got {key!r}"
            )
        for name in key:
            if name not in index:
                raise ConfigError(
                    f"interaction {key!r} names unknown material {name!r}; known: {names}"
                )
        if not isinstance(inter, Interaction):
            raise ConfigError(
                f"interaction {key!r} must be an Interaction; got {inter!r}"
            )
        a, b = index[key[0]], index[key[1]]
        if math.isinf(mats[a].young_modulus) and math.isinf(mats[b].young_modulus):
            continue  # rigid-rigid pairs (wall-wall) never interact
        e_eff, g_eff = effective_moduli(mats[a], mats[b])
        row = np.zeros(N_PAIR_SLOTS)
        row[P_E_EFF] = e_eff
        row[P_G_EFF] = g_eff
        row[P_DAMP] = damping_prefactor(inter.restitution)
        row[P_MU_S] = inter.sliding_friction
        row[P_MU_R] = inter.rolling_friction
        row[P_K_COH] = inter.cohesion_energy_density
        row[P_ETA_R] = inter.rolling_damping
        row[P_T_RATIO] = math.sqrt(4.0 * g_eff / e_eff)
        values[a, b] = row
        values[b, a] = row
        defined[a, b] = defined[b, a] = True
    return PairTable(
        materials=mats, values=np.ascontiguousarray(values), defined=defined
    )
