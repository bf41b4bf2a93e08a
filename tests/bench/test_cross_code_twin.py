"""The LIGGGHTS input that the cross-code twin writes: per-type pair tables
and the drum's meshes (LIGGGHTS itself is not needed)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from dem_core.materials import Interaction, Material

ROOT = Path(__file__).resolve().parents[2]


def _twin():
    sys.path.insert(0, str(ROOT / "bench"))
    spec = importlib.util.spec_from_file_location(
        "cross_code_twin", ROOT / "bench" / "diagnosis" / "cross_code_twin.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _line(block: str, key: str) -> list[float]:
    """The values of one ``property/global`` fix (after its style and count)."""
    words = next(x for x in block.splitlines() if f" {key} " in x).split()
    at = words.index(key) + 1
    skip = 2 if words[at] == "peratomtypepair" else 1
    return [float(v) for v in words[at + skip :]]


def test_each_wall_type_gets_its_own_pair_parameters():
    twin = _twin()
    powder = Material("powder", 1e7, 0.3, 4000.0)
    steel = Material("steel", 2e11, 0.3, 7800.0)
    glass = Material("glass", 6.3e10, 0.24, 2500.0)
    pp = Interaction(0.5, 0.6, 0.05)
    shell = Interaction(0.4, 0.7, 0.08)
    caps = Interaction(0.6, 0.3, 0.1)
    block = twin.materials_block(powder, pp, [(steel, shell), (glass, caps)], "cdt")
    assert "peratomtypepair 3" in block
    friction = np.array(_line(block, "coefficientFriction")).reshape(3, 3)
    assert friction[0, 0] == 0.6
    assert friction[0, 1] == friction[1, 0] == 0.7
    assert friction[0, 2] == friction[2, 0] == 0.3
    restitution = np.array(_line(block, "coefficientRestitution")).reshape(3, 3)
    assert restitution[0, 2] == restitution[2, 0] == 0.6
    modulus = _line(block, "youngsModulus")
    assert modulus == [1e7, 2e11, 6.3e10]
    assert "cohesionEnergyDensity" not in block


def test_a_cohesive_pair_writes_the_cohesion_table():
    twin = _twin()
    powder = Material("powder", 1e7, 0.3, 4000.0)
    steel = Material("steel", 2e11, 0.3, 7800.0)
    pp = Interaction(0.5, 0.6, 0.05, cohesion_energy_density=1e5)
    pw = Interaction(0.4, 0.7, 0.08, cohesion_energy_density=5e4)
    block = twin.materials_block(powder, pp, [(steel, pw)], "cdt")
    table = np.array(_line(block, "cohesionEnergyDensity")).reshape(2, 2)
    assert table[0, 0] == 1e5
    assert table[0, 1] == table[1, 0] == 5e4


def test_the_shell_of_a_periodic_slice_reaches_past_the_box(tmp_path):
    twin = _twin()
    twin.write_walled_drum(tmp_path, 0.025, 0.012, segments=12, overhang=0.006)
    ys = [
        float(x.split()[2])
        for x in (tmp_path / "shell.stl").read_text().splitlines()
        if x.strip().startswith("vertex")
    ]
    assert min(ys) == -0.006
    assert max(ys) == 0.018
    caps = [
        float(x.split()[2])
        for x in (tmp_path / "caps.stl").read_text().splitlines()
        if x.strip().startswith("vertex")
    ]
    assert set(caps) == {0.0, 0.012}


@pytest.mark.slow  # a long physics check: `make test-all`
def test_a_two_bowl_mill_turns_each_bowl_and_sums_their_power(tmp_path, monkeypatch):
    """The LIGGGHTS mill of a two-bowl config: one mesh per bowl at its own
    orbit position, each turned about the sun axis and then its own, and the
    recorded power the sum of both bowls' (LIGGGHTS replaced by a stand-in that
    writes what LIGGGHTS would)."""
    _twin()  # puts bench/ on the path
    import cross_code

    from dem_core.scenarios import load_config

    cfg = load_config({"scenario": "planetary_mill", "bowls": 2, "n_balls": 3,
                       "warmup_revolutions": 0.5, "measure_revolutions": 0.5})  # fmt: skip
    seen = {}

    def fake_liggghts(work, script):
        seen["script"] = script
        n = round(cfg.measure_revolutions * cfg.series_points_per_revolution)
        rows = [f"{k} {3.0 + k % 2} 1.0 2.0" for k in range(n)]
        (work / "power.txt").write_text("# step P P0 P1\n" + "\n".join(rows) + "\n")
        atoms = "\n".join(f"{i + 1} 0 0 0 0 0 0" for i in range(2 * cfg.n_balls))
        for step in (0, 10):
            (work / f"dump.{step}.txt").write_text(
                f"ITEM: ATOMS id x y z vx vy vz\n{atoms}\n"
            )
        return "", 1.0

    monkeypatch.setattr(cross_code, "run_liggghts", fake_liggghts)
    out = cross_code.mill_in_liggghts(cfg, 1e-5, tmp_path / "mill")
    script = seen["script"]
    r = cfg.orbit_radius
    assert "n_meshes 2 meshes bowl0 bowl1" in script
    assert f"reference_point {r} 0.0 " in script
    assert f"reference_point {-r} " in script
    for b in (0, 1):
        assert f"fix sun{b} all move/mesh mesh bowl{b} rotate origin 0. 0. 0." in script
        assert f"fix own{b} all move/mesh mesh bowl{b} rotate origin" in script
        assert (tmp_path / "mill" / f"bowl{b}.stl").exists()
    assert "variable P equal v_P0+v_P1" in script
    assert out["power_of_each_bowl_w"] == [1.0, 2.0]
    assert out["power_w"] == 3.5


def test_each_case_gets_noise_of_its_own(monkeypatch):
    """Two cases' new values get different noise draws unless one seed is given
    (LIGGGHTS replaced by a stand-in that returns the same value for every run)."""
    import json

    twin = _twin()
    monkeypatch.setitem(
        twin.RUNNERS, "bulk_density", lambda spec, tag: {"liggghts": 2000.0}
    )
    template = json.loads(
        (ROOT / "examples/recordings/p7_twin_template_known_density.json").read_text()
    )
    theta = {"sliding_friction": 0.5, "rolling_friction": 0.08, "ball_restitution": 0.7}

    def pour(label: str, seed: int | None = None) -> list[float]:
        answer = {"label": label, "effect": None, "phi": [], "theta": theta}
        doc, rows = twin.remake(template, answer, template, ["pour"], seed)
        assert [r["liggghts"] for r in rows] == [2000.0, 2000.0]
        (cup,) = [e for e in doc["experiments"] if e["id"] == "pour"]
        assert [p["value"] for p in cup["points"]] == [r["recorded"] for r in rows]
        return [r["recorded"] for r in rows]

    assert pour("null-00") == pour("null-00")
    assert pour("null-00") != pour("null-01")
    assert pour("null-00", 7) == pour("null-01", 7)


def test_drive_losses_are_added_to_the_other_codes_mill_power(monkeypatch):
    """A hidden effect of the instrument is added to LIGGGHTS' charge power at
    each disk speed, P + a ω + b ω² (LIGGGHTS replaced by a stand-in that
    draws 1 W at every speed)."""
    import json
    import math

    twin = _twin()
    monkeypatch.setitem(twin.RUNNERS, "mill_power", lambda spec, tag: {"liggghts": 1.0})
    template = json.loads(
        (ROOT / "examples/recordings/p7_twin_template_known_density.json").read_text()
    )
    theta = {"sliding_friction": 0.5, "rolling_friction": 0.08, "ball_restitution": 0.7}
    a, b = 0.01, 1e-4
    answer = {"label": "drive_losses-x", "effect": "drive_losses", "phi": [a, b],
              "theta": theta}  # fmt: skip
    doc, rows = twin.remake(template, answer, template, ["mill"], seed=3)
    (mill,) = [e for e in template["experiments"] if e["id"] == "mill"]
    for row, pt in zip(rows, mill["points"], strict=True):
        w = 2.0 * math.pi * pt["conditions"]["disk_rpm"] / 60.0
        assert math.isclose(row["observed"], 1.0 + a * w + b * w**2, rel_tol=1e-12)
        assert abs(row["recorded"] - row["observed"]) < 6.0 * pt["sigma"]
    (made,) = [e for e in doc["experiments"] if e["id"] == "mill"]
    assert [p["value"] for p in made["points"]] == [r["recorded"] for r in rows]
