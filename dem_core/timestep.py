"""Time-step estimates and the stability guard.

* Rayleigh time ``T_R = π R sqrt(ρ/G) / (0.1631 ν + 0.8766)`` of the smallest
  particle of every material (EDEM, LIGGGHTS ``check/timestep/gran``).
* Hertz contact duration ``t_c = 2.87 (m*² / (R* E*² v))^(1/5)`` of every
  particle–particle and particle–wall material pair at the expected impact
  speed ``v``.

A step is accepted when ``dt <= rayleigh_fraction · min T_R`` and
``dt <= min t_c / min_steps_per_contact``. ``dt="auto"`` picks
``min(auto_rayleigh_fraction · T_R, t_c / auto_steps_per_contact)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ._validate import in_range, positive
from .errors import ConfigError, TimeStepError
from .materials import Material, PairTable, effective_moduli


def rayleigh_time(radius: float, material: Material) -> float:
    """Rayleigh wave time [s] of a sphere of ``radius`` [m]."""
    nu = material.poisson_ratio
    return (
        math.pi * radius * math.sqrt(material.density / material.shear_modulus)
        / (0.1631 * nu + 0.8766)
    )  # fmt: skip


def hertz_contact_time(m_eff: float, R_eff: float, E_eff: float, speed: float) -> float:
    """Duration [s] of an elastic Hertz impact at relative normal ``speed`` [m/s]
    (effective mass ``m_eff`` [kg], radius ``R_eff`` [m], modulus ``E_eff`` [Pa])."""
    for name, value in (("m_eff", m_eff), ("R_eff", R_eff), ("E_eff", E_eff),
                        ("speed", speed)):  # fmt: skip
        positive(name, value)
    return 2.87 * (m_eff * m_eff / (R_eff * E_eff * E_eff * speed)) ** 0.2


@dataclass(frozen=True, slots=True)
class TimestepPolicy:
    """Accepted fractions of the Rayleigh and Hertz times.

    Parameters
    ----------
    rayleigh_fraction : float
        Largest accepted ``dt / T_R``.
    min_steps_per_contact : float
        Fewest accepted steps per Hertz contact at the expected impact speed.
    auto_rayleigh_fraction, auto_steps_per_contact : float
        The same for ``dt="auto"``.
    checked : bool
        Whether a step is checked at all. With the check on, the accepted step
        is bounded: ``rayleigh_fraction`` in (0, 1] (one Rayleigh time) and
        ``min_steps_per_contact`` at least 1 (one step per contact), and the
        ``auto`` step is no longer than the accepted one. ``checked=False``
        switches the guard off for a run that is meant to diverge (a test of
        the divergence report); the fractions then only set ``dt="auto"``.
    """

    rayleigh_fraction: float = 0.35
    min_steps_per_contact: float = 10.0
    auto_rayleigh_fraction: float = 0.2
    auto_steps_per_contact: float = 20.0
    checked: bool = True

    def __post_init__(self) -> None:
        for name in (
            "rayleigh_fraction",
            "min_steps_per_contact",
            "auto_rayleigh_fraction",
            "auto_steps_per_contact",
        ):
            positive(f"timestep_policy.{name}", getattr(self, name))
        if not isinstance(self.checked, bool):
            raise ConfigError(
                f"`timestep_policy.checked` must be true or false; got {self.checked!r}"
            )
        if not self.checked:
            return
        in_range("timestep_policy.rayleigh_fraction", self.rayleigh_fraction, 0.0, 1.0,
                 lo_open=True)  # fmt: skip
        in_range("timestep_policy.min_steps_per_contact", self.min_steps_per_contact,
                 1.0, math.inf)  # fmt: skip
        in_range("timestep_policy.auto_rayleigh_fraction", self.auto_rayleigh_fraction,
                 0.0, self.rayleigh_fraction, lo_open=True)  # fmt: skip
        in_range("timestep_policy.auto_steps_per_contact", self.auto_steps_per_contact,
                 self.min_steps_per_contact, math.inf)  # fmt: skip


@dataclass(frozen=True, slots=True)
class PairTime:
    """Hertz contact time of one material pair."""

    pair: tuple[str, str]
    radius: float  # smallest particle radius of the first material [m]
    contact_time: float  # [s]


@dataclass(frozen=True, slots=True)
class TimestepReport:
    """What limits the step, and the accepted and automatic values [s]."""

    rayleigh: dict[str, float]  # material -> T_R of its smallest particle
    contacts: tuple[PairTime, ...]
    impact_speed: float
    limit: float
    auto: float
    rayleigh_limited_by: str
    contact_limited_by: tuple[str, str]

    def steps_per_contact(self, dt: float) -> float:
        """Steps resolving the shortest contact at time step ``dt``."""
        return min(c.contact_time for c in self.contacts) / dt


def timestep_report(
    table: PairTable,
    particle_radii: dict[int, tuple[float, float]],
    wall_materials: set[int],
    impact_speed: float,
    policy: TimestepPolicy,
) -> TimestepReport:
    """Estimate Rayleigh and Hertz times for every material pair in a simulation.

    Parameters
    ----------
    table : PairTable
    particle_radii : dict material id -> (smallest, largest) radius [m]
    wall_materials : set of material ids used by walls
    impact_speed : float
        Expected relative normal impact speed [m/s].
    policy : TimestepPolicy
    """
    positive("impact_speed", impact_speed)
    mats = table.materials
    rayleigh = {
        mats[k].name: rayleigh_time(r[0], mats[k]) for k, r in particle_radii.items()
    }
    contacts = []
    ids = sorted(particle_radii)
    for a_pos, a in enumerate(ids):
        ra = particle_radii[a][0]
        ma = mats[a].density * 4.0 / 3.0 * math.pi * ra**3
        for b in ids[a_pos:]:
            rb = particle_radii[b][0]
            mb = mats[b].density * 4.0 / 3.0 * math.pi * rb**3
            e_eff, _ = effective_moduli(mats[a], mats[b])
            t_c = hertz_contact_time(
                ma * mb / (ma + mb), ra * rb / (ra + rb), e_eff, impact_speed
            )
            contacts.append(PairTime((mats[a].name, mats[b].name), min(ra, rb), t_c))
        for w in sorted(wall_materials):
            e_eff, _ = effective_moduli(mats[a], mats[w])
            t_c = hertz_contact_time(ma, ra, e_eff, impact_speed)
            contacts.append(PairTime((mats[a].name, mats[w].name), ra, t_c))
    t_r_name = min(rayleigh, key=rayleigh.__getitem__)
    t_r = rayleigh[t_r_name]
    shortest = min(contacts, key=lambda c: c.contact_time)
    limit = min(
        policy.rayleigh_fraction * t_r,
        shortest.contact_time / policy.min_steps_per_contact,
    )
    auto = min(
        policy.auto_rayleigh_fraction * t_r,
        shortest.contact_time / policy.auto_steps_per_contact,
    )
    return TimestepReport(
        rayleigh=rayleigh,
        contacts=tuple(contacts),
        impact_speed=impact_speed,
        limit=limit,
        auto=min(auto, limit),
        rayleigh_limited_by=t_r_name,
        contact_limited_by=shortest.pair,
    )


def check_timestep(dt: float, report: TimestepReport, policy: TimestepPolicy) -> None:
    """Raise :class:`TimeStepError` if ``dt`` [s] exceeds the stability limit.

    The message names the step, the limit and what sets it, the safe value, and
    the two honest ways out: a smaller step, or a stated reduction of the Young's
    moduli (with what that changes).
    """
    if dt <= report.limit or not policy.checked:
        return
    t_r = report.rayleigh[report.rayleigh_limited_by]
    shortest = min(report.contacts, key=lambda c: c.contact_time)
    # uniform modulus factor f so that both criteria pass at this dt:
    # T_R ∝ f^(-1/2), t_c ∝ f^(-2/5)
    f_r = (policy.rayleigh_fraction * t_r / dt) ** 2
    f_c = (shortest.contact_time / (policy.min_steps_per_contact * dt)) ** 2.5
    f = min(f_r, f_c, 1.0)
    raise TimeStepError(
        f"time step `dt` = {dt:.3g} s is unstable: the limit is {report.limit:.3g} s "
        f"({policy.rayleigh_fraction:g} × Rayleigh time {t_r:.3g} s of material "
        f"{report.rayleigh_limited_by!r}, and ≥ {policy.min_steps_per_contact:g} steps "
        f"per Hertz contact: {shortest.pair[0]!r}–{shortest.pair[1]!r} lasts "
        f"{shortest.contact_time:.3g} s at the expected impact speed "
        f"{report.impact_speed:g} m/s, i.e. {shortest.contact_time / dt:.2g} steps at "
        f"this dt). Two honest ways out: (1) use dt ≤ {report.limit:.3g} s, or "
        f"dt='auto' ({report.auto:.3g} s); (2) keep dt and reduce every Young's "
        f"modulus by the factor {f:.3g} (E → {f:.3g} E), and state it with the results: "
        f"contacts then last {f**-0.4:.3g}× longer, peak impact forces fall to "
        f"{f**0.4:.3g}× and overlaps grow {f**-0.4:.3g}× at the same impact speed, "
        "while restitution and friction stay as set; collision frequencies, impact "
        "energy spectra and mill power can change and should be checked against a "
        "stiffer run."
    )
