"""Where a simulated test can be read, and the lab's unreadable points as
evidence: the logistic model of the design runs, a fit that must keep the
simulation readable where the lab read it and unreadable where it could not,
and cohesion named from the drum speeds at which no surface could be seen."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from surrogate import discrepancy as dsc
from surrogate.measurability import NestedReadability, Readability
from tests.surrogate.test_discrepancy import SIGMA, THETA, ToyModel


def test_runs_that_all_read_leave_the_rule_of_succession():
    X = np.random.default_rng(0).uniform(size=(30, 2))
    r = Readability.fit(X, np.ones(30, bool))
    assert np.allclose(r.prob(X), 1.0 - 1.0 / 32)


def test_the_model_learns_where_runs_cannot_be_read():
    X = np.random.default_rng(1).uniform(size=(40, 2))
    r = Readability.fit(X, X[:, 0] < 0.6)
    p = r.prob(np.array([[0.1, 0.5], [0.95, 0.5]]))
    assert p[0] > 0.9
    assert p[1] < 0.1


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_an_effect_at_zero_reads_as_the_baseline(seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(20, 2))
    base = Readability.fit(X, X[:, 1] < rng.uniform(0.3, 1.0))
    s = rng.uniform(size=15)
    Xe = rng.uniform(size=(15, 2))
    nested = NestedReadability.fit(base, Xe, s, s < 0.5)
    probe = rng.uniform(size=(5, 2))
    assert np.allclose(nested.prob(probe, np.zeros(5)), base.prob(probe))


class ReadableToy(ToyModel):
    """The toy drum with a cohesive charge that no longer shows a surface at
    20 rpm and faster once cohesion passes 1e5 J/m³ (a steep logistic)."""

    def measurable(self, theta, effect=None, phi=None):
        coh = float(phi[0]) if effect == "cohesion" else 0.0
        out = []
        for exp, cond in self.rows:
            if exp == "drum":
                fast = cond["rpm"] >= 20.0
                x = (1.0e5 - coh) / 1.0e4 if fast else 10.0
                out.append(np.clip(1.0 / (1.0 + np.exp(-x)), 0.02, 0.98))
        return np.array(out)


class LabToy(ReadableToy):
    """The toy's prediction of the values the lab holds (``keep``); the outcome
    points are every drum point."""

    def __init__(self, keep: list[int]) -> None:
        super().__init__()
        self.keep = keep

    def predict(self, theta, effect=None, phi=None):
        mean, var = super().predict(theta, effect, phi)
        return mean[self.keep], var[self.keep]


def lab_case(
    cohesion: float, seed: int, sigma_factor: float = 1.0
) -> tuple[LabToy, dsc.Data]:
    """The lab's data at ``cohesion`` (σ the toy's times ``sigma_factor``): the
    drum speeds where the charge shows no surface are recorded as unreadable,
    with no value."""
    toy = ReadableToy()
    values = toy.predict(THETA, "cohesion", [cohesion])[0]
    read = iter(toy.measurable(THETA, "cohesion", [cohesion]) > 0.5)
    drum = [i for i, (e, _) in enumerate(toy.rows) if e == "drum"]
    outcome = np.array([next(read) for _ in drum], bool)
    lost = {i for i, ok in zip(drum, outcome, strict=True) if not ok}
    keep = [i for i in range(len(toy.rows)) if i not in lost]
    sig = np.array([max(SIGMA[e] * (values[i] if e == "mill" else 1.0), 0.01)
                    for i, (e, _) in enumerate(toy.rows)]) * sigma_factor  # fmt: skip
    y = values + np.random.default_rng(seed).normal(0, sig)
    labels = [f"{e}@{next(iter(c.values())):g}" for e, c in toy.rows]
    data = dsc.Data(
        y[keep], sig[keep], tuple(toy.rows[i][0] for i in keep),
        tuple(labels[i] for i in keep), tuple(dict(toy.rows[i][1]) for i in keep),
        outcome, tuple("drum" for _ in drum),
        tuple(labels[i] for i in drum), tuple(dict(toy.rows[i][1]) for i in drum),
    )  # fmt: skip
    return LabToy(keep), data


def test_a_fit_pays_for_a_simulation_unreadable_where_the_lab_read_it():
    model, data = lab_case(0.0, seed=3)
    assert data.n_lost == 0
    f = dsc.fit(model, data, "cohesion", starts=[np.r_[THETA, 1.5]], n_random_starts=0)
    # the start had the drum unreadable at 20 and 35 rpm: the fit leaves that region
    assert f.phi[0] < 1.0e5
    assert f.outcome < 0.2  # −2 ln 0.98 per drum point at most
    assert np.all(f.p_measured > 0.9)


def test_cohesion_is_named_from_the_drum_speeds_without_a_surface():
    # values ten times noisier than the toy's: what they hold of cohesion is
    # absorbed by the baseline, and only the unreadable drum tells
    model, data = lab_case(1.4e5, seed=4, sigma_factor=10.0)
    assert data.n_lost == 2  # 20 and 35 rpm
    d = dsc.diagnose(model, data, ("cohesion", "drive_losses"), ["t0", "t1"], top=2,
                     seed=4)  # fmt: skip
    assert d.verdict["effect"] == "cohesion", d.verdict
    best = next(c for c in d.candidates if c.effect == "cohesion")
    lo, hi = best.interval90[0]
    assert lo > 0.95e5  # below 1e5 the drum would have shown a surface
    assert lo <= 1.4e5 <= hi
    assert d.base.p_value > 0.05  # the values alone fit the baseline
    # the baseline is charged for a drum it predicts readable everywhere
    assert d.base.outcome > 2 * 7.0
    # the unreadable conditions are held-out groups of their own
    held = d.held["cohesion"]
    assert "drum@35" in held["groups"]
    assert held["z_rms"][held["groups"].index("drum@35")] is None
    # without the unreadable points the same values name nothing
    values_only = dsc.Data(data.y, data.sigma, data.experiment, data.group,
                           data.conditions)  # fmt: skip
    d0 = dsc.diagnose(model, values_only, ("cohesion", "drive_losses"), ["t0", "t1"],
                      top=2, seed=4)  # fmt: skip
    assert d0.verdict["effect"] == "none", d0.verdict
