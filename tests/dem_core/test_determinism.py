"""Bit-reproducibility (forces.py: serial scatter in pair order, README).

A run is a deterministic function of its inputs and of the number of steps:
repeating it, or splitting ``run(steps=2k)`` into pieces, must give
bit-identical states, whatever the chunking the driver picks internally.
"""

import numpy as np
import pytest

from dem_core import (
    ConfigError,
    ContactModel,
    Cylinder,
    CylinderRegion,
    Interaction,
    Material,
    Motion,
    Particles,
    Periodic,
    Plane,
    Simulation,
    insert_random,
)

POWDER = Material("powder", 5e6, 0.3, 2500)
STEEL = Material("steel", 2e11, 0.3, 7800)
INTER = {
    ("powder", "powder"): Interaction(0.5, 0.5, 0.1, cohesion_energy_density=1e3),
    ("powder", "steel"): Interaction(0.5, 0.5, 0.1),
}


def small_drum(rolling="cdt"):
    """README example shrunk: 80 grains in a periodic drum slice at 3 rad/s."""
    radius = np.random.default_rng(1).uniform(0.9e-3, 1.1e-3, 80)
    region = CylinderRegion((0, 0, 0), (0, 1, 0), 0.0115, (0.0, 0.008))
    pos = insert_random(region, radius, rng=1, periodic_axis=1, period=(0.0, 0.008))
    drum = Cylinder((0, 0, 0), (0, 1, 0), 0.0125, "steel",
                    motion=Motion.rotation((0, 0, 0), (0, 1, 0), omega=3.0), name="drum")  # fmt: skip
    return Simulation(
        Particles(pos, radius, "powder"),
        [POWDER, STEEL],
        INTER,
        [drum],
        model=ContactModel(rolling=rolling),
        dt="auto",
        impact_speed=0.7,
        periodic=Periodic(1, 0.0, 0.008),
    )


def small_planetary_mill():
    """Six grains in a P7-like bowl on a 70 mm orbit at 350 rpm (ratio -2): the
    wall geometry depends on the simulated time."""
    radius = np.full(6, 3e-3)
    c = (0.07, 0.0, 0.0)
    pos = insert_random(
        CylinderRegion(c, (0, 0, 1), 0.02, (0.004, 0.021)), radius, rng=4
    )
    mot = Motion.planetary((0, 0, 0), (0, 0, 1), 36.65, 0.07, ratio=-2.0)
    walls = [
        Cylinder(
            c, (0, 0, 1), 0.025, "steel", z_range=(0.0, 0.025), motion=mot, name="bowl"
        ),
        Plane(c, (0, 0, 1), "steel", radius=0.025, motion=mot, name="bottom"),
        Plane(
            (0.07, 0.0, 0.025),
            (0, 0, -1),
            "steel",
            radius=0.025,
            motion=mot,
            name="lid",
        ),
    ]
    return Simulation(
        Particles(pos, radius, "powder"),
        [POWDER, STEEL],
        INTER,
        walls,
        model=ContactModel(rolling="epsd"),
        dt="auto",
        impact_speed=3.0,
    )


SETUPS = {"drum": small_drum, "planetary": small_planetary_mill}


def state(sim):
    rep = sim.energy()
    return (
        sim.pos.copy(), sim.vel.copy(), sim.omega.copy(), sim.force.copy(),
        np.array([rep.total, rep.dissipated, *rep.wall_work.values()]),
    )  # fmt: skip


def assert_bit_identical(a, b):
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("setup", sorted(SETUPS))
def test_identical_runs_are_bit_identical(setup):
    """Two identical runs give bit-identical positions, velocities, forces and
    energy books."""
    a = SETUPS[setup]()
    b = SETUPS[setup]()
    a.run(steps=3000)
    b.run(steps=3000)
    assert len(a.contacts()) > 0  # something happened
    assert_bit_identical(state(a), state(b))


@pytest.mark.parametrize(
    "split",
    [(1500, 1500), (1, 2999), (1000, 999, 1001), (64,) * 46 + (56,)],
    ids=["halves", "1+2999", "uneven-thirds", "64-step-pieces"],
)
@pytest.mark.parametrize("setup", sorted(SETUPS))
def test_split_run_equals_single_run(setup, split):
    """run(steps=3000) == the same steps issued in several run() calls, bit for
    bit (the driver's internal chunking must not leak into the result)."""
    assert sum(split) == 3000
    whole = SETUPS[setup]()
    whole.run(steps=3000)
    parts = SETUPS[setup]()
    for k in split:
        parts.run(steps=k)
    assert parts.step == whole.step
    assert parts.time == whole.time
    assert_bit_identical(state(whole), state(parts))


def test_a_saved_state_resumes_the_run_bit_for_bit():
    """save_state / load_state into a fresh set-up continues the run exactly,
    also from a state saved in the older 15-column history layout (whose
    angular accelerations in columns 11-13 are no longer read)."""
    whole = small_drum()
    whole.run(steps=2000)
    saved = whole.save_state()
    whole.run(steps=1000)
    old_layout = dict(saved)
    for key in ("hist", "wall_hist"):
        h = saved[key]
        junk = np.full((h.shape[0], 3), 7.0)
        old_layout[key] = np.concatenate([h[:, :-1], junk, h[:, -1:]], axis=1)
    for state_ in (saved, old_layout):
        resumed = small_drum()
        resumed.load_state(state_)
        resumed.run(steps=1000)
        assert resumed.step == whole.step
        assert_bit_identical(state(whole), state(resumed))


def test_a_state_with_a_foreign_history_layout_is_refused():
    sim = small_drum()
    saved = sim.save_state()
    saved["hist"] = saved["hist"][:, :5]
    with pytest.raises(ConfigError, match=r"`state\['hist'\]` must have 12 columns"):
        small_drum().load_state(saved)


def test_a_state_missing_entries_or_holding_nan_is_refused():
    from dem_core.simulation import _STATE_KEYS

    saved = small_drum().save_state()
    assert set(saved) == set(_STATE_KEYS)  # the check knows every saved entry
    with pytest.raises(ConfigError, match="`state` lacks pos, ids"):
        small_drum().load_state(
            {k: v for k, v in saved.items() if k not in ("ids", "pos")}
        )
    bad = dict(saved, vel=np.where(np.arange(3) == 1, np.nan, saved["vel"]))
    with pytest.raises(ConfigError, match=r"`state\['vel'\]` must be finite"):
        small_drum().load_state(bad)
