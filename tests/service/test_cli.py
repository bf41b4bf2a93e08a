"""The ``millcal`` command line."""

import json

import pytest

from service.cli import main


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["demo", "--particles", "0"], "--particles"),
        (["demo", "--rpm", "-3"], "--rpm"),
        (["demo", "--seconds", "0"], "--seconds"),
        (["serve", "--max-steps", "0"], "--max-steps must be in [1, 1e+11]; got 0"),
        (["worker", "--wall-time", "0.5"], "--wall-time must be in [1, 2.592e+06]"),
    ],
)
def test_bad_arguments_name_the_flag_and_its_range(args, field, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert field in capsys.readouterr().err


def test_overfull_demo_is_refused_with_the_reason(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--particles", "9000", "--seconds", "0.01"])
    assert exc.value.code == 2
    assert "could place only" in capsys.readouterr().err


def test_demo_prints_progress_and_an_energy_balance(capsys):
    assert main(["demo", "--particles", "60", "--seconds", "0.02"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    final = json.loads(lines[-1])
    assert set(final["energy"]["dissipation"]) >= {
        "normal_damping",
        "sliding",
        "rolling",
    }
    assert json.loads(lines[1])["steps"] > 0


def test_simulate_writes_the_result_and_json_progress(tmp_path, capsys):
    cfg = tmp_path / "mill.json"
    cfg.write_text(
        json.dumps({"scenario": "planetary_mill", "warmup_revolutions": 0.2})
    )
    out = tmp_path / "result.json"
    code = main(
        ["simulate", str(cfg), "--set", "measure_revolutions=0.3", "-o", str(out)]
    )
    assert code == 0
    result = json.loads(out.read_text())
    assert result["scenario"] == "planetary_mill"
    assert result["config"]["measure_revolutions"] == 0.3
    assert result["power_w"] > 0.0
    progress = [json.loads(x) for x in capsys.readouterr().err.strip().splitlines()]
    assert progress[0]["progress"]["phase"] == "warmup"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["simulate", "drum_aor", "--set", "fill_fraction=0.9"],
            "`fill_fraction` must be in (0, 0.7]",
        ),
        (
            ["simulate", "drum_aor", "--set", "particle.size.diamter=1"],
            "unknown field 'diamter'",
        ),
        (["simulate", "nosuch.json"], "no such scenario file"),
        (
            ["simulate", "planetary_mill", "--set", "time_step.dt=1.01e-4"],
            "Two honest ways out",
        ),
    ],
)
def test_simulate_refuses_bad_configs_naming_the_field(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["worker", "--lease", "0"], "--lease must be in [1, 3600]"),
        (["worker", "--executor", "dask"], "--scheduler tcp://host:port is required"),
        (["serve", "--port", "0"], "--port must be in [1, 65535]"),
        (["serve", "--workers", "-1"], "--workers must be in [0, 256]"),
        (["serve", "--api-processes", "0"], "--api-processes must be in [1, 64]"),
        (
            ["calibrate", "x.json", "-o", "y.json", "--workers", "0"],
            "--workers must be in [1, 1024]",
        ),
    ],
)
def test_service_commands_refuse_bad_flags(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_worker_command_runs_and_exits_when_idle(tmp_path, monkeypatch):
    # the worker lowers its own CPU priority; in-process that would slow every
    # later test of the run
    niced = []
    monkeypatch.setattr("service.worker.os.nice", niced.append)
    assert main(["worker", "--db", str(tmp_path / "w.db"), "--idle-exit", "0.5"]) == 0
    assert niced == [10]
