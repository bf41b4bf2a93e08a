"""surrogate: designs of experiments, kriging surrogates and calibration with measurement error.

The simulator is seen only as arrays in and arrays out, so every part is
tested on analytic functions as well as on DEM results.
"""

from .adaptive import AdaptiveCampaign, CampaignResult, Run, RunKind
from .calibrate import (
    Calibration,
    Requirement,
    SurrogateSet,
    Target,
    calibrate,
    log_likelihood,
)
from .design import Design, augment_latin_hypercube, latin_hypercube, select_infill
from .kriging import FitQuality, KrigingModel
from .scatter import ScatterProfile, fit_scatter, replicate_variance
from .sensitivity import sobol_indices
from .space import Parameter, ParameterSpace, SpaceError

__all__ = [
    "AdaptiveCampaign",
    "Calibration",
    "CampaignResult",
    "Design",
    "FitQuality",
    "KrigingModel",
    "Parameter",
    "ParameterSpace",
    "Requirement",
    "Run",
    "RunKind",
    "ScatterProfile",
    "SpaceError",
    "SurrogateSet",
    "Target",
    "augment_latin_hypercube",
    "calibrate",
    "fit_scatter",
    "latin_hypercube",
    "log_likelihood",
    "replicate_variance",
    "select_infill",
    "sobol_indices",
]
