"""The power tool's threshold is that of the likelihood-ratio test it stands for."""

import numpy as np
import pytest


def test_the_power_threshold_is_that_of_the_effects_own_test():
    """80 % of noncentral χ² draws at lambda_80(dof) exceed the naming level's
    critical value, for one and for two effect parameters."""
    from scipy.stats import chi2

    from service.diagnosis import LAMBDA_80, lambda_80
    from surrogate import discrepancy as dsc
    from surrogate.effects import LIBRARY

    rng = np.random.default_rng(0)
    level = dsc.ALPHA_NAME / len(LIBRARY)
    for dof in (1, 2):
        lam = lambda_80(dof)
        shift = np.zeros(dof)
        shift[0] = np.sqrt(lam)
        draws = np.sum((rng.standard_normal((40000, dof)) + shift) ** 2, axis=1)
        assert np.mean(draws > chi2.isf(level, dof)) == pytest.approx(0.8, abs=0.01)
    assert lambda_80(2) > LAMBDA_80
    assert pytest.approx(lambda_80(1)) == LAMBDA_80


def test_the_least_detectable_multiple_is_the_first_crossing():
    """λ ∝ f² crosses where the square law says; a λ with a threshold and a
    saturation (a departure that starts late, a readability already lost) is
    found at its first crossing, not where a square-law step would land; one
    that never reaches the threshold has none."""
    from service.diagnosis import _least_crossing

    f = _least_crossing(lambda g: 60.0 * g**2, 15.0, 2.0)
    assert f == pytest.approx(0.5, rel=1e-8)

    def late(g: float) -> float:  # nothing below 0.3, then 100 from 0.4 on
        return 100.0 * float(np.clip((g - 0.3) / 0.1, 0.0, 1.0))

    assert _least_crossing(late, 15.9, 1.0) == pytest.approx(0.3159, rel=1e-6)
    assert _least_crossing(lambda g: 4.0 * g**2, 15.9, 1.0) == float("inf")
    assert _least_crossing(lambda g: 100.0, 15.9, 1.0) == pytest.approx(1e-3)
    assert _least_crossing(lambda g: 100.0, 15.9, float("inf")) == float("inf")
