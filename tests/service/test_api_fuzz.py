"""Property-based fuzzing of the API against its OpenAPI schema: no input makes a
server error, and every answer fits the schema."""

import tempfile
from pathlib import Path

import pytest

schemathesis = pytest.importorskip("schemathesis")

from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.checks import not_a_server_error, response_schema_conformance  # noqa: E402

from service.app import create_app  # noqa: E402

TOKEN = "fuzz"
# the schema is read at import, so the app is made here; the directory goes with
# the test process
_DB_DIR = tempfile.TemporaryDirectory(prefix="millcal-fuzz-")
APP = create_app(Path(_DB_DIR.name) / "f.db", token=TOKEN)
schema = schemathesis.openapi.from_asgi("/api/v1/openapi.json", APP)


@schema.parametrize()
@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_input_makes_a_server_error(case):
    case.headers = {**(case.headers or {}), "Authorization": f"Bearer {TOKEN}"}
    case.call_and_validate(checks=[not_a_server_error, response_schema_conformance])
