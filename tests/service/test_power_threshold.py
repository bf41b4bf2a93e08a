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
