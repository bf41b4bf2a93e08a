"""Exceptions raised by dem_core and the status codes its kernels return."""

from enum import IntFlag


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the field and range."""


class MeasurementError(ConfigError):
    """The scenario ran, but its observable could not be measured (a drum
    charge that turns with the drum has no free surface to fit)."""


class TimeStepError(ConfigError):
    """The requested time step is unstable for the materials in the scenario."""


class SimulationError(RuntimeError):
    """A simulation could not continue."""


class SimulationDivergedError(SimulationError):
    """The state became non-finite, a particle escaped, or an overlap blew up.

    Attributes
    ----------
    step : int
        Index of the step in which the problem was detected.
    particle : int
        Index of the offending particle (in the user's original order).
    detail : dict
        The offending values (position, velocity, overlap ...).
    """

    def __init__(self, message: str, step: int, particle: int, detail: dict):
        super().__init__(message)
        self.step = step
        self.particle = particle
        self.detail = detail


class NeighborOverflowError(SimulationError):
    """The neighbour buffers could not be grown enough."""


class DangerousStepWarning(RuntimeWarning):
    """A particle moved more than half the Verlet skin in one step."""


class Status(IntFlag):
    """Bitmask returned by kernels (kernels use the plain int values)."""

    OK = 0
    PAIR_OVERFLOW = 1
    NONFINITE = 2
    PARTICLE_ESCAPED = 4
    OVERLAP_TOO_LARGE = 8
