"""Physics trends of the calibration tests on small, fast set-ups."""

import numpy as np
import pytest

from dem_core import MeasurementError, TimeStepError
from dem_core.scenarios import load_config, run_scenario

SMALL_DRUM = {
    "scenario": "drum_aor", "drum_diameter": 0.04, "drum_depth": 0.006, "fill_fraction": 0.35,
    "rpm": 40.0, "checks_per_revolution": 8, "steady_window_revolutions": 0.5,
    "steady_tolerance_deg": 2.0, "max_revolutions": 1.5, "sample_revolutions": 0.5,
    "frames_per_revolution": 16, "central_fraction": 0.6, "seed": 3,
}  # fmt: skip


def drum_angle(mu_s: float, mu_r: float) -> float:
    cfg = load_config(
        SMALL_DRUM,
        [f"particle_particle.sliding_friction={mu_s}", f"particle_particle.rolling_friction={mu_r}",
         f"particle_drum.sliding_friction={max(mu_s, 0.5)}", f"particle_drum.rolling_friction={mu_r}"],
    )  # fmt: skip
    result = run_scenario(cfg)
    assert result.n_particles > 300
    return result.angle_of_repose_deg


@pytest.fixture(scope="module")
def angles() -> dict[str, float]:
    return {
        "low_sliding": drum_angle(0.1, 0.3),
        "base": drum_angle(0.6, 0.3),
        "low_rolling": drum_angle(0.6, 0.01),
    }


@pytest.mark.slow  # a long physics or coverage check: `make test-all`
def test_angle_of_repose_rises_with_sliding_friction(angles):
    assert angles["base"] > angles["low_sliding"] + 3.0


@pytest.mark.slow  # a long physics or coverage check: `make test-all`
def test_angle_of_repose_rises_with_rolling_friction(angles):
    assert angles["base"] > angles["low_rolling"] + 3.0


SMALL_CUP = {
    "scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.012,
    "pour_height": 0.0, "seed": 5,
}  # fmt: skip


def bulk(mu_s: float) -> float:
    cfg = load_config(SMALL_CUP, [f"particle_particle.sliding_friction={mu_s}"])
    result = run_scenario(cfg)
    assert result.settled
    return result.bulk_density


def test_bulk_density_falls_as_friction_rises():
    assert bulk(0.05) > 1.02 * bulk(0.8)


def test_particle_density_is_calibrated_to_a_measured_bulk_density():
    # the small cup's packing scatters by about 1 % from fill to fill, so 2 % is asked
    cfg = load_config(SMALL_CUP, ["target_bulk_density=2000", "density_tolerance=0.02"])
    result = run_scenario(cfg)
    assert result.bulk_density == pytest.approx(2000.0, rel=0.02)
    assert result.calibrated_particle_density == result.particle_density
    assert result.bulk_density == pytest.approx(
        result.particle_density * result.packing_fraction
    )


def mill(rpm: float):
    cfg = load_config(
        {"scenario": "planetary_mill", "disk_rpm": rpm, "warmup_revolutions": 1.0,
         "measure_revolutions": 2.0, "seed": 2},
    )  # fmt: skip
    return run_scenario(cfg)


def test_mill_power_rises_with_disk_speed_and_energy_balance_closes():
    slow, fast = mill(200.0), mill(400.0)
    assert fast.power_w > 1.5 * slow.power_w > 0.0
    for r in (slow, fast):
        assert r.energy_balance["relative_residual"] < 0.01
        assert r.impacts["ball-ball"]["count"] > 0
        assert r.impacts["ball-wall"]["count"] > 0
        assert sum(r.ball_speed_histogram) == r.n_balls * 40
        assert r.dt_source == "auto"


def test_mill_with_two_bowls_keeps_each_charge_in_its_own_bowl():
    """Each bowl's balls start, and stay, inside their own bowl; the power of
    the two is booked together and per bowl."""
    from dem_core.scenarios.planetary_mill import build

    cfg = load_config(
        {"scenario": "planetary_mill", "bowls": 2, "n_balls": 3, "disk_rpm": 300.0,
         "warmup_revolutions": 0.5, "measure_revolutions": 1.0, "seed": 3},
    )  # fmt: skip
    sim, _ = build(cfg)
    bowls = [k for k, w in enumerate(sim.walls) if w.name in ("bowl0", "bowl1")]
    r_bowl = 0.5 * cfg.bowl_diameter

    def own_bowl_gap() -> tuple[np.ndarray, np.ndarray]:
        axes = sim.wall_frame()[bowls, :2]
        rho = np.linalg.norm(sim.pos[:, None, :2] - axes[None], axis=2)
        return rho.argmin(axis=1), r_bowl - rho.min(axis=1) - sim.radius

    home, gap = own_bowl_gap()
    assert sorted(np.bincount(home).tolist()) == [3, 3]
    assert np.all(gap > 0.0)
    sim.run(duration=0.1)
    now, gap = own_bowl_gap()
    assert np.array_equal(now, home)
    assert np.all(gap > -1e-4)  # overlaps of a Hertz contact at most
    r = run_scenario(cfg)
    assert r.n_balls == 6
    assert r.bowls == 2
    assert r.power_per_bowl_w == pytest.approx(0.5 * r.power_w)
    assert r.power_w > 0.0
    assert r.energy_balance["relative_residual"] < 0.01
    assert r.impacts["ball-wall"]["count"] > 0


