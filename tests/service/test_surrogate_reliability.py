"""Which effect surrogates may carry an attribution: one whose every kriged
component explains its runs (leave-one-out Q² ≥ 0.5). An effect surrogate of an
observable that is mostly seed scatter fails, even when its predictions are
honest about the scatter: its emulator at φ = 0 is not the baseline's, so a
likelihood-ratio test against the baseline would reward it for fitting noise."""

from service.diagnosis import unreliable_effects


def _component(q2):
    return {"component": 0, "q2": q2, "noise_std": 1.0, "replicate_sd": 1.0,
            "loo_z_rms": 1.0}  # fmt: skip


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
