"""Verlet pair list from the hierarchical grid versus an O(N²) brute-force search.

The list must hold every pair closer than r_i + r_j + skin when it is built
(Ogarko & Luding 2012 grid, README "Neighbour search"), each pair once, and,
between rebuilds, every touching pair (half-skin rebuild criterion).
"""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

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
from dem_core.neighbors import brute_force_pairs

MAT = Material("grain", 1e7, 0.3, 2500)
INTER = {("grain", "grain"): Interaction(0.5, 0.3)}


def make_sim(pos, radius, vel=None, periodic=None, skin=None, **kw):
    return Simulation(
        Particles(pos, radius, "grain", velocity=vel),
        [MAT],
        INTER,
        model=ContactModel(rolling="none"),
        gravity=(0.0, 0.0, 0.0),
        dt="auto",
        impact_speed=2.0,
        skin=skin,
        periodic=periodic,
        **kw,
    )


def engine_pairs(sim):
    i, j = sim.pairs()
    keys = [(min(a, b), max(a, b)) for a, b in zip(i.tolist(), j.tolist(), strict=True)]
    assert len(set(keys)) == len(keys), "a pair is listed twice"
    assert all(a != b for a, b in keys), "a particle is paired with itself"
    return set(keys)


def near_list_pairs(sim):
    """The pairs of the near list the force loop visits (white-box)."""
    b = sim._buf
    k = b.near[: int(b.counts[5]), 0]
    i, j = b.pair_i[k].tolist(), b.pair_j[k].tolist()
    return {(min(a, c), max(a, c)) for a, c in zip(i, j, strict=True)}


def reference_pairs(sim, extra):
    if sim.periodic is None:
        return brute_force_pairs(sim.pos, sim.radius, extra)
    p = sim.periodic
    return brute_force_pairs(sim.pos, sim.radius, extra, p.axis, p.length)


def min_image(d, periodic):
    if periodic is not None:
        L = periodic.length
        d[..., periodic.axis] -= L * np.floor(d[..., periodic.axis] / L + 0.5)
    return d


def thin_out(pos, radius, periodic, max_overlap=0.3):
    """Greedily drop particles overlapping a kept one by more than
    ``max_overlap`` × the smaller radius (the engine rejects blown-up overlaps)."""
    keep = []
    for i in range(len(radius)):
        if keep:
            d = min_image(pos[keep] - pos[i], periodic)
            dist = np.sqrt(np.einsum("ij,ij->i", d, d))
            rk = radius[keep]
            if np.any(rk + radius[i] - dist > max_overlap * np.minimum(rk, radius[i])):
                continue
        keep.append(i)
    return np.array(keep)


