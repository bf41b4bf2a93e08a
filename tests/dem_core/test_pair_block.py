"""The blocked (SIMD) pair kernel against the contact-at-a-time reference kernel.

``pair_block.pair_forces_blocked`` evaluates the same floating-point operations
in the same order as ``forces.pair_forces``, so forces, torques, history,
dissipation books, impact statistics and the overlap status must agree bit for
bit, for every rolling model, with cohesion, with the energy books on, with
two materials (blocks whose lanes hold different pair parameters), and across
a periodic boundary.
"""

import numpy as np
import pytest

from dem_core import (
    BoxRegion,
    ContactModel,
    Interaction,
    Material,
    Particles,
    Periodic,
    Simulation,
    insert_random,
)
from dem_core.contact import SPIN_COLS
from dem_core.forces import LIVE, near_pairs, pair_forces
from dem_core.pair_block import (
    BLOCK,
    block_buffers,
    gather_near_history,
    near_history_width,
    pair_forces_blocked,
    renew_near_list,
    scatter_near_history,
)

MATS = [Material("a", 5e6, 0.3, 2500), Material("b", 2e7, 0.25, 7800)]


def _inter(cohesion: float) -> dict:
    return {
        ("a", "a"): Interaction(0.5, 0.5, 0.1, cohesion),
        ("a", "b"): Interaction(0.4, 0.3, 0.05, cohesion),
        ("b", "b"): Interaction(0.7, 0.2, 0.0, 0.0),
    }


def _packed(rolling: str, cohesion: float, books: bool, periodic: bool, seed: int):
    """A squeezed random packing with random motion and random spring history."""
    rng = np.random.default_rng(seed)
    n = 600
    radius = rng.uniform(0.8e-3, 1.2e-3, n)
    mats = np.where(rng.random(n) < 0.3, "b", "a")
    region = BoxRegion((0, 0, 0), (0.02, 0.02, 0.02))
    per = Periodic(0, 0.0, 0.02) if periodic else None
    pos = insert_random(
        region, radius, rng=seed, periodic_axis=0 if periodic else -1,
        period=(0.0, 0.02) if periodic else None,
    )  # fmt: skip
    sim = Simulation(
        Particles(pos, radius, list(mats)), MATS, _inter(cohesion),
        model=ContactModel(rolling=rolling), gravity=(0, 0, 0), dt=1e-6,
        impact_speed=1.0, skin=0.4e-3, periodic=per, track_energy=books,
    )  # fmt: skip
    # grow the spheres (by less than the skin) so that many listed pairs overlap
    sim.radius[:] *= 1.15
    sim.vel[:] = rng.normal(0.0, 0.2, sim.vel.shape)
    sim.omega[:] = rng.normal(0.0, 50.0, sim.omega.shape)
    sim._vel_est[:] = sim.vel + rng.normal(0.0, 0.01, sim.vel.shape)
    b = sim._buf
    p = sim.n_pairs
    b.hist[:p, :LIVE] = rng.normal(0.0, 1e-6, (p, LIVE))
    b.hist[:p, LIVE] = (rng.random(p) < 0.7).astype(float)  # some contacts are new
    return sim


def _run(sim, blocked: bool, limit: int | None = None):
    """Both kernels over the near list (its first ``limit`` rows if given)."""
    b = sim._buf
    ax, _, plen = sim._periodic_args()
    near = np.zeros((sim.n_pairs, 3), dtype=np.int32)
    n_near = near_pairs(
        sim.pos, sim.radius, b.pair_i, b.pair_j, sim.n_pairs, b.hist, sim.near_skin,
        ax, plen, near,
    )  # fmt: skip
    if limit is not None:
        n_near = min(n_near, limit)
    hist = b.hist.copy()
    force = np.zeros_like(sim.pos)
    torque = np.zeros_like(sim.pos)
    diss = np.zeros(8)
    impacts = np.zeros_like(sim._impact_stats)
    spin_books = np.zeros((sim.n, SPIN_COLS))
    state = (sim.pos, sim.vel, sim.omega, sim._vel_est, spin_books, sim.radius,
             sim.inv_mass, sim.inv_inertia, sim.mat_id)  # fmt: skip
    model = (sim._pp, sim._rolling, sim._cohesion, sim._flags, ax, plen,
             sim.overlap_limit, sim.dt, force, torque, diss, sim._impact_class, impacts)  # fmt: skip
    if blocked:
        # the blocked kernel works on the near pairs' own consecutive history rows
        width = near_history_width(sim._rolling, sim.track_energy)
        near_hist = np.zeros((n_near, width))
        gather_near_history(near, n_near, hist, near_hist)
        status = pair_forces_blocked(
            *state, near, n_near, near_hist, *model, *block_buffers()
        )
        scatter_near_history(near, n_near, near_hist, hist)
    else:
        status = pair_forces(*state, near, n_near, hist, *model)
    return status, hist, force, torque, diss, impacts, spin_books