def test_mill_with_the_seed_step_is_refused_or_runs_with_a_stated_stiffness_reduction():
    with pytest.raises(TimeStepError, match="Two honest ways out"):
        run_scenario(
            load_config({"scenario": "planetary_mill", "time_step": {"dt": 1.01e-4}})
        )
    cfg = load_config(
        {"scenario": "planetary_mill", "time_step": {"dt": 1.01e-4, "young_modulus_scale": 1e-4},
         "warmup_revolutions": 0.5, "measure_revolutions": 1.0},
    )  # fmt: skip
    result = run_scenario(cfg)
    assert result.dt == 1.01e-4
    assert result.dt_source == "given"
    assert result.young_modulus_scale == 1e-4
    assert result.power_w > 0.0


def test_mill_with_a_powder_charge_books_every_contact_type():
    cfg = load_config(
        {"scenario": "planetary_mill", "n_balls": 3, "disk_rpm": 200.0,
         "powder": {"particle": {"size": {"diameter": 0.004}}, "bulk_volume": 4e-6},
         "warmup_revolutions": 0.3, "measure_revolutions": 0.5},
    )  # fmt: skip
    result = run_scenario(cfg)
    assert result.n_powder > 50
    assert set(result.impacts) == {
        "ball-ball",
        "ball-wall",
        "ball-powder",
        "powder-powder",
        "powder-wall",
    }
    assert result.impacts["ball-powder"]["count"] > 0
    assert result.energy_balance["relative_residual"] < 0.01


def test_mill_in_a_dense_gas_books_the_drag_and_its_energy_balance_closes():
    """A still gas in the lab frame (dense, so that its drag is a visible
    share of the losses): the balance over the window includes the drag
    channel and still closes within 1 %."""
    cfg = load_config(
        {"scenario": "planetary_mill", "disk_rpm": 300.0, "warmup_revolutions": 0.5,
         "measure_revolutions": 1.0, "seed": 2, "gas": {"density": 50.0, "viscosity": 1e-3}},
    )  # fmt: skip
    result = run_scenario(cfg)
    balance = result.energy_balance
    assert balance["dissipation_J"]["drag"] > 0.05 * balance["dissipated_J"]
    assert balance["relative_residual"] < 0.01
    assert result.power_w > 0.0


@pytest.mark.slow  # a long physics check: `make test-all`
def test_a_charge_rides_with_a_rough_shell_and_slips_on_a_smooth_one():
    ride = {}
    for mu_w in (0.7, 0.15):
        cfg = load_config(SMALL_DRUM, ["particle_particle.sliding_friction=0.5",
                                       f"particle_drum.sliding_friction={mu_w}"])  # fmt: skip
        ride[mu_w] = run_scenario(cfg)
    assert ride[0.7].shell_speed_ratio > 0.6
    assert ride[0.15].shell_speed_ratio < 0.3
    # a slipping charge is not lifted to the powder's angle
    assert ride[0.15].angle_of_repose_deg < ride[0.7].angle_of_repose_deg - 5.0


def test_a_charge_that_sticks_to_the_shell_has_no_angle_of_repose():
    """Strong cohesion (2e5 J/m³ on a soft powder) glues the charge to the shell
    and the glass ends of a thin drum: it is carried round as a ring and shows a
    flat surface in only a few frames. The run says so rather than report the
    mean of those few frames."""
    particle = {"material": {"name": "powder", "young_modulus": 1e7, "poisson_ratio": 0.3,
                             "density": 4000.0},
                "size": {"kind": "monodisperse", "diameter": 0.003}}  # fmt: skip
    glue = {
        "sliding_friction": 0.46,
        "rolling_friction": 0.08,
        "cohesion_energy_density": 2e5,
    }
    walled = {
        "scenario": "drum_aor", "drum_diameter": 0.05, "drum_depth": 0.012, "rpm": 35.0,
        "end_walls": True, "sample_revolutions": 1.0, "max_revolutions": 2.5,
        "steady_window_revolutions": 0.5, "settle_max_time": 0.5, "seed": 7,
        "particle": particle, "particle_particle": glue, "particle_drum": glue,
        "end_wall_material": {"name": "glass", "young_modulus": 6.3e10,
                              "poisson_ratio": 0.24, "density": 2500.0},
        "particle_end_wall": {"restitution": 0.6, "sliding_friction": 0.3,
                              "rolling_friction": 0.1, "cohesion_energy_density": 2e5},
    }  # fmt: skip
    with pytest.raises(MeasurementError, match=r"fitted in only \d+ of 20 frames"):
        run_scenario(load_config(walled))


def test_mill_power_per_revolution_averages_to_the_power_and_a_step_is_flagged():
    from dem_core.scenarios.planetary_mill import power_trend, revolution_means

    assert revolution_means([1.0, 3.0, 2.0, 4.0, 9.0], 2) == [2.0, 3.0]
    assert power_trend([2.0, 2.0], 2.0) == (None, None, True)
    rng = np.random.default_rng(5)
    flat = (2.6 + 0.1 * rng.standard_normal(8)).tolist()
    assert power_trend(flat, float(np.mean(flat)))[2]
    step = [1.6, 1.6, 1.65, 2.7, 2.7, 2.75]  # the low state giving way to the high
    slope, se, steady = power_trend(step, float(np.mean(step)))
    assert not steady
    assert slope > 3 * se
    tiny = [2.0, 2.001, 2.002, 2.003]  # significant but below 5 %
    assert power_trend(tiny, 2.0)[2]

    cfg = load_config(
        {"scenario": "planetary_mill", "warmup_revolutions": 1.0,
         "measure_revolutions": 3.0, "seed": 2},
    )  # fmt: skip
    r = run_scenario(cfg)
    assert len(r.power_per_revolution_w) == 3
    assert np.mean(r.power_per_revolution_w) == pytest.approx(r.power_w, rel=1e-9)
    assert r.power_steady == (not any("had not settled" in w for w in r.warnings))
