"""Contact history (tangential and rolling springs) survives neighbour rebuilds."""

import numpy as np
import pytest

from dem_core import (
    BoxRegion,
    ContactModel,
    Interaction,
    Material,
    Particles,
    Shake,
    Simulation,
    box_walls,
    insert_random,
)


def _shaken_bed(skin: float, rolling: str) -> Simulation:
    radius = np.full(300, 0.001)
    pos = insert_random(BoxRegion((0, 0, 0), (0.012, 0.012, 0.045)), radius, rng=11)
    mat = Material("bed", 5e6, 0.3, 2500)
    walls = box_walls((0, 0, 0), (0.012, 0.012, 0.045), "bed", lid=False)
    sim = Simulation(
        Particles(pos, radius, "bed"), [mat], {("bed", "bed"): Interaction(0.5, 0.5, 0.1)},
        walls, model=ContactModel(rolling=rolling), dt=1.5e-5, impact_speed=0.5,
        skin=skin, sort_every=0,
    )  # fmt: skip
    return sim


@pytest.mark.parametrize("rolling", ["cdt", "epsd"])
def test_frequent_rebuilds_give_the_same_trajectory(rolling):
    """A 50 µm skin rebuilds the lists every few steps, a 0.6 mm skin rarely (both
    exceed the travel per step). If springs were lost or mismatched on a rebuild
    the runs would part at once; they agree bit for bit while contacts stick
    and slide."""
    rare = _shaken_bed(6e-4, rolling)
    often = _shaken_bed(5e-5, rolling)
    for sim in (rare, often):
        sim.run(steps=4000)  # fall and settle
        sim.shake_with(Shake((8.9, 0.0, 0.0), 15.0))
        sim.run(steps=600)
    assert often.n_rebuilds > 5 * rare.n_rebuilds
    assert rare.coordination_number() > 2.0
    # the sorted pair list keeps the force summation order: bit-identical
    np.testing.assert_array_equal(often.pos, rare.pos)
    np.testing.assert_array_equal(often.omega, rare.omega)


def test_near_list_reach_changes_nothing():
    """The force loop visits only the pairs within ``near_skin`` of contact. A
    near list reaching the whole skin (rebuilt only with the pair list) and one
    reaching a fiftieth of it (rebuilt every few steps) give bit-identical
    trajectories: no touching pair is left out and the summation order holds."""
    wide = _shaken_bed(4e-4, "cdt")
    thin = _shaken_bed(4e-4, "cdt")
    wide.near_skin = wide.skin
    thin.near_skin = wide.skin / 50
    for sim in (wide, thin):
        sim.run(steps=4000)
        sim.shake_with(Shake((8.9, 0.0, 0.0), 15.0))
        sim.run(steps=600)
    near_lists = lambda sim: int(sim._buf.counts[6])  # noqa: E731
    assert near_lists(thin) > 10 * near_lists(wide)
    assert wide.coordination_number() > 2.0
    np.testing.assert_array_equal(thin.pos, wide.pos)
    np.testing.assert_array_equal(thin.omega, wide.omega)


def test_pair_buffer_regrowth_mid_run_changes_nothing():
    """Start one run with pair buffers far too small: the kernel stops mid-step,
    the driver grows the buffers and resumes; the trajectory is bit-identical
    to a run that never ran out (white-box: the buffers are swapped directly)."""
    roomy = _shaken_bed(4e-4, "epsd")
    tight = _shaken_bed(4e-4, "epsd")
    tight.run(steps=1500)
    roomy.run(steps=1500)
    buf = tight._buf
    n = tight.n_pairs
    small = tight._alloc_pairs(n + 1)  # the next rebuild cannot fit
    small.pair_i[:n] = buf.pair_i[:n]
    small.pair_j[:n] = buf.pair_j[:n]
    small.hist[:n] = buf.hist[:n]
    small.counts[:] = buf.counts
    tight._buf = small
    tight.run(steps=2500)
    roomy.run(steps=2500)
    assert tight._buf.pair_i.shape[0] > n + 1  # it grew
    np.testing.assert_array_equal(tight.pos, roomy.pos)
    np.testing.assert_array_equal(tight.omega, roomy.omega)
