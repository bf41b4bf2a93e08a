"""The library of candidate missing-physics effects.

A baseline calibration fits Hertz–Mindlin parameters (friction, rolling
friction, density, restitution …) and nothing else. When the recordings still
disagree with the simulation, :mod:`surrogate.discrepancy` asks which of these
effects, each a model with its own parameters φ, explains the mismatch. There
are two sorts:

* **constitutive** effects change the DEM itself (a scenario field); the
  surrogate gains one input φ (``φ = 0`` is the baseline), so they need DEM runs;
* **observation** effects post-process the simulated value (a drive-loss
  offset on mill power, a sensor's filter on a power trace); they need no new
  DEM runs.

Every effect says which experiment kinds it touches, how to set it in a
scenario config, the bounds of its parameters (SI units), and which experiment
separates it from the others.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from scipy.optimize import brentq

#: the names a diagnosis verdict may give
VERDICTS = (
    "none",
    "cohesion",
    "wall_friction",
    "size_distribution",
    "drive_losses",
    "sensor_lag",
    "air_drag",
    "unexplained",
    "indistinguishable",
)

#: the result field each experiment kind observes
OBSERVED_FIELD = {
    "drum_aor": "angle_of_repose_deg",
    "bulk_density": "bulk_density",
    "mill_power": "power_per_bowl_w",
    "mill_power_series": "spinup_power_w",
}


@dataclass(frozen=True)
class EffectParameter:
    """One parameter φ of an effect; ``lower <= 0 <= upper`` and 0 is "absent"."""

    name: str
    unit: str
    lower: float
    upper: float
    reference: float  # a typical magnitude, used for signatures

    def __post_init__(self) -> None:
        if not self.lower <= 0.0 <= self.upper or self.lower == self.upper:
            raise ValueError(f"`{self.name}`: bounds must bracket 0")


@dataclass(frozen=True)
class Effect:
    """A candidate effect: its parameters and how it enters a prediction."""

    name: str
    title: str
    sort: Literal["constitutive", "observation"]
    kinds: tuple[str, ...]
    parameters: tuple[EffectParameter, ...]
    description: str
    separating_experiments: str
    #: constitutive: (scenario dict, experiment kind, φ) -> scenario dict
    apply: Callable[[dict[str, Any], str, Sequence[float]], dict[str, Any]] | None = (
        None
    )
    #: observation: (simulated values, kind, conditions per row, φ) -> observed values
    observe: (
        Callable[[np.ndarray, str, Sequence[Mapping[str, float]], Sequence[float]], np.ndarray]
        | None
    ) = None  # fmt: skip
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def n_params(self) -> int:
        return len(self.parameters)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array([p.lower for p in self.parameters])
        hi = np.array([p.upper for p in self.parameters])
        return lo, hi

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "title": self.title,
            "sort": self.sort,
            "kinds": list(self.kinds),
            "parameters": [
                {"name": p.name, "unit": p.unit, "lower": p.lower, "upper": p.upper}
                for p in self.parameters
            ],
            "description": self.description,
            "separating_experiments": self.separating_experiments,
        }


# --- scenario field helpers -------------------------------------------------

#: the powder–wall interaction fields of each scenario (in a mill, only with a
#: powder; a drum's end walls only where their interaction is declared apart,
#: else they share the drum's)
WALL_INTERACTIONS = {
    "drum_aor": ("particle_drum", "particle_end_wall"),
    "bulk_density": ("particle_wall",),
    "planetary_mill": ("powder.powder_wall",),
}
#: every interaction of the powder (cohesion acts powder–powder and powder–wall)
POWDER_INTERACTIONS = {
    "drum_aor": ("particle_particle", "particle_drum", "particle_end_wall"),
    "bulk_density": ("particle_particle", "particle_wall"),
    "planetary_mill": (
        "powder.powder_powder",
        "powder.powder_ball",
        "powder.powder_wall",
    ),
}
#: where the powder's particle description lives
POWDER_PARTICLE = {
    "drum_aor": "particle",
    "bulk_density": "particle",
    "planetary_mill": "powder.particle",
}


def effective(config: Mapping[str, Any]) -> dict[str, Any]:
    """The full scenario dict (defaults filled in) of a partial one."""
    from dem_core.scenarios import load_config
    from dem_core.scenarios.config import to_dict

    return to_dict(load_config(dict(config)))


def get_path(data: Mapping[str, Any], dotted: str) -> Any:
    cur: Any = data
    for part in dotted.split("."):
        if not isinstance(cur, Mapping) or part not in cur:
            return None
        cur = cur[part]
    return cur


def _set(data: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    from dem_core.scenarios.config import set_path

    return set_path(data, dotted, value)


def _has_powder(full: Mapping[str, Any]) -> bool:
    return full["scenario"] != "planetary_mill" or full.get("powder") is not None


def _apply_cohesion(config: dict[str, Any], kind: str, phi: Sequence[float]) -> dict:
    full = effective(config)
    if not _has_powder(full):
        return config
    out = dict(config)
    for path in POWDER_INTERACTIONS[full["scenario"]]:
        if get_path(full, path) is not None:
            out = _set(out, f"{path}.cohesion_energy_density", float(phi[0]))
    return out


def _apply_wall_friction(config: dict[str, Any], kind: str, phi: Sequence[float]):
    full = effective(config)
    if not _has_powder(full):
        return config
    out = dict(config)
    for path in WALL_INTERACTIONS[full["scenario"]]:
        declared = get_path(full, f"{path}.sliding_friction")
        if declared is None:  # not declared apart: it follows another wall's
            continue
        out = _set(
            out, f"{path}.sliding_friction", max(0.0, float(declared) + float(phi[0]))
        )
    return out


def _apply_size_distribution(config: dict[str, Any], kind: str, phi: Sequence[float]):
    full = effective(config)
    if not _has_powder(full) or float(phi[0]) == 0.0:
        return config
    where = POWDER_PARTICLE[full["scenario"]]
    size = get_path(full, f"{where}.size")
    s = float(phi[0])
    if size["kind"] == "monodisperse":
        new = {**size, "kind": "uniform", "spread": s}
    elif size["kind"] == "uniform":
        new = {**size, "spread": min(math.hypot(float(size["spread"]), s), 0.9)}
    elif size["kind"] == "lognormal":
        # a uniform band of half-width s has a log-spread of about s / sqrt(3)
        new = {
            **size,
            "sigma": min(math.hypot(float(size["sigma"]), s / math.sqrt(3)), 1.0),
        }
    else:
        return config  # a measured table is taken as given
    return _set(dict(config), f"{where}.size", new)


#: lab air at 20 °C
AIR_VISCOSITY = 1.81e-5
#: the speed [m/s] at which :func:`air_drag_scale` compares drag with weight
DRAG_REFERENCE_SPEED = 1.0


def terminal_speed(
    density_gas: float,
    viscosity: float,
    diameter: float,
    density: float,
    gravity: float = 9.81,
) -> float:
    """Speed [m/s] at which a sphere (``diameter`` [m], ``density`` [kg/m³])
    falling under ``gravity`` [m/s²] through a still gas (``density_gas``
    [kg/m³], ``viscosity`` [Pa·s]) feels the engine's drag
    (:func:`dem_core.drag.drag_factor`, Schiller–Naumann) equal to its weight;
    buoyancy left out, as in the engine.

    The drag ``k(v) v`` rises monotonically with ``v`` and is never below
    Stokes' ``3π μ_g d v``, so Stokes' terminal speed bounds the root from
    above; the root is bracketed below it and found by Brent's method.
    """
    from dem_core._validate import in_range
    from dem_core.drag import drag_factor

    density_gas = in_range("density_gas", density_gas, 0.0, 1e3, lo_open=True)
    viscosity = in_range("viscosity", viscosity, 0.0, 1.0, lo_open=True)
    diameter = in_range("diameter", diameter, 0.0, 10.0, lo_open=True)
    density = in_range("density", density, 0.0, 1e6, lo_open=True)
    gravity = in_range("gravity", gravity, 0.0, 1e4, lo_open=True)
    weight = density * math.pi / 6.0 * diameter**3 * gravity

    def excess(v: float) -> float:
        return drag_factor(v, diameter, density_gas, viscosity) * v - weight

    hi = weight / (3.0 * math.pi * viscosity * diameter)  # Stokes
    lo = 1e-3 * hi
    while excess(lo) > 0.0:
        lo *= 1e-3
    return float(brentq(excess, lo, hi, xtol=1e-300, rtol=1e-13))


def air_drag_scale(
    particle: Mapping[str, Any], density: float | None = None
) -> dict[str, float] | None:
    """How much a still gas can matter to a recording's powder.

    ``particle`` is a recording's ``particle`` (``material.density`` [kg/m³],
    ``size``); ``density`` [kg/m³], where given, replaces the declared
    particle density (a fitted one). For the finest grains of the declared
    sizes, returns their ``diameter`` [m], the ``particle_density`` used, their
    terminal speed [m/s] in lab air (``terminal_speed_air``) and in the densest
    gas the library allows (``terminal_speed_at_bound``), and the drag at
    ``DRAG_REFERENCE_SPEED`` as a fraction of their weight in that gas
    (``drag_to_weight_at_1_m_s``). Drag matters to a test only where its grains
    move at a fair fraction of the terminal speed. None where the recording
    declares no powder (or one these numbers cannot be read from).
    """
    # the engine is imported here: the library itself does not need it
    from dem_core import ConfigError
    from dem_core.drag import Gas, drag_factor
    from dem_core.scenarios.common import SizeDistribution
    from dem_core.scenarios.config import from_dict

    try:
        size = from_dict(SizeDistribution, particle["size"], "particle.size")
        rho = float(density if density is not None else particle["material"]["density"])
        d = float(size.d_min)
        dense = float(LIBRARY["air_drag"].parameters[0].upper)
        air = Gas()  # the engine's lab air at 20 °C
        v_air = terminal_speed(air.density, air.viscosity, d, rho)
        v_dense = terminal_speed(dense, AIR_VISCOSITY, d, rho)
    except (KeyError, TypeError, ValueError, ConfigError):
        return None
    weight = rho * math.pi / 6.0 * d**3 * 9.81
    drag = drag_factor(DRAG_REFERENCE_SPEED, d, dense, AIR_VISCOSITY)
    return {
        "diameter": d,
        "particle_density": rho,
        "terminal_speed_air": v_air,
        "terminal_speed_at_bound": v_dense,
        "drag_to_weight_at_1_m_s": drag * DRAG_REFERENCE_SPEED / weight,
    }


def _apply_air_drag(config: dict[str, Any], kind: str, phi: Sequence[float]):
    if float(phi[0]) == 0.0:
        return config
    return _set(
        dict(config), "gas", {"density": float(phi[0]), "viscosity": AIR_VISCOSITY}
    )


def air_drag_note(scale: Mapping[str, float]) -> str:
    """Why still air hides in a recording: the terminal speed of its finest
    grains (:func:`air_drag_scale`)."""
    return (
        f"the finest grains ({scale['diameter'] * 1e3:.3g} mm at "
        f"{scale['particle_density']:.4g} kg/m³) fall at "
        f"{scale['terminal_speed_air']:.3g} m/s in lab air and at "
        f"{scale['terminal_speed_at_bound']:.3g} m/s in the densest gas the library "
        f"allows; there, drag at 1 m/s is {100 * scale['drag_to_weight_at_1_m_s']:.2g} % "
        "of their weight: drag shows only in a test whose grains move at a fair "
        "part of that speed"
    )


def disk_omega(cond: Mapping[str, float]) -> float:
    """Disk angular speed [rad/s] of a mill condition row (``disk_rpm``)."""
    return 2.0 * math.pi * float(cond["disk_rpm"]) / 60.0


def _observe_drive_losses(values, kind, conditions, phi):
    a, b = float(phi[0]), float(phi[1])
    w = np.array([disk_omega(c) for c in conditions])
    return np.asarray(values, float) + a * w + b * w**2


def first_order_lag(
    t: np.ndarray, y: np.ndarray, tau: float, delay: float
) -> np.ndarray:
    """A sensor's reading of ``y(t)``: a pure delay then a first-order filter.

    ``tau`` [s] is the filter's time constant, ``delay`` [s] the dead time; the
    filter is integrated exactly for a signal piecewise linear in ``t`` and
    starts from the signal's first value.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    yd = np.interp(t - delay, t, y, left=y[0])
    if tau <= 0.0:
        return yd
    out = np.empty_like(yd)
    out[0] = yd[0]
    for i in range(1, len(t)):
        h = t[i] - t[i - 1]
        a = math.exp(-h / tau)
        slope = (yd[i] - yd[i - 1]) / h
        # exact response of dx/dt = (u - x)/tau to a ramp u over [t_{i-1}, t_i]
        out[i] = yd[i] - slope * tau + (out[i - 1] - yd[i - 1] + slope * tau) * a
    return out