@st.composite
def configurations(draw, max_n=64):
    """Random (positions, radii, periodic, skin): monodisperse, bidisperse
    15 mm / 2 mm, or continuous 1-15 mm radii; light overlaps allowed."""
    n = draw(st.integers(max_n // 4, max_n))
    kind = draw(st.sampled_from(["mono", "bi", "continuous"]))
    seed = draw(st.integers(0, 2**32 - 1))
    phi = draw(st.floats(0.05, 0.45))
    axis = draw(st.sampled_from([None, 0, 1, 2]))
    skin_factor = draw(st.sampled_from([None, 0.05, 0.4, 1.0, 2.5]))
    rng = np.random.default_rng(seed)
    if kind == "mono":
        radius = np.full(n, 2e-3)
    elif kind == "bi":
        radius = np.where(rng.random(n) < 0.2, 15e-3, 2e-3)
    else:
        radius = np.exp(rng.uniform(math.log(1e-3), math.log(15e-3), n))
    side = (np.sum(4 / 3 * np.pi * radius**3) / phi) ** (1 / 3)
    skin = None if skin_factor is None else skin_factor * float(radius.min())
    periodic = None
    if axis is not None:
        cut = 2 * float(radius.max()) + (0.4 * radius.min() if skin is None else skin)
        side = max(side, 2.0 * cut * 1.001)
        periodic = Periodic(axis, -0.3 * side, 0.7 * side)
    pos = rng.uniform(-0.3 * side, 0.7 * side, (n, 3))
    if periodic is not None:  # some start outside the periodic cell
        pos[:, axis] += side * rng.integers(-1, 2, n)
    keep = thin_out(pos, radius, periodic)
    return pos[keep], radius[keep], periodic, skin


@given(configurations(), st.booleans())
def test_pair_list_equals_brute_force(cfg, hierarchical):
    """Freshly built list == all pairs within r_i + r_j + skin (any size mix,
    with or without a periodic axis, hierarchical or single grid)."""
    pos, radius, periodic, skin = cfg
    sim = make_sim(
        pos, radius, periodic=periodic, skin=skin, hierarchical_grid=hierarchical
    )
    assert engine_pairs(sim) == reference_pairs(sim, sim.skin)


@pytest.mark.parametrize(
    "case", ["mono-2000", "bidisperse-15mm-2mm", "periodic-x", "periodic-z-bidisperse"]
)
def test_pair_list_equals_brute_force_large(case):
    """Fixed larger packings (insert_random, up to 2000 particles, 1:7.5 radius
    ratio) against the brute-force list."""
    periodic = None
    if case == "mono-2000":
        radius = np.full(2000, 1e-3)
        region = BoxRegion((0, 0, 0), (0.032, 0.032, 0.032))
    elif case == "bidisperse-15mm-2mm":
        radius = np.concatenate([np.full(16, 15e-3), np.full(1800, 2e-3)])
        region = BoxRegion((0, 0, 0), (0.1, 0.1, 0.1))
    elif case == "periodic-x":
        radius = np.full(1200, 1e-3)
        region = BoxRegion((0, 0, 0), (0.02, 0.03, 0.03))
        periodic = Periodic(0, 0.0, 0.02)
    else:
        radius = np.concatenate([np.full(12, 15e-3), np.full(1200, 2e-3)])
        region = BoxRegion((0, 0, 0), (0.1, 0.1, 0.07))
        periodic = Periodic(2, 0.0, 0.07)
    ax = -1 if periodic is None else periodic.axis
    period = None if periodic is None else (periodic.lo, periodic.hi)
    pos = insert_random(region, radius, rng=7, periodic_axis=ax, period=period)
    sim = make_sim(pos, radius, periodic=periodic, skin=float(radius.min()))
    got = engine_pairs(sim)
    assert got == reference_pairs(sim, sim.skin)
    assert len(got) > len(radius) // 2  # dense enough to mean something


@given(configurations(max_n=40), st.integers(0, 2**32 - 1), st.sampled_from([0, 7]))
def test_no_missed_contacts_while_moving(cfg, seed, sort_every):
    """Particles flying about at up to 3 m/s: after every step every touching
    pair (closer than r_i + r_j) is in the list and in the near list that the
    force loop visits (also with the rows reordered every 7 steps), and right
    after each rebuild in a step the list equals the brute-force list at the
    current positions."""
    pos, radius, periodic, skin = cfg
    rng = np.random.default_rng(seed)
    vel = rng.uniform(-3.0, 3.0, (len(radius), 3))
    sim = make_sim(
        pos, radius, vel=vel, periodic=periodic, skin=skin, sort_every=sort_every
    )
    rebuilds = sim.n_rebuilds
    for _ in range(150):
        sim.run(steps=1)
        listed = engine_pairs(sim)
        touching = reference_pairs(sim, 0.0)
        assert touching <= listed
        assert touching <= near_list_pairs(sim)
        if sim.n_rebuilds != rebuilds and not sort_every:
            # (a reorder rebuilds before the step, so only without sorting
            # is a new list known to be built at the current positions)
            rebuilds = sim.n_rebuilds
            assert listed == reference_pairs(sim, sim.skin)


def test_rebuilds_happen_and_keep_contacts():
    """A dense random gas run long enough for many rebuilds never loses a contact."""
    radius = np.full(300, 1e-3)
    pos = insert_random(BoxRegion((0, 0, 0), (0.02, 0.02, 0.02)), radius, rng=11)
    vel = np.random.default_rng(11).normal(0.0, 1.0, (300, 3))
    sim = make_sim(pos, radius, vel=vel)
    start = sim.n_rebuilds
    for _ in range(30):
        sim.run(steps=20)
        assert reference_pairs(sim, 0.0) <= engine_pairs(sim)
    assert sim.n_rebuilds - start >= 5
