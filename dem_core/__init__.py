"""dem_core: a compact Hertz–Mindlin DEM engine for spheres, in Numba."""

from .contact import CohesionModel, RollingModel
from .drag import Gas
from .errors import (
    ConfigError,
    DangerousStepWarning,
    MeasurementError,
    NeighborOverflowError,
    SimulationDivergedError,
    SimulationError,
    TimeStepError,
)
from .impacts import ImpactStats, impact_bin_edges
from .insertion import BoxRegion, CylinderRegion, insert_random, poured_fill
from .materials import Interaction, Material, pair_table
from .simulation import (
    ContactModel,
    EnergyReport,
    Particles,
    Periodic,
    Shake,
    Simulation,
)
from .timestep import TimestepPolicy, hertz_contact_time, rayleigh_time
from .walls import Cylinder, Motion, Plane, WallKind, box_walls

__all__ = [
    "BoxRegion",
    "CohesionModel",
    "ConfigError",
    "ContactModel",
    "Cylinder",
    "CylinderRegion",
    "DangerousStepWarning",
    "EnergyReport",
    "Gas",
    "ImpactStats",
    "Interaction",
    "Material",
    "MeasurementError",
    "Motion",
    "NeighborOverflowError",
    "Particles",
    "Periodic",
    "Plane",
    "RollingModel",
    "Shake",
    "Simulation",
    "SimulationDivergedError",
    "SimulationError",
    "TimeStepError",
    "TimestepPolicy",
    "WallKind",
    "box_walls",
    "hertz_contact_time",
    "impact_bin_edges",
    "insert_random",
    "pair_table",
    "poured_fill",
    "rayleigh_time",
]
__version__ = "0.1.0"
