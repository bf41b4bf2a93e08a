"""A scenario's steps bounded from its config: the plan is never short of what a
run takes with a given step, and the automatic step never exceeds the plan's."""

import math

import pytest

from dem_core.scenarios import load_config, run_scenario
from dem_core.scenarios.step_plan import max_simulated_time, step_plan

SMALL_MILL = {"scenario": "planetary_mill", "warmup_revolutions": 0.1,
              "measure_revolutions": 0.2}  # fmt: skip
CUP = {"scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.012,
       "pour_height": 0.0, "settle_max_time": 0.3}  # fmt: skip


@pytest.mark.parametrize("config", [SMALL_MILL, CUP], ids=["mill", "cup"])
def test_the_plan_bounds_the_steps_a_run_takes(config):
    auto = load_config(config)
    result = run_scenario(auto)
    plan = step_plan(auto)
    assert not plan.dt_given
    assert result.dt <= plan.dt * (1 + 1e-12)  # the automatic step is under the bound
    # each run of a phase ends on a whole step: up to one step more per call
    calls = 50
    assert result.simulated_s <= plan.simulated_s + calls * result.dt
    given = load_config({**config, "time_step": {"dt": result.dt}})
    plan = step_plan(given)
    assert plan.dt_given
    assert plan.steps >= result.simulated_s / result.dt - calls


def test_every_phase_is_counted_at_its_cap():
    drum = load_config({"scenario": "drum_aor", "rpm": 30.0, "settle_max_time": 1.5,
                        "max_revolutions": 4.0, "sample_revolutions": 0.5})  # fmt: skip
    assert max_simulated_time(drum) == pytest.approx(1.5 + 4.5 * 2.0)
    fills = load_config({**CUP, "target_bulk_density": 2000.0,
                         "max_density_iterations": 3})  # fmt: skip
    assert max_simulated_time(fills) == pytest.approx(4 * 0.3)
    mill = load_config({**SMALL_MILL, "disk_rpm": 300.0, "spin_up_s": 0.5})
    assert max_simulated_time(mill) == pytest.approx(0.5 + 0.3 * 0.2)


def test_an_absurd_step_is_named_with_its_figures():
    plan = step_plan(load_config(SMALL_MILL, ["time_step.dt=1e-300"]))
    assert plan.steps == pytest.approx(0.3 * 60 / 350 / 1e-300)
    assert math.isfinite(plan.steps)
    assert plan.describe().startswith("`time_step.dt` = 1e-300 s needs 5.14e+298 steps")
