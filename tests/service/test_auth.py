"""Bearer tokens: off on loopback by default, required off loopback unless disabled."""

from __future__ import annotations

import json

import httpx
import pytest
from pydantic import ValidationError
from service_support import ServiceProcess, sample_problem

from springline.service.settings import MIN_TOKEN_LENGTH, Settings

TOKEN = "s3cret-s3cret-s3cret"


@pytest.mark.parametrize("token", ["", "x", "a" * (MIN_TOKEN_LENGTH - 1)])
def test_short_tokens_are_refused(token: str) -> None:
    with pytest.raises(ValidationError, match=f"at least {MIN_TOKEN_LENGTH} characters"):
        Settings(token=token)
    assert Settings(token="a" * MIN_TOKEN_LENGTH).auth_token == "a" * MIN_TOKEN_LENGTH


def test_non_loopback_needs_a_token_or_explicit_opt_out() -> None:
    with pytest.raises(ValidationError, match="token"):
        Settings(host="0.0.0.0")
    assert Settings(host="0.0.0.0", auth="disabled").auth_token is None
    assert Settings(host="0.0.0.0", token=TOKEN).auth_token == TOKEN
    assert Settings().auth_token is None
    with pytest.raises(ValidationError):
        Settings(auth="required")


def test_token_is_enforced() -> None:
    with (
        ServiceProcess(workers=1, token=TOKEN, zenoh=False) as svc,
        httpx.Client(base_url=svc.url) as c,
    ):
        r = c.get("/v1/limits")
        assert r.status_code == 401
        assert r.headers["content-type"].startswith("application/problem+json")
        assert r.headers["www-authenticate"] == "Bearer"
        assert c.get("/v1/limits", headers={"Authorization": "Bearer wrong"}).status_code == 401
        ok = c.get("/v1/limits", headers={"Authorization": f"Bearer {TOKEN}"})
        assert ok.status_code == 200
        assert c.get("/healthz").status_code == 200
        # the engine operations refuse exactly as every other /v1 route
        body = json.dumps(sample_problem(12, confidence=False))
        for auth in (None, f"Basic {TOKEN}", "Bearer", "Bearer wrong", f"bearer {TOKEN}"):
            headers = {"Authorization": auth} if auth else {}
            other = c.get("/v1/limits", headers=headers)
            solve = c.post("/v1/reproduce", content=body, headers=headers)
            assert solve.status_code == other.status_code, auth
            assert solve.headers.get("www-authenticate") == other.headers.get("www-authenticate")
            assert solve.content == other.content or solve.status_code == 200, auth