def _observe_sensor_lag(values, kind, conditions, phi):
    """``conditions`` rows of a series carry ``t``; one series per experiment."""
    t = np.array([c["t"] for c in conditions])
    return first_order_lag(t, np.asarray(values, float), float(phi[0]), float(phi[1]))


LIBRARY: dict[str, Effect] = {
    e.name: e
    for e in (
        Effect(
            name="cohesion",
            title="dry cohesion (SJKR)",
            sort="constitutive",
            kinds=("drum_aor", "bulk_density", "mill_power", "mill_power_series"),
            parameters=(
                EffectParameter("cohesion_energy_density", "J/m^3", 0.0, 2.0e5, 5.0e4),
            ),
            description="an attractive normal force k × contact area between powder "
            "particles and between powder and walls (LIGGGHTS `cohesion sjkr`): "
            "a higher angle of repose and a looser pour",
            separating_experiments="bulk density at two fill heights (overburden), "
            "angle of repose at low and high rpm",
            apply=_apply_cohesion,
        ),
        Effect(
            name="wall_friction",
            title="wall friction other than declared",
            sort="constitutive",
            kinds=("drum_aor", "bulk_density", "mill_power", "mill_power_series"),
            parameters=(EffectParameter("wall_friction_shift", "-", -0.3, 0.3, 0.15),),
            description="every powder–wall sliding friction (a drum's shell and its "
            "end walls, a cup's wall, a mill's bowl) differs from the declared value "
            "by φ (clipped at 0); the friction of mill balls on the bowl is a "
            "baseline parameter, not this effect",
            separating_experiments="a drum closed by smooth end walls (glass "
            "windows, declared apart): the powder slides on them, and the angle "
            "follows their friction; or drums of two depths",
            apply=_apply_wall_friction,
        ),
        Effect(
            name="size_distribution",
            title="a size distribution instead of the declared sizes",
            sort="constitutive",
            kinds=("drum_aor", "bulk_density", "mill_power", "mill_power_series"),
            parameters=(EffectParameter("size_spread", "-", 0.0, 0.3, 0.2),),
            description="the powder's diameters spread uniformly over d (1 ± φ) about "
            "the declared diameter instead of being one size (added in quadrature "
            "to a declared spread)",
            separating_experiments="a measured size distribution (sieving or laser "
            "diffraction); bulk density is the most sensitive test",
            apply=_apply_size_distribution,
        ),
        Effect(
            name="air_drag",
            title="drag of still air",
            sort="constitutive",
            kinds=("drum_aor", "bulk_density", "mill_power", "mill_power_series"),
            parameters=(EffectParameter("gas_density", "kg/m^3", 0.0, 6.0, 1.2),),
            description="Schiller–Naumann drag of a gas at rest of density φ "
            "(1.2 kg/m³ is lab air; more stands for finer or lighter particles than "
            "declared)",
            separating_experiments="a test whose grains move at a fair part of "
            "their terminal speed (a long free fall, a fast cataracting drum), or "
            "the same test under reduced pressure; a pour and a slowly turning drum "
            "hardly see it",
            apply=_apply_air_drag,
        ),
        Effect(
            name="drive_losses",
            title="drive and bearing losses in the measured power",
            sort="observation",
            kinds=("mill_power", "mill_power_series"),
            parameters=(
                EffectParameter("loss_linear", "W s/rad", 0.0, 0.5, 0.05),
                EffectParameter("loss_quadratic", "W s^2/rad^2", 0.0, 0.02, 0.002),
            ),
            description="P_measured = P_charge + a ω + b ω² with ω the disk speed: "
            "bearing, seal and gear losses that the simulation of the charge "
            "does not contain; present with an empty bowl",
            separating_experiments="the power of the empty bowl at each speed",
            observe=_observe_drive_losses,
        ),
        Effect(
            name="sensor_lag",
            title="a lagging power sensor",
            sort="observation",
            kinds=("mill_power_series",),
            parameters=(
                EffectParameter("time_constant", "s", 0.0, 2.0, 0.2),
                EffectParameter("dead_time", "s", 0.0, 1.0, 0.1),
            ),
            description="the recorded power trace is the true one delayed by a dead "
            "time and passed through a first-order filter",
            separating_experiments="start-ups with two ramp rates (a filter is the same "
            "for both; inertia scales with the ramp)",
            observe=_observe_sensor_lag,
        ),
    )
}


def applicable(kinds: Sequence[str]) -> list[Effect]:
    """The effects that touch at least one of the experiment kinds."""
    return [e for e in LIBRARY.values() if set(e.kinds) & set(kinds)]
