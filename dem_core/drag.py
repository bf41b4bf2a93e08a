"""Drag of a still gas on the particles (Schiller–Naumann).

The gas is at rest in the lab frame (``u = 0``, also inside a moving drum or
bowl). Each sphere of diameter ``d`` moving at ``v`` feels

    F_d = -½ ρ_g C_D (π d²/4) |v| v,
    C_D = 24/Re (1 + 0.15 Re^0.687)  for Re < 1000, 0.44 above,
    Re  = ρ_g |v| d / μ_g,

written without the division by Re as ``F_d = -3π μ_g d (1 + 0.15 Re^0.687) v``
below Re = 1000. Buoyancy and added mass are left out (they are of order
ρ_g/ρ_p, about 5e-4 for grains in air). The work of the drag is booked as
dissipation, so the energy balance closes with the gas on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ._jit import njit
from ._validate import in_range

#: Reynolds number above which C_D is the constant Newton value
RE_NEWTON = 1000.0
#: Newton-regime drag coefficient
CD_NEWTON = 0.44


@dataclass(frozen=True, slots=True)
class Gas:
    """A still gas around the particles.

    Parameters
    ----------
    density : float
        Gas density ρ_g [kg/m³], in (0, 100] (air at 20 °C: 1.204).
    viscosity : float
        Dynamic viscosity μ_g [Pa·s], in (0, 1] (air at 20 °C: 1.81e-5).
    """

    density: float = 1.204
    viscosity: float = 1.81e-5

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "density",
            in_range("gas.density", self.density, 0.0, 100.0, lo_open=True),
        )
        object.__setattr__(
            self,
            "viscosity",
            in_range("gas.viscosity", self.viscosity, 0.0, 1.0, lo_open=True),
        )


@njit
def drag_coefficient(re: float) -> float:
    """Schiller–Naumann drag coefficient C_D [-] at Reynolds number ``re`` > 0."""
    if re < RE_NEWTON:
        return 24.0 / re * (1.0 + 0.15 * re**0.687)
    return CD_NEWTON


@njit
def drag_factor(speed: float, diameter: float, rho_g: float, mu_g: float) -> float:
    """``k`` [kg/s] such that the drag force is ``-k v`` at ``|v| = speed`` [m/s]."""
    re = rho_g * speed * diameter / mu_g
    if re < RE_NEWTON:
        return 3.0 * math.pi * mu_g * diameter * (1.0 + 0.15 * re**0.687)
    return 0.125 * math.pi * rho_g * CD_NEWTON * diameter * diameter * speed


@njit
def gas_drag(vel, vel_est, radius, rho_g, mu_g, track, dt, force):
    """Add the drag of the still gas to every particle (out: force).

    The force is evaluated at ``vel`` (the velocity the contact forces see);
    with ``track`` the work it does over the step, ``-F_d · v dt`` with the
    full-step estimate ``vel_est``, is returned as dissipation [J] (else 0).
    """
    d_drag = 0.0
    for i in range(vel.shape[0]):
        vx = vel[i, 0]
        vy = vel[i, 1]
        vz = vel[i, 2]
        s = math.sqrt(vx * vx + vy * vy + vz * vz)
        if s == 0.0:
            continue
        k = drag_factor(s, 2.0 * radius[i], rho_g, mu_g)
        force[i, 0] -= k * vx
        force[i, 1] -= k * vy
        force[i, 2] -= k * vz
        if track:
            d_drag += (
                k * (vx * vel_est[i, 0] + vy * vel_est[i, 1] + vz * vel_est[i, 2]) * dt
            )
    return d_drag


def relaxation_time(gas: Gas, radius: float, density: float, speed: float) -> float:
    """Velocity relaxation time ``m / k`` [s] of a sphere (``radius`` [m],
    ``density`` [kg/m³]) moving at ``speed`` [m/s] through ``gas``: the drag
    update is stable for ``dt < 2 m/k``."""
    mass = density * 4.0 / 3.0 * math.pi * radius**3
    k = drag_factor(max(speed, 0.0), 2.0 * radius, gas.density, gas.viscosity)
    return mass / k
