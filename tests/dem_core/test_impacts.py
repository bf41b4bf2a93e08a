"""Impact statistics: contact starts counted once, with ½ m* v_n² as their energy."""

import math

import numpy as np
import pytest

from dem_core import (
    ConfigError,
    ContactModel,
    Interaction,
    Material,
    Particles,
    Plane,
    Simulation,
    impact_bin_edges,
)

STEEL = Material("steel", 2e11, 0.3, 7800.0)
WALL = Material("wall", math.inf, 0.3, 1.0)
INTER = {
    ("steel", "steel"): Interaction(0.9, 0.3, 0.0),
    ("steel", "wall"): Interaction(0.9, 0.3, 0.0),
}
CLASSES = {("steel", "steel"): "ball-ball", ("steel", "wall"): "ball-wall"}
R = 0.0075


def make(pos, vel, walls=(), gravity=(0.0, 0.0, 0.0)):
    return Simulation(
        Particles(np.array(pos, float), np.full(len(pos), R), "steel", velocity=np.array(vel, float)),
        [STEEL, WALL], INTER, list(walls), model=ContactModel(rolling="none"),
        gravity=gravity, dt="auto", impact_speed=3.0, impact_classes=CLASSES,
    )  # fmt: skip


def test_head_on_pair_books_one_impact_with_reduced_mass_energy():
    v = 2.0
    sim = make([[-R - 1e-5, 0, 0], [R + 1e-5, 0, 0]], [[v / 2, 0, 0], [-v / 2, 0, 0]])
    sim.run(2e-4)
    stats = sim.impacts()
    assert stats["ball-ball"].count == 1
    assert stats["ball-wall"].count == 0
    m = sim.mass[0]
    expected = 0.5 * (m / 2) * v**2
    assert stats["ball-ball"].energy_sum == pytest.approx(expected, rel=1e-3)
    assert stats["ball-ball"].mean_approach_speed == pytest.approx(v, rel=1e-3)
    edges = impact_bin_edges()
    b = int(np.searchsorted(edges, expected, side="right")) - 1
    assert stats["ball-ball"].histogram[b] == 1
    assert stats["ball-ball"].histogram.sum() == 1


def test_bouncing_ball_counts_each_bounce_against_the_wall():
    floor = Plane((0, 0, 0), (0, 0, 1), "wall", name="floor")
    sim = make([[0, 0, 0.02]], [[0, 0, 0]], [floor], gravity=(0, 0, -9.81))
    t_fall = math.sqrt(2 * (0.02 - R) / 9.81)
    sim.run(t_fall * 1.5)  # one bounce; e = 0.9: the ball rises to 0.81 of its drop
    stats = sim.impacts()["ball-wall"]
    assert stats.count == 1
    v = math.sqrt(2 * 9.81 * (0.02 - R))
    assert stats.energy_sum == pytest.approx(0.5 * sim.mass[0] * v**2, rel=1e-2)
    sim.reset_impacts()
    assert sim.impacts()["ball-wall"].count == 0


def test_contacts_present_at_the_start_are_not_impacts():
    sim = make([[-R + 1e-7, 0, 0], [R - 1e-7, 0, 0]], [[0, 0, 0], [0, 0, 0]])
    sim.run(1e-4)
    assert len(sim.contacts()) == 0  # pushed apart
    assert sim.impacts()["ball-ball"].count == 0


def test_unknown_material_in_impact_classes_is_refused():
    with pytest.raises(ConfigError, match="unknown material 'glass'"):
        Simulation(
            Particles(np.zeros((1, 3)), np.array([R]), "steel"), [STEEL, WALL], INTER,
            impact_classes={("steel", "glass"): "x"},
        )  # fmt: skip
