"""Where `springline view` gets its scene: a JSON file (viewer.load) or a stored skill
reproduction on a running service (through the Python SDK)."""

from __future__ import annotations

from typing import Any

from springline.schemas import Problem

from .load import Scene


def stored_problem(skill: Any, request: dict[str, Any]) -> Problem:
    """The Problem a stored reproduction solved: the skill's defaults, the request's fields,
    the skill's demonstrations (as the service builds it)."""
    return Problem.model_validate(
        {
            **skill.defaults,
            **request,
            "demonstrations": [d.model_dump(mode="json") for d in skill.demonstrations],
        }
    )


def from_service(url: str, skill_id: str, reproduction_id: str, **options: Any) -> Scene:
    """The Problem and Reproduction of a stored skill reproduction, fetched from `url`."""
    from springline.client import Client

    with Client(url, **options) as client:
        skill = client.get_skill(skill_id)
        stored = client.get_reproduction(skill_id, reproduction_id)
    return Scene(stored_problem(skill, stored.request), stored.result, solved_here=False)
