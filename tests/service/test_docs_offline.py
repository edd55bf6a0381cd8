"""The API docs work offline (Swagger UI and ReDoc served by the service itself) and the
OpenAPI document names every operation and its tag by hand."""

from __future__ import annotations

import re

import httpx
import pytest
from service_support import ServiceProcess

OPERATIONS = {
    ("post", "/v1/reproduce"): "reproduce",
    ("post", "/v1/sensitivity"): "sensitivity",
    ("post", "/v1/family"): "family",
    ("get", "/v1/limits"): "getLimits",
    ("post", "/v1/skills"): "createSkill",
    ("get", "/v1/skills"): "listSkills",
    ("get", "/v1/skills/{skill_id}"): "getSkill",
    ("delete", "/v1/skills/{skill_id}"): "deleteSkill",
    ("post", "/v1/skills/{skill_id}/demonstrations"): "addDemonstrations",
    ("post", "/v1/skills/{skill_id}/reproduce"): "reproduceSkill",
    ("get", "/v1/skills/{skill_id}/reproductions"): "listReproductions",
    ("get", "/v1/skills/{skill_id}/reproductions/{reproduction_id}"): "getReproduction",
    ("get", "/healthz"): "getHealth",
    ("get", "/readyz"): "getReadiness",
    ("get", "/metrics"): "getMetrics",
}


@pytest.fixture
def http(service: ServiceProcess):
    with httpx.Client(base_url=service.url, timeout=30) as client:
        yield client


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_docs_pages_load_everything_from_the_service(http: httpx.Client, page: str) -> None:
    html = http.get(page)
    assert html.status_code == 200 and "text/html" in html.headers["content-type"]
    assets = re.findall(r"""(?:src|href)=["']([^"']+)["']""", html.text)
    assets += re.findall(r"""url: ?["']([^"']+)["']""", html.text)  # Swagger UI's spec URL
    assert assets, html.text
    for url in assets:
        assert url.startswith("/"), f"{page} loads {url} from elsewhere"
        asset = http.get(url)
        assert asset.status_code == 200 and len(asset.content) > 100, url
    assert "cdn" not in html.text.lower()


def test_every_operation_has_its_chosen_id_and_a_declared_tag(http: httpx.Client) -> None:
    doc = http.get("/openapi.json").json()
    declared = [t["name"] for t in doc["tags"]]
    assert declared == ["operations", "skills", "health"]
    found = {}
    for path, item in doc["paths"].items():
        for method, op in item.items():
            found[(method, path)] = op["operationId"]
            assert len(op["tags"]) == 1 and op["tags"][0] in declared, (method, path)
    assert found == OPERATIONS
