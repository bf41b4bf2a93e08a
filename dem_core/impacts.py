"""Impact statistics: how often contacts start, and with what normal energy.

A contact *starts* in the step in which two bodies first overlap; its normal
impact energy is ``½ m* v_n²`` with ``m*`` the reduced mass (the particle's
mass against a wall) and ``v_n`` the normal approach speed at that step. These
are the collision frequency and impact-energy spectra of mill modelling (Mio
et al.): the engine books them per *impact class*, a label the user gives to
material pairs (e.g. ball–ball, ball–wall, ball–powder).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .forces import IMPACT_BINS_PER_DECADE, IMPACT_COLS, IMPACT_E_MIN, IMPACT_N_BINS


def impact_bin_edges() -> np.ndarray:
    """Edges [J] of the impact-energy histogram (IMPACT_N_BINS + 1 values)."""
    return IMPACT_E_MIN * 10.0 ** (
        np.arange(IMPACT_N_BINS + 1) / IMPACT_BINS_PER_DECADE
    )


@dataclass(frozen=True)
class ImpactStats:
    """Impacts of one class since the last reset.

    ``histogram[b]`` counts impacts with energy in ``[bin_edges[b], bin_edges[b+1])``
    [J]; the first bin also holds lower energies and the last bin higher ones.
    """

    label: str
    count: int
    energy_sum: float
    approach_speed_sum: float
    bin_edges: np.ndarray
    histogram: np.ndarray

    @property
    def mean_energy(self) -> float:
        """Mean normal impact energy [J] (0 without impacts)."""
        return self.energy_sum / self.count if self.count else 0.0

    @property
    def mean_approach_speed(self) -> float:
        """Mean normal approach speed [m/s] (0 without impacts)."""
        return self.approach_speed_sum / self.count if self.count else 0.0

    def as_dict(self) -> dict:
        return {
            "label": self.label,
            "count": self.count,
            "energy_sum_J": self.energy_sum,
            "mean_energy_J": self.mean_energy,
            "mean_approach_speed_m_s": self.mean_approach_speed,
            "bin_edges_J": self.bin_edges.tolist(),
            "histogram": self.histogram.astype(int).tolist(),
        }


def impact_class_table(
    classes: Mapping[tuple[str, str], str] | None, index, n_materials: int
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Turn ``{(material, material): label}`` into an (M, M) class-index table.

    ``index(name)`` maps a material name to its row in the pair table; pairs
    not named get -1 (not booked). Several pairs may share a label. Returns
    the table and the labels in class order.
    """
    table = np.full((n_materials, n_materials), -1, dtype=np.int64)
    labels: list[str] = []
    for key, label in (classes or {}).items():
        if not (isinstance(key, tuple) and len(key) == 2):
            raise ConfigError(
                f"`impact_classes` keys must be (material, material) pairs; got {key!r}"
            )
        if not isinstance(label, str) or not label:
            raise ConfigError(
                f"`impact_classes[{key!r}]` must be a non-empty label; got {label!r}"
            )
        a, b = (index(name) for name in key)
        if label not in labels:
            labels.append(label)
        table[a, b] = table[b, a] = labels.index(label)
    return table, tuple(labels)


def impact_stats_buffer(n_classes: int) -> np.ndarray:
    """A zeroed statistics array with one row per class (at least one row)."""
    return np.zeros((max(n_classes, 1), IMPACT_COLS))


def read_impacts(stats: np.ndarray, labels: tuple[str, ...]) -> dict[str, ImpactStats]:
    """Wrap the rows of ``stats`` as :class:`ImpactStats` by label."""
    edges = impact_bin_edges()
    return {
        label: ImpactStats(
            label=label,
            count=int(stats[c, 0]),
            energy_sum=float(stats[c, 1]),
            approach_speed_sum=float(stats[c, 2]),
            bin_edges=edges,
            histogram=stats[c, 3:].copy(),
        )
        for c, label in enumerate(labels)
    }
