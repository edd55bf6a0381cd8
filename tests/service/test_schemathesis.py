"""Property-based fuzzing of every route from the OpenAPI document (bounded run).

Every check schemathesis has (`--checks all`: no 5xx, status codes, content types, headers and
bodies as documented, invalid data refused, valid data accepted, auth not ignored, use after
free, ...) plus ours: every 4xx is an RFC 9457 problem document. The operations come from the
app's own document; the requests go to a real service process with a token.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import CHECKS, load_all_checks
from schemathesis.specs.openapi.checks import positive_data_acceptance
from service_support import ServiceProcess

from springline.service.http import create_app
from springline.service.settings import Settings

EXAMPLES = int(os.environ.get("SPRINGLINE_FUZZ_EXAMPLES", "30"))
"""Examples per route: 30 in the suite (derandomized: the same cases every run); a long,
random campaign with e.g. `SPRINGLINE_FUZZ_EXAMPLES=1500 uv run pytest -s tests/service/
test_schemathesis.py` (the issue's 10 minutes: 12 on this VM)."""
LIMITS = {"max_nodes": 200, "max_points": 2000, "max_samples": 20, "time_limit": 20}
TOKEN = "fuzz-token-0123456789"
load_all_checks()
ALL_CHECKS = CHECKS.get_all()
# Bodies with rules JSON Schema cannot state (a constraint's node within the nodes, centres of
# the demonstrations' dimension, at least 2 samples, integers written as integers) are
# schema-valid yet refused 422 by design; there the positive check cannot hold. Every other
# check, the negative one (schema-invalid data refused) included, runs on every route.
CROSS_FIELD_BODIES = {
    "/v1/reproduce",
    "/v1/sensitivity",
    "/v1/family",
    "/v1/skills",
    "/v1/skills/{skill_id}/demonstrations",
    "/v1/skills/{skill_id}/reproduce",
}
SCHEMA = schemathesis.openapi.from_dict(create_app(Settings(**LIMITS, zenoh=False)).openapi())
OPERATIONS = [result.ok() for result in SCHEMA.get_all_operations()]


@pytest.fixture(scope="module")
def fuzzed_service() -> Iterator[ServiceProcess]:
    with ServiceProcess(workers=2, zenoh=False, token=TOKEN, **LIMITS) as svc:
        yield svc
        if EXAMPLES != 30:  # a campaign: what the service answered, from its own metrics
            print(f"\nfuzz campaign, answers by status: {answers_by_status(svc.url)}")


def answers_by_status(url: str) -> dict[str, int]:
    """The service's HTTP answers so far by status (`springline_requests_total`)."""
    counts: dict[str, int] = {}
    for line in httpx.get(url + "/metrics", timeout=30).text.splitlines():
        if line.startswith("springline_requests_total{") and 'transport="http"' in line:
            status = line.split('status="', 1)[1].split('"', 1)[0]
            counts[status] = counts.get(status, 0) + int(float(line.rsplit(" ", 1)[1]))
    return dict(sorted(counts.items()))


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
    body_rules = operation.method.upper() == "POST" and operation.path in CROSS_FIELD_BODIES
    excluded = [positive_data_acceptance] if body_rules else []

    @given(case=operation.as_strategy())
    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        derandomize=EXAMPLES == 30,
    )
    def run(case) -> None:
        case.call_and_validate(
            base_url=fuzzed_service.url,
            headers={"Authorization": f"Bearer {TOKEN}"},
            checks=[*ALL_CHECKS, problem_document],
            excluded_checks=excluded,
            timeout=60,
        )

    run()
