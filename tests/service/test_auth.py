"""Bearer tokens: off on loopback by default, required off loopback unless disabled."""

from __future__ import annotations

import httpx
import pytest
from pydantic import ValidationError

from springline.service.settings import Settings
from springline.service.testing import ServiceProcess


def test_non_loopback_needs_a_token_or_explicit_opt_out() -> None:
    with pytest.raises(ValidationError, match="token"):
        Settings(host="0.0.0.0")
    assert Settings(host="0.0.0.0", auth="disabled").auth_token is None
    assert Settings(host="0.0.0.0", token="s3cret").auth_token == "s3cret"
    assert Settings().auth_token is None
    with pytest.raises(ValidationError):
        Settings(auth="required")


def test_token_is_enforced() -> None:
    with (
        ServiceProcess(workers=1, token="s3cret", zenoh=False) as svc,
        httpx.Client(base_url=svc.url) as c,
    ):
        r = c.get("/v1/limits")
        assert r.status_code == 401
        assert r.headers["content-type"].startswith("application/problem+json")
        assert r.headers["www-authenticate"] == "Bearer"
        assert c.get("/v1/limits", headers={"Authorization": "Bearer wrong"}).status_code == 401
        ok = c.get("/v1/limits", headers={"Authorization": "Bearer s3cret"})
        assert ok.status_code == 200
        assert c.get("/healthz").status_code == 200
