"""schemathesis against the OpenAPI schema, in-process: no 5xx, answers conform to the schema."""

from __future__ import annotations

import tempfile
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from burden.service.app import create_app
from burden.service.config import Settings

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]
DATABASE = tempfile.TemporaryDirectory(prefix="burden-fuzz-")  # removed when the test process ends

# schemathesis calls the app as Starlette's test client does, under the name "testserver".
schema = schemathesis.openapi.from_asgi("/openapi.json", create_app(
    Settings(db=str(Path(DATABASE.name) / "burden.db"), snapshot_every=5, allowed_hosts=["testserver"])))


@schema.parametrize()
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_errors_and_no_schema_violations(case):
    case.call_and_validate(checks=CHECKS)
