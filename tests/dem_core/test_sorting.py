"""Row reordering for memory locality must not change the physics."""

import numpy as np

from dem_core import (
    BoxRegion,
    ContactModel,
    Interaction,
    Material,
    Particles,
    Simulation,
    box_walls,
    insert_random,
)


def _bed(sort_every: int) -> Simulation:
    radius = np.r_[np.full(4, 0.003), np.full(1200, 0.001)]
    pos = insert_random(BoxRegion((0, 0, 0), (0.02, 0.02, 0.05)), radius, rng=5)
    mat = Material("bed", 5e6, 0.3, 2500)
    walls = box_walls((0, 0, 0), (0.02, 0.02, 0.05), "bed", lid=False)
    return Simulation(
        Particles(pos, radius, "bed"),
        [mat],
        {("bed", "bed"): Interaction(0.5, 0.5, 0.1)},
        walls,
        model=ContactModel(rolling="epsd"),
        dt=1e-5,
        impact_speed=1.0,
        sort_every=sort_every,
    )


def test_sorted_rows_follow_the_same_trajectory():
    """Sorting every 37 steps (history moved, springs flipped) matches no sorting
    to round-off over a run with many contacts forming and breaking."""
    plain = _bed(0)
    sorted_ = _bed(37)
    plain.run(steps=3000)
    sorted_.run(steps=3000)
    assert not np.array_equal(sorted_.ids, np.arange(sorted_.n))
    assert plain.coordination_number() > 0.2  # hundreds of live contacts
    np.testing.assert_allclose(
        sorted_.in_input_order(sorted_.pos), plain.pos, rtol=0, atol=1e-10
    )
    np.testing.assert_allclose(
        sorted_.in_input_order(sorted_.omega), plain.omega, rtol=1e-6, atol=1e-6
    )
    assert abs(sorted_.energy().residual - plain.energy().residual) < 1e-9
