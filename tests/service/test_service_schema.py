"""Property-based testing of the HTTP API against its OpenAPI schema (schemathesis):
no input makes the service answer 500, and every answer fits the schema."""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import positive_data_acceptance
from service_helpers import PAPER_ROBOTS

from socm.service import FleetStore, create_app


@pytest.fixture(scope="module")
def served(tmp_path_factory, paper_file):
    root = tmp_path_factory.mktemp("schema")
    store = FleetStore(f"sqlite:///{root / 'fleet.db'}")
    token = store.open(paper_file.read_bytes(), "paper.npz")
    app = create_app(store, sweep_every=3600)
    yield app, token
    store.close()


@pytest.fixture(scope="module")
def api_schema(served):
    app, _ = served
    return schemathesis.openapi.from_asgi("/openapi.json", app)


schema = schemathesis.pytest.from_fixture("api_schema")


@pytest.mark.slow
@schema.parametrize()
@settings(max_examples=50, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_input_breaks_the_service_or_its_schema(case, served):
    _, token = served
    if case.path == "/events":  # a followed stream never ends: read up to the newest
        case.query = {**(case.query or {}), "follow": "false"}
    # Schema-valid requests may still be refused: a task or feature name the model does
    # not know, or two kinds of query at once, which no JSON Schema can say.
    # A real token where the case sends one (so it gets past authentication); none where
    # the case is one without the required header (it must be refused).
    sent = {key.lower() for key in case.headers or {}}
    auth = {"Authorization": f"Bearer {token}"} if "authorization" in sent else {}
    case.call_and_validate(headers=auth, excluded_checks=[positive_data_acceptance])


def test_the_schema_documents_every_resource(served):
    app, _ = served
    paths = set(app.openapi()["paths"])
    assert {"/health", "/robots", "/robots/{name}", "/robots/{name}/state", "/tasks",
            "/tasks/{task_id}", "/tasks/{task_id}/start", "/tasks/{task_id}/complete",
            "/tasks/{task_id}/fail", "/tasks/{task_id}/cancel", "/events", "/model"} <= paths
    assert PAPER_ROBOTS  # the fleet the fuzzing runs against