@pytest.mark.parametrize(
    ("rolling", "cohesion", "books", "periodic"),
    [
        ("cdt", 0.0, False, False),
        ("cdt", 0.0, True, False),
        ("epsd", 0.0, True, False),
        ("epsd", 2e4, False, True),
        ("none", 2e4, True, True),
    ],
)
def test_blocked_kernel_is_bit_identical_to_the_reference(
    rolling, cohesion, books, periodic
):
    sim = _packed(rolling, cohesion, books, periodic, seed=3)
    ref = _run(sim, blocked=False)
    got = _run(sim, blocked=True)
    touching = int(np.count_nonzero(ref[1][: sim.n_pairs, LIVE]))
    assert touching > 3 * BLOCK  # several full blocks and a part-filled last one
    assert np.count_nonzero(ref[2]) > 0
    # the springs' energies and accelerations (6-10), the dissipation and the
    # spin books are kept only with the energy books on
    cols = (
        slice(None)
        if books
        else [0, 1, 2, LIVE] + ([3, 4, 5] if rolling == "epsd" else [])
    )
    assert ref[0] == got[0]
    np.testing.assert_array_equal(got[1][:, cols], ref[1][:, cols])
    np.testing.assert_array_equal(got[2], ref[2])  # force
    np.testing.assert_array_equal(got[3], ref[3])  # torque
    if books:
        np.testing.assert_array_equal(got[4], ref[4])
        np.testing.assert_array_equal(got[6], ref[6])
        assert np.count_nonzero(ref[6]) > 0
    np.testing.assert_array_equal(got[5], ref[5])  # impact statistics


@pytest.mark.parametrize("books", [False, True])
def test_part_filled_blocks_are_bit_identical_to_the_reference(books):
    # a few contacts (a small charge) sweep only the lane groups they fill
    sim = _packed("cdt", 0.0, books, False, seed=5)
    for limit in (1, 3, 9, 17, 40, 70, 130):
        ref = _run(sim, blocked=False, limit=limit)
        got = _run(sim, blocked=True, limit=limit)
        assert ref[0] == got[0]
        assert np.count_nonzero(ref[2]) > 0
        np.testing.assert_array_equal(got[2], ref[2])  # force
        np.testing.assert_array_equal(got[3], ref[3])  # torque
        if books:
            np.testing.assert_array_equal(got[4], ref[4])


def test_blocked_kernel_reports_a_too_large_overlap():
    sim = _packed("cdt", 0.0, False, False, seed=5)
    sim.radius[:] *= 1.6  # overlaps far beyond the limit
    ref = _run(sim, blocked=False)
    got = _run(sim, blocked=True)
    assert ref[0][0] != 0
    assert got[0][0] == ref[0][0]
    assert got[0][1] >= 0


@pytest.mark.parametrize(
    ("rolling", "books", "periodic"),
    [("cdt", False, False), ("epsd", False, True), ("none", True, False)],
)
def test_renewed_near_list_equals_one_made_from_the_full_history(
    rolling, books, periodic
):
    """Between rebuilds a near list is made from the last one. The list, its
    history rows and the full history afterwards must equal what writing the
    rows back, listing from the full history and copying the rows out gives."""
    rng = np.random.default_rng(8)
    sim = _packed(rolling, 0.0, books, periodic, seed=9)
    b = sim._buf
    ax, _, plen = sim._periodic_args()
    p = sim.n_pairs
    near = np.zeros((p, 3), dtype=np.int32)
    hist = b.hist.copy()
    # only listed pairs can hold a contact (the force loop visits no other)
    n_near = near_pairs(
        sim.pos, sim.radius, b.pair_i, b.pair_j, p, hist, sim.near_skin, ax, plen, near
    )
    listed = np.zeros(hist.shape[0], dtype=bool)
    listed[near[:n_near, 0]] = True
    hist[~listed, LIVE] = 0.0
    width = near_history_width(sim._rolling, sim.track_energy)
    near_hist = np.zeros((p, width))
    gather_near_history(near, n_near, hist, near_hist)
    # the force loop changed the rows: springs moved, some contacts parted
    near_hist[:n_near] += rng.normal(0.0, 1e-7, (n_near, width))
    parted = rng.random(n_near) < 0.3
    near_hist[:n_near][parted] = 0.0
    # the particles moved by up to half the near reach
    pos = sim.pos + rng.uniform(-0.5, 0.5, sim.pos.shape) * sim.near_skin / np.sqrt(3)

    expect_hist = hist.copy()
    scatter_near_history(near, n_near, near_hist, expect_hist)
    expect_near = np.zeros_like(near)
    n_expect = near_pairs(
        pos, sim.radius, b.pair_i, b.pair_j, p, expect_hist, sim.near_skin, ax, plen,
        expect_near,
    )  # fmt: skip
    expect_rows = np.zeros_like(near_hist)
    gather_near_history(expect_near, n_expect, expect_hist, expect_rows)

    got_hist = hist.copy()
    got_near = np.zeros_like(near)
    got_rows = np.zeros_like(near_hist)
    n_got = renew_near_list(
        pos, sim.radius, b.pair_i, b.pair_j, p, sim.near_skin, ax, plen, near, n_near,
        near_hist, got_hist, got_near, got_rows,
    )  # fmt: skip
    assert n_got == n_expect
    before = set(near[:n_near, 0].tolist())
    after = set(got_near[:n_got, 0].tolist())
    assert after - before  # pairs joined the list
    assert before - after  # and pairs left it
    np.testing.assert_array_equal(got_near[:n_got], expect_near[:n_expect])
    np.testing.assert_array_equal(got_rows[:n_got], expect_rows[:n_expect])
    scatter_near_history(got_near, n_got, got_rows, got_hist)
    np.testing.assert_array_equal(got_hist, expect_hist)
