"""The session's running service for the browser tests (see dashboard_service)."""

import pytest
from dashboard_service import CAMPAIGN, DRUM, MILL, RECORDING, Service


@pytest.fixture(scope="session")
def service(tmp_path_factory):
    """The service with its seeded work submitted (not necessarily finished): ids in
    ``service.seed``. One worker runs the diagnosis, another the simulations and the
    campaign; both stop after the seeded jobs, so whatever a test queues stays queued."""
    s = Service(tmp_path_factory.mktemp("dashboard") / "millcal.db")
    try:
        seed = {"recording": s.post("/recordings", RECORDING)}
        seed["diagnosis"] = s.post("/diagnoses", {"recording_id": seed["recording"],
                                                  "effects": ["cohesion"], "runs_per_dim": 2})  # fmt: skip
        seed["mill"] = s.post("/jobs", {"scenario": MILL})
        seed["drum"] = s.post("/jobs", {"scenario": DRUM})
        seed["campaign"] = s.post("/campaigns", CAMPAIGN)
        s.seed = seed
        s.worker("diagnosis", 1)
        s.worker("simulate,campaign", 3)
        yield s
    finally:
        s.close()
