"""Bad input to ``millcal diagnose`` is refused before any DEM run, with the
field named: values outside their kind's range, a parameter's misspelt field,
output paths that cannot be written, candidate effects that act on nothing."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from dem_core import ConfigError
from service.cli import main
from service.diagnosis import (
    baseline_values,
    default_effects,
    effects_that_fit,
    load_recording,
    plan_experiments,
)

ROOT = Path(__file__).resolve().parents[2]
TINY = json.loads((ROOT / "examples/recordings/tiny_cup.json").read_text())
FAST = json.loads((ROOT / "examples/recordings/p7_twin_template_fast.json").read_text())


def _with(doc: dict, edit) -> dict:
    out = json.loads(json.dumps(doc))
    edit(out)
    return out


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["experiments"][0]["points"][0].update(sigma=math.nan),
         r"`experiments\[0\]\.points\[0\]\.sigma`: .*sigma must be finite"),
        (lambda d: d["experiments"][0]["points"][0].update(value=-5.0),
         r"`points\[0\]\.value`: a bulk density \[kg/m³\] must lie in \(0, inf\)"),
        # a number given as a string, or as true, is refused, not read as a number
        (lambda d: d["experiments"][0]["points"][0].update(value="2100"),
         r"`experiments\[0\]\.points\[0\]\.value`: Input should be a valid number"),
        (lambda d: d["experiments"][0]["points"][0].update(value=True),
         r"`experiments\[0\]\.points\[0\]\.value`: Input should be a valid number"),
        (lambda d: d["parameters"][0].update(lower="0.2"),
         r"`parameters\[0\]\.lower`: Input should be a valid number"),
        (lambda d: d["experiments"][0]["points"][0].update(conditions={"fill": "0.5"}),
         r"`experiments\[0\]\.points\[0\]\.conditions\.fill`: Input should be a valid number"),
    ],
)  # fmt: skip
def test_values_outside_their_range_are_refused(edit, message):
    with pytest.raises(Exception, match=message):
        load_recording(_with(TINY, edit))


def test_an_angle_of_repose_lies_between_0_and_90_degrees():
    def steep(d: dict) -> None:
        drum = next(e for e in d["experiments"] if e["kind"] == "drum_aor")
        drum["points"][0]["value"] = 95.0

    doc = json.loads((ROOT / "examples/recordings/drum_only_template.json").read_text())
    with pytest.raises(
        Exception, match=r"an angle of repose \[deg\] must lie in \(0, 90\)"
    ):
        load_recording(_with(doc, steep))


def test_a_misspelt_field_of_a_parameter_names_the_parameter():
    def typo(d: dict) -> None:
        d["parameters"][0]["fields"] = ["particle.material.densty"]

    with pytest.raises(ConfigError) as exc:
        plan_experiments(load_recording(_with(TINY, typo)), {})
    text = str(exc.value)
    assert text.startswith("`parameters[0].fields[0]`: 'particle.material.densty'")
    assert "`particle.material` has no field 'densty'" in text
    assert "density" in text  # the fields it has


def test_a_baseline_of_another_schema_is_named_as_such():
    with pytest.raises(
        ConfigError, match=r"`baseline\.schema`: .*'millcal\.calibrated/1'"
    ):
        baseline_values({"schema": "millcal.campaign/1", "parameters": {}})
    with pytest.raises(ConfigError, match=r"'millcal\.calibrated/1' document"):
        baseline_values({"name": "no schema"})
    assert baseline_values({"schema": "millcal.calibrated/1",
                            "parameters": {"a": {"value": 2.0}}}) == {"a": 2.0}  # fmt: skip


def test_powder_effects_are_left_out_of_a_mill_of_balls_alone():
    def mill_only(d: dict) -> None:
        d["experiments"] = [e for e in d["experiments"] if e["kind"] == "mill_power"]
        d["parameters"] = [
            p for p in d["parameters"] if p["name"] == "ball_restitution"
        ]

    rec = load_recording(_with(FAST, mill_only))
    kept, left_out = effects_that_fit(rec, default_effects(rec))
    # the still air drags on the balls too; the losses act on the power
    assert set(kept) == {"drive_losses", "air_drag"}
    for name in ("cohesion", "wall_friction", "size_distribution"):
        assert name not in kept
        assert "changes none of these experiments' set-ups" in left_out[name]


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["-o", "/no/such/folder/r.json"], "`-o/--output`: no such folder '/no/such/folder'"),
        (["--html", "."], "`--html`: '.' is a folder"),
        (["--effects", ""], "`--effects`: give comma-separated effect names"),
        (["--effects", "cohesion,,air_drag"], "`--effects`: give comma-separated"),
        (["--effects", "drive_losses"],
         r"`effects`: none of \['drive_losses'\] acts on this recording's experiments"),
    ],
)  # fmt: skip
def test_diagnose_refuses_what_it_could_not_finish_before_any_run(
    flags, message, tmp_path, capsys
):
    src = tmp_path / "r.json"
    src.write_text(json.dumps(TINY))
    cache = tmp_path / "cache"
    with pytest.raises(SystemExit) as exc:
        main(["diagnose", str(src), "--cache", str(cache), "--quiet", *flags])
    assert exc.value.code == 2
    assert message.replace("\\", "") in capsys.readouterr().err or pytest.fail(
        capsys.readouterr().err
    )
    assert not cache.exists() or not any(cache.iterdir())  # nothing was run


def test_a_cache_that_is_a_file_is_refused(tmp_path, capsys):
    src = tmp_path / "r.json"
    src.write_text(json.dumps(TINY))
    with pytest.raises(SystemExit) as exc:
        main(["diagnose", str(src), "--cache", str(src)])
    assert exc.value.code == 2
    assert "`--cache`:" in capsys.readouterr().err


def test_spaces_around_effect_names_are_ignored(tmp_path, capsys):
    from service.cli import _effect_names

    assert _effect_names("cohesion, air_drag ") == ("cohesion", "air_drag")
    assert _effect_names(None) is None


def test_a_fitting_baseline_that_the_recordings_do_not_pin_down_is_named(tmp_path):
    """A pour that does not respond to the particle density (a stand-in for the
    DEM whose value is the same at every density) fits at any density: the
    verdict is `none`, and it says the density is undetermined."""
    from service.diagnosis import DiagnosisOptions, run_diagnosis

    def indifferent(jobs, done):
        for k, (_, cfg, obs) in enumerate(jobs):
            done(k, {name: 2000.0 + (cfg.get("seed", 0) % 7) for name in obs})

    opts = DiagnosisOptions(runs_per_dim=4, effects=(), refine_rounds=0,
                            cache_dir=str(tmp_path))  # fmt: skip
    rep = run_diagnosis(TINY, options=opts, execute=indifferent)
    v = rep["verdict"]
    assert v["effect"] == "none"
    assert v["undetermined"] == ["particle_density"]
    assert "the recordings leave particle_density undetermined" in v["summary"]
    assert "of [3e+03, 5e+03]" in v["summary"]


def test_a_twin_is_refused_before_any_run_where_its_runs_would_fail():
    from service.twin import make_recording

    def shallow(d: dict) -> None:
        d["experiments"][0]["points"][0]["conditions"]["cylinder_height"] = 0.004

    def never(jobs, done):
        raise AssertionError("no run should start")

    theta = {"particle_density": 4000.0}
    with pytest.raises(ConfigError, match=r"`theta\.particle_density`: a value in"):
        make_recording(TINY, {"particle_density": 9000.0}, execute=never)
    with pytest.raises(ConfigError, match=r"`effect`: 'gremlins' is neither"):
        make_recording(TINY, theta, "gremlins", execute=never)
    with pytest.raises(
        ConfigError, match=r"`experiments\[0\]` \(bulk\), cylinder_height = 0\.004: "
    ):
        make_recording(_with(TINY, shallow), theta, execute=never)
