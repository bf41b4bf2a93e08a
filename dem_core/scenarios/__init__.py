"""The calibration tests as scenarios: a declarative config plus ``run()``.

Each scenario module defines a config dataclass (loaded from JSON with
:func:`load_config`, dumped with :func:`dem_core.scenarios.config.to_dict`)
and ``run(config, progress=None)`` returning a result dataclass that
serialises to JSON. ``SCENARIOS`` maps the ``"scenario"`` name of a config to
its module.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .._validate import show
from ..errors import ConfigError
from . import bulk_density, drum_aor, planetary_mill
from .bulk_density import BulkDensityConfig, BulkDensityResult
from .config import apply_overrides, from_dict, to_dict
from .drum_aor import DrumAoRConfig, DrumAoRResult
from .planetary_mill import PlanetaryMillConfig, PlanetaryMillResult

SCENARIOS = {
    "drum_aor": drum_aor,
    "bulk_density": bulk_density,
    "planetary_mill": planetary_mill,
}


def load_config(data: Mapping[str, Any], overrides: tuple[str, ...] | list[str] = ()):
    """Build the config of the scenario named by ``data["scenario"]``."""
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"a scenario config must be a JSON object; got {type(data).__name__}"
        )
    data = apply_overrides(data, list(overrides))
    name = data.get("scenario")
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ConfigError(
            f"`scenario` must be one of {', '.join(repr(s) for s in SCENARIOS)}; got {show(name)}"
        )
    module = SCENARIOS[name]
    return from_dict(module.CONFIG, data)


def run_scenario(config, progress=None):
    """Run a config built by :func:`load_config`; return its result dataclass."""
    for module in SCENARIOS.values():
        if isinstance(config, module.CONFIG):
            return module.run(config, progress=progress)
    raise ConfigError(f"not a scenario config: {type(config).__name__}")


__all__ = [
    "SCENARIOS",
    "BulkDensityConfig",
    "BulkDensityResult",
    "DrumAoRConfig",
    "DrumAoRResult",
    "PlanetaryMillConfig",
    "PlanetaryMillResult",
    "apply_overrides",
    "from_dict",
    "load_config",
    "run_scenario",
    "to_dict",
]
