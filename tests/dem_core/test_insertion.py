"""Seeded insertion: random non-overlapping placement and a poured fill."""

import numpy as np
import pytest

from dem_core import (
    BoxRegion,
    ConfigError,
    Cylinder,
    CylinderRegion,
    Interaction,
    Material,
    Particles,
    Plane,
    Simulation,
    insert_random,
    poured_fill,
)
from dem_core.neighbors import brute_force_pairs


def _mixed_radii(rng: np.random.Generator) -> np.ndarray:
    return np.r_[np.full(5, 0.0075), 0.001 + 0.0005 * rng.random(600)]


@pytest.mark.parametrize(
    "region",
    [
        BoxRegion((0.0, 0.0, 0.0), (0.06, 0.05, 0.04)),
        CylinderRegion((0.01, 0.0, 0.0), (0.0, 0.0, 1.0), 0.035, (0.0, 0.05)),
    ],
    ids=["box", "cylinder"],
)
def test_random_insertion_is_inside_non_overlapping_and_seeded(region):
    """Every sphere lies fully inside the region, no two overlap (15 mm balls
    among 1-3 mm grains), and the same seed gives the same positions."""
    radius = _mixed_radii(np.random.default_rng(0))
    pos = insert_random(region, radius, rng=7)
    assert not brute_force_pairs(pos, radius, 0.0)
    if isinstance(region, BoxRegion):
        assert np.all(pos - radius[:, None] >= np.array(region.lo) - 1e-12)
        assert np.all(pos + radius[:, None] <= np.array(region.hi) + 1e-12)
    else:
        rho = np.hypot(pos[:, 0] - region.point[0], pos[:, 1] - region.point[1])
        assert np.all(rho + radius <= region.radius + 1e-12)
        assert np.all(pos[:, 2] - radius >= region.z_range[0] - 1e-12)
        assert np.all(pos[:, 2] + radius <= region.z_range[1] + 1e-12)
    np.testing.assert_array_equal(pos, insert_random(region, radius, rng=7))
    assert not np.array_equal(pos, insert_random(region, radius, rng=8))


def test_periodic_insertion_respects_the_minimum_image():
    """Along a periodic axis no sphere overlaps another's periodic image."""
    radius = np.full(300, 0.001)
    region = BoxRegion((0.0, 0.0, 0.0), (0.03, 0.012, 0.03))
    pos = insert_random(region, radius, rng=3, periodic_axis=1, period=(0.0, 0.012))
    assert not brute_force_pairs(pos, radius, 0.0, periodic_axis=1, period_len=0.012)
    assert pos[:, 1].min() >= 0.0
    assert pos[:, 1].max() < 0.012


def test_overfull_region_is_refused_with_the_count_placed():
    radius = np.full(2000, 0.001)
    with pytest.raises(ConfigError, match="could place only"):
        insert_random(BoxRegion((0, 0, 0), (0.01, 0.01, 0.01)), radius, rng=0)


def test_poured_fill_settles_into_the_container():
    """A rained column falls into a cylinder and comes to rest inside it."""
    radius = np.full(400, 0.001)
    base = CylinderRegion((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.0095, (0.0, 0.01))
    pos, vel = poured_fill(base, radius, solid_fraction=0.2, drop_speed=0.3, rng=2)
    assert np.all(vel[:, 2] == -0.3)
    assert pos[:, 2].max() > 0.01  # the column reaches above the base region
    grain = Material("grain", 5e6, 0.3, 2500)
    wall = Material("wall", 2e11, 0.3, 7800)
    inter = {
        ("grain", "grain"): Interaction(0.3, 0.5, 0.1),
        ("grain", "wall"): Interaction(0.3, 0.5, 0.1),
    }
    walls = [
        Cylinder((0, 0, 0), (0, 0, 1), 0.01, "wall", name="cup"),
        Plane((0, 0, 0), (0, 0, 1), "wall", name="floor"),
    ]
    sim = Simulation(
        Particles(pos, radius, "grain", velocity=vel), [grain, wall], inter, walls,
        dt="auto", impact_speed=1.0,
    )  # fmt: skip
    sim.run(0.25)
    assert sim.energy().kinetic < 1e-4 * float(np.sum(sim.mass)) * 9.81 * 0.01
    rho = np.hypot(sim.pos[:, 0], sim.pos[:, 1])
    assert np.all(rho + radius <= 0.01 + 1e-4)
    assert sim.pos[:, 2].min() > 0.0
    # 400 grains of 2 mm at a loose packing fill 2.5-3.5 diameters of the cup
    height = sim.pos[:, 2].max()
    assert 0.005 < height < 0.012


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"periodic_axis": 7, "period": (0.0, 0.01)}, "`periodic_axis` must be -1"),
        (
            {"periodic_axis": 0, "period": (0.0, float("nan"))},
            "`period` must be finite",
        ),
        ({"periodic_axis": 0, "period": (0.01, 0.0)}, "lo < hi"),
        ({"obstacles": (np.full((1, 3), np.nan), np.ones(1))}, "all finite"),
    ],
)
def test_bad_insertion_arguments_are_refused(kwargs, message):
    box = BoxRegion((0.0, 0.0, 0.0), (0.01, 0.01, 0.01))
    with pytest.raises(ConfigError, match=message):
        insert_random(box, np.full(3, 1e-3), rng=1, **kwargs)


def test_bad_pour_arguments_are_refused():
    box = BoxRegion((0.0, 0.0, 0.0), (0.01, 0.01, 0.01))
    with pytest.raises(ConfigError, match="`drop_speed` must be a number"):
        poured_fill(box, np.full(3, 1e-3), drop_speed="fast", rng=1)
    with pytest.raises(ConfigError, match="`drop_speed` must be finite"):
        poured_fill(box, np.full(3, 1e-3), drop_speed=float("nan"), rng=1)
    with pytest.raises(ConfigError, match="`axis` must be 0, 1 or 2"):
        poured_fill(box, np.full(3, 1e-3), axis=5, rng=1)
