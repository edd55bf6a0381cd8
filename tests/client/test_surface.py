"""The SDK's public surface and its one exception mapping."""

from __future__ import annotations

import pytest

import springline.client as sdk
from springline.schemas import ProblemDocument

EXPECTED = {
    "AUTO", "AsyncClient", "AuthenticationError", "Client", "ConflictError", "ConnectError",
    "FamilyRequest", "FamilyResult", "Health", "InfeasibleError", "InvalidInputError", "Limits",
    "NoServiceError", "NotFoundError", "PayloadTooLargeError", "Problem", "ProblemDocument",
    "ProblemError", "Reproduction", "ReproductionPage", "RequestTimeout", "SensitivityRequest",
    "SensitivityResult", "ServerError", "ServiceUnavailableError", "Skill", "SkillPage",
    "SkillSummary", "SolverTimeoutError", "SpringlineError", "StoredReproduction",
    "Subscription", "TopologyError", "TransportError", "ZenohClient", "as_array", "demonstration",
    "error_for",
}  # fmt: skip


def test_exported_names_are_guarded() -> None:
    assert set(sdk.__all__) == EXPECTED
    for name in sdk.__all__:
        assert getattr(sdk, name) is not None


def _doc(status: int, kind: str = "invalid-input") -> ProblemDocument:
    return ProblemDocument(type=f"https://springline.dev/problems/{kind}", title="t", status=status)


@pytest.mark.parametrize(
    ("status", "kind", "cls"),
    [
        (422, "invalid-input", sdk.InvalidInputError),
        (422, "infeasible", sdk.InfeasibleError),
        (413, "payload-too-large", sdk.PayloadTooLargeError),
        (401, "unauthorized", sdk.AuthenticationError),
        (404, "not-found", sdk.NotFoundError),
        (409, "conflict", sdk.ConflictError),
        (503, "timeout", sdk.SolverTimeoutError),
        (503, "overloaded", sdk.ServiceUnavailableError),
        (500, "internal", sdk.ServerError),
    ],
)
def test_error_for(status: int, kind: str, cls: type) -> None:
    err = sdk.error_for(_doc(status, kind))
    assert type(err) is cls
    assert isinstance(err, sdk.ProblemError) and isinstance(err, sdk.SpringlineError)
    assert err.status == status and err.problem.type.endswith(kind)


def test_tree() -> None:
    assert issubclass(sdk.PayloadTooLargeError, sdk.InvalidInputError)
    for cls in (sdk.ConnectError, sdk.RequestTimeout, sdk.NoServiceError):
        assert issubclass(cls, sdk.TransportError)
    assert not issubclass(sdk.TransportError, sdk.ProblemError)


def test_a_bad_zenoh_mode_raises_the_exported_topology_error() -> None:
    from springline.schemas.topology import TopologyError

    assert sdk.TopologyError is TopologyError and issubclass(TopologyError, ValueError)
    with pytest.raises(sdk.TopologyError) as info:
        sdk.ZenohClient(["tcp/127.0.0.1:9"], mode="client", listen=["tcp/127.0.0.1:0"], wait=0)
    assert info.value.field == "listen"


def test_local_validation_carries_the_same_document() -> None:
    client = sdk.Client("http://127.0.0.1:9")  # nothing listens: validation fails first
    with pytest.raises(sdk.InvalidInputError) as info:
        client.reproduce({"demonstrations": [{"points": [[0, 0], [1]]}]})
    assert info.value.problem.errors[0].loc[:3] == ["demonstrations", 0, "points"]
    client.close()
