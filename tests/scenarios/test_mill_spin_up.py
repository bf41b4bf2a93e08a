"""planetary_mill with a spin-up: the disk ramps from rest to ``disk_rpm``.

A small, well-damped charge (3 balls, e = 0.3) keeps the revolution-to-
revolution scatter of the power at a few per cent, so that a short run can
compare the steady power after a ramp with that after an impulsive start.
"""

import math

import numpy as np
import pytest

from dem_core.scenarios import load_config, run_scenario
from dem_core.scenarios.planetary_mill import build, spin_up_sample_times

RAMP = 0.15  # s, one revolution of the disk at 400 rpm
MILL = {
    "scenario": "planetary_mill", "n_balls": 3, "disk_rpm": 400.0,
    "ball_ball": {"restitution": 0.3}, "ball_wall": {"restitution": 0.3},
    "warmup_revolutions": 1.0, "measure_revolutions": 4.0, "seed": 1,
}  # fmt: skip


@pytest.fixture(scope="module")
def runs():
    impulsive = run_scenario(load_config(MILL))
    ramped = run_scenario(load_config({**MILL, "spin_up_s": RAMP}))
    return impulsive, ramped


def test_spin_up_trace_covers_the_ramp_and_the_warmup(runs):
    impulsive, ramped = runs
    assert impulsive.spinup_t is None
    assert impulsive.spinup_power_w is None
    t = np.array(ramped.spinup_t)
    p = np.array(ramped.spinup_power_w)
    assert t.shape == p.shape
    assert np.all(np.diff(t) > 0.0)
    T = 60.0 / MILL["disk_rpm"]
    assert t[-1] == pytest.approx(
        RAMP + MILL["warmup_revolutions"] * T, abs=2 * ramped.dt
    )
    tol = ramped.dt  # samples end on the step nearest their planned time
    assert np.count_nonzero(t <= RAMP + tol) >= 50
    after = np.diff(t[t >= RAMP - tol])
    np.testing.assert_allclose(after, T / 20, atol=2 * ramped.dt)
    assert ramped.measured_s == pytest.approx(impulsive.measured_s, abs=2 * ramped.dt)


def test_power_rises_over_the_ramp(runs):
    """The bowl power, averaged over each quarter of the ramp, rises from
    quarter to quarter (the charge is accelerated and dissipates more as
    the speed grows), the last quarter drawing several times the first."""
    _, ramped = runs
    t = np.array(ramped.spinup_t)
    p = np.array(ramped.spinup_power_w)
    q = RAMP / 4
    tol = ramped.dt  # samples end on the step nearest their planned time
    quarters = [
        float(np.mean(p[(t > k * q + tol) & (t <= (k + 1) * q + tol)]))
        for k in range(4)
    ]
    assert quarters == sorted(quarters)
    assert quarters[3] > 3.0 * quarters[0] > 0.0


def test_steady_power_after_a_spin_up_equals_that_after_an_impulsive_start(runs):
    """Measured over the same 4 revolutions after a 1-revolution warm-up at
    full speed, the ramped and the impulsive start draw the same power within
    10 %, and both energy balances close within 1 %."""
    impulsive, ramped = runs
    assert ramped.power_w == pytest.approx(impulsive.power_w, rel=0.10)
    for r in (impulsive, ramped):
        assert r.energy_balance["relative_residual"] < 0.01


def test_energy_books_close_through_the_ramp():
    """Wall velocities that match the ramped wall positions keep the whole-run
    books closed while the bowl accelerates: residual < 1 % of the wall work."""
    cfg = load_config({**MILL, "spin_up_s": RAMP})
    sim, _ = build(cfg)
    sim.run(RAMP)
    rep = sim.energy()
    work = sum(rep.wall_work.values())
    assert work > 0.0
    assert abs(rep.residual) < 1e-2 * work


@pytest.mark.parametrize(
    ("ramp", "warmup", "n_ramp"),
    [(0.05, 1.0, 50), (3.0, 0.0, 350), (3.0, 2.0, 350)],
)
def test_spin_up_sample_times(ramp, warmup, n_ramp):
    """At least 50 intervals over the ramp, else 1/20 revolution at 350 rpm
    (3 s of ramp: 350 intervals); the warm-up in 1/20 revolution steps."""
    cfg = load_config(
        {"scenario": "planetary_mill", "spin_up_s": ramp, "warmup_revolutions": warmup}
    )
    ends = spin_up_sample_times(cfg)
    T = 60.0 / 350.0
    in_ramp = ends[ends <= ramp + 1e-12]
    assert len(in_ramp) == n_ramp
    assert in_ramp[-1] == pytest.approx(ramp)
    assert len(ends) == n_ramp + math.ceil(warmup * 20 - 1e-9)
    assert ends[-1] == pytest.approx(ramp + warmup * T)
    assert np.all(np.diff(ends) <= T / 20 + 1e-12)
