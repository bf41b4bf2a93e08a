"""Which effect surrogates may carry an attribution: one whose every kriged
component explains its runs (leave-one-out Q² ≥ 0.5). An effect's departure
from the baseline (nested in it, zero at φ = 0) keeps only its validated
components, so it never flags its effect."""

from service.diagnosis import unreliable_effects


def _component(q2, z=1.0, nested=False):
    return {"component": 0, "q2": q2, "noise_std": 1.0, "replicate_sd": 1.0,
            "loo_z_rms": z, "nested": nested}  # fmt: skip


def test_only_effect_surrogates_that_fail_leave_one_out_are_flagged():
    quality = {
        "mill-start": {
            "baseline": {"components": [_component(0.1)]},
            "air_drag": {"components": [_component(0.9), _component(0.2)]},
            "cohesion": {"components": [_component(0.9), _component(0.6)]},
        },
        "mill-empty": {"baseline": {"components": [_component(None)]}},
    }
    out = unreliable_effects(quality)
    assert set(out) == {"air_drag"}  # the baseline is judged elsewhere
    assert "'mill-start'" in out["air_drag"]
    assert "0.20" in out["air_drag"]


def test_a_nested_departure_never_flags_its_effect():
    """Its unvalidated components are left out of the model instead."""
    quality = {
        "drum": {
            "baseline": {"components": [_component(0.9)]},
            "air_drag": {"components": [_component(-0.1, 1.1, nested=True)]},
            "cohesion": {"components": [_component(0.2, nested=False)]},
        }
    }
    assert set(unreliable_effects(quality)) == {"cohesion"}
