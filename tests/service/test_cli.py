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
    ],
)
def test_bad_demo_arguments_name_the_field(args, field, capsys):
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
