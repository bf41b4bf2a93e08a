"""docker/: the compose file parses and uses the image's own commands; the image
installs the way the README does."""

from pathlib import Path

import yaml

DOCKER = Path(__file__).resolve().parents[2] / "docker"


def test_compose_file_parses_and_names_the_services():
    spec = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    assert {"api", "worker", "scheduler", "dask-worker"} <= set(spec["services"])
    assert spec["services"]["api"]["command"][:2] == ["millcal", "serve"]
    assert "millcal-data" in spec["volumes"]
    for svc in spec["services"].values():
        for vol in svc.get("volumes", []):
            assert vol.split(":")[0] in spec["volumes"]


def test_dockerfile_installs_like_the_readme_and_warms_the_numba_cache():
    text = (DOCKER / "Dockerfile").read_text()
    assert "make setup" in text
    assert "millcal simulate" in text
    assert text.strip().splitlines()[-1].startswith("CMD")
