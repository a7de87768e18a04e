"""Property-based testing of the HTTP API against its OpenAPI schema (schemathesis):
no input makes the service answer 500, and every answer fits the schema."""

from __future__ import annotations

from typing import Any
from urllib.parse import quote

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.checks import positive_data_acceptance
from service_helpers import PAPER_ROBOTS

import socm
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
# derandomize: the same cases on every run (a failure is then one to reproduce, not a
# draw of the day's)
@settings(max_examples=50, deadline=None, suppress_health_check=list(HealthCheck),
          derandomize=True)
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


def _queries(model: socm.SOCM) -> st.SearchStrategy[dict[str, Any]]:
    """One valid query of the model's catalogue: what no JSON Schema can say (its task
    and feature names), so that generated submissions reach dispatch."""
    scenario = model.scenario_
    features = st.lists(st.sampled_from(list(scenario.feature_names)), min_size=1,
                        max_size=4, unique=True)
    return st.one_of(st.builds(lambda t: {"task": t}, st.sampled_from(list(scenario.task_ids))),
                     st.builds(lambda f: {"requires": f}, features),
                     st.builds(lambda f: {"cue": f}, features))


@pytest.mark.slow
def test_generated_submissions_go_through_dispatch_cancel_and_completion(served, paper):
    """schemathesis's bodies for POST /tasks, with a query of the catalogue in each:
    most are taken, and each taken one is dispatched or queued, then completed or
    canceled, every answer fitting the schema."""
    app, token = served
    auth = {"Authorization": f"Bearer {token}"}
    operation = schemathesis.openapi.from_asgi("/openapi.json", app)["/tasks"]["POST"]
    seen: list[str] = []
    with TestClient(app) as http:
        @given(case=operation.as_strategy(), query=_queries(paper),
               policy=st.sampled_from(["allocate", "coalition"]), end=st.booleans())
        @settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck),
                  derandomize=True)
        def submit(case, query, policy, end):
            for name in PAPER_ROBOTS:  # every robot free again, to take the next task
                assert http.put(f"/robots/{quote(name)}/state", headers=auth,
                                json={"status": "idle"}).status_code == 200
            body = {k: v for k, v in (case.body or {}).items()
                    if k not in ("task", "symbol", "requires", "cue", "request_id",
                                 "unix_millis_earliest_start_time")}
            case.body = {**body, **query, "policy": policy}
            response = case.call(headers=auth)
            case.validate_response(response, excluded_checks=[positive_data_acceptance])
            if response.status_code != 201:
                seen.append(f"refused {response.json()['code']}")
                return
            task = response.json()
            path = f"/tasks/{task['booking']['id']}"
            if task["status"] == "dispatched" and end:
                done = http.post(f"{path}/complete", headers=auth)
                assert done.status_code == 200 and done.json()["status"] == "completed"
                seen.append("completed")
            else:
                gone = http.post(f"{path}/cancel", headers=auth)
                assert gone.status_code == 200 and gone.json()["status"] == "canceled"
                seen.append(f"canceled {task['status']}")

        submit()
    taken = [s for s in seen if not s.startswith("refused")]
    assert len(taken) >= 0.5 * len(seen), seen  # most reach dispatch
    assert "completed" in seen and "canceled dispatched" in seen, seen
    assert http.get("/robots", headers=auth).status_code == 200


def test_operations_are_named_for_what_they_do(served):
    app, _ = served
    ids = [op["operationId"] for ops in app.openapi()["paths"].values() for op in ops.values()]
    assert len(ids) == len(set(ids))
    assert {"submit_task", "list_tasks", "get_task", "cancel_task", "complete_task",
            "register_robot", "report_state", "read_events", "ask_the_map", "health"} <= set(ids)
    assert not [i for i in ids if i.endswith(("_get", "_post", "_put", "_delete"))]

