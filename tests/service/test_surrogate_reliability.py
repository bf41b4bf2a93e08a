"""Which effect surrogates may carry an attribution.

A surrogate that explains its runs (leave-one-out Q² ≥ 0.5) may. So may one of
an observable that is mostly seed scatter, where Q² is low by nature, as long as
its predictions are honest: leave-one-out errors within its own standard
deviations and a fitted scatter close to the replicates'. One whose errors
exceed its stated uncertainty, or that passes signal off as scatter, may not.
"""

import pytest

from service.diagnosis import component_reliable, unreliable_effects


def _component(q2, z_rms=1.0, noise=1.0, rep=1.0):
    return {"component": 0, "q2": q2, "noise_std": noise, "replicate_sd": rep,
            "loo_z_rms": z_rms}  # fmt: skip


@pytest.mark.parametrize(
    ("component", "reliable"),
    [
        (_component(0.95, z_rms=3.0), True),  # explains its runs
        (_component(0.1, z_rms=1.1, noise=1.2), True),  # honest about scatter
        (_component(0.1, z_rms=2.4), False),  # errors beyond its uncertainty
        (_component(0.1, z_rms=1.0, noise=3.0), False),  # signal taken for scatter
        (_component(0.1, z_rms=1.0, rep=None), False),  # no replicates to judge by
        (_component(None), True),  # a constant: nothing to learn
    ],
)
def test_component_reliability(component, reliable):
    assert component_reliable(component) is reliable


def test_only_failing_effect_surrogates_are_flagged():
    quality = {
        "mill-start": {
            "baseline": {"components": [_component(0.1, z_rms=5.0)]},
            "air_drag": {"components": [_component(0.9), _component(0.0, z_rms=1.0)]},
            "cohesion": {"components": [_component(0.9), _component(0.2, z_rms=2.0)]},
        }
    }
    out = unreliable_effects(quality)
    assert set(out) == {"cohesion"}  # the baseline is judged elsewhere
    assert "'mill-start'" in out["cohesion"]
    assert "0.20" in out["cohesion"]
