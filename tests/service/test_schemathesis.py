"""Property-based fuzzing of every route from the OpenAPI document (bounded run).

Checks: no 5xx, and every 4xx is an RFC 9457 problem document. The operations come from the
app's own document; the requests go to a real service process.
"""

from __future__ import annotations

import json
from collections.abc import Iterator

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error
from service_support import ServiceProcess

from springline.service.http import create_app
from springline.service.settings import Settings

LIMITS = {"max_nodes": 200, "max_points": 2000, "max_samples": 20, "time_limit": 20}
SCHEMA = schemathesis.openapi.from_dict(create_app(Settings(**LIMITS, zenoh=False)).openapi())
OPERATIONS = [result.ok() for result in SCHEMA.get_all_operations()]


@pytest.fixture(scope="module")
def fuzzed_service() -> Iterator[ServiceProcess]:
    with ServiceProcess(workers=2, zenoh=False, **LIMITS) as svc:
        yield svc


def problem_document(ctx, response, case) -> None:
    """Every 4xx answer is application/problem+json with type, title and the same status."""
    if 400 <= response.status_code < 500:
        content_type = response.headers.get("content-type", [""])
        content_type = content_type[0] if isinstance(content_type, list) else content_type
        assert content_type.startswith("application/problem+json"), content_type
        doc = json.loads(response.content)
        assert doc["status"] == response.status_code
        assert doc["type"] and doc["title"]


@pytest.mark.parametrize("operation", OPERATIONS, ids=lambda op: op.label)
def test_api_refuses_cleanly(operation, fuzzed_service: ServiceProcess) -> None:
    @given(case=operation.as_strategy())
    @settings(
        max_examples=30, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True
    )
    def run(case) -> None:
        case.call_and_validate(
            base_url=fuzzed_service.url, checks=[not_a_server_error, problem_document], timeout=60
        )

    run()
