"""Examples shown in the OpenAPI document (and used by the tests as valid requests)."""

from __future__ import annotations

from typing import Any

DEMO = {
    "points": [[0.0, 0.0, 0.0], [0.1, 0.05, 0.0], [0.2, 0.08, 0.01], [0.3, 0.1, 0.02],
               [0.4, 0.1, 0.02], [0.5, 0.08, 0.01], [0.6, 0.05, 0.0], [0.7, 0.0, 0.0]],
}  # fmt: skip

PROBLEM: dict[str, Any] = {
    "demonstrations": [DEMO],
    "nodes": 8,
    "constraints": [
        {"id": "start", "node": 0, "center": [0.0, 0.0, 0.0]},
        {"id": "via", "node": 4, "center": [0.4, 0.15, 0.02], "radius": 0.01},
        {"id": "goal", "node": -1, "center": [0.7, 0.0, 0.0]},
    ],
    "obstacles": [{"id": "ball", "kind": "sphere", "center": [0.35, -0.1, 0.0], "radius": 0.05}],
}

SENSITIVITY: dict[str, Any] = {"problem": PROBLEM, "constraint": "via", "samples": 5}
FAMILY: dict[str, Any] = {"problem": PROBLEM, "levels": [0.0, 0.5, 1.0]}
SKILL: dict[str, Any] = {
    "name": "wipe",
    "demonstrations": [DEMO],
    "defaults": {"nodes": 8, "stretch": 1.0, "bend": 1.0},
}
SKILL_REPRODUCE: dict[str, Any] = {
    "constraints": [{"id": "goal", "node": -1, "center": [0.7, 0.02, 0.0], "radius": 0.005}]
}

REPRODUCTION: dict[str, Any] = {
    "reproduction": [[0.0, 0.1, 0.2]],
    "objective": 0.0123,
    "energies": {"approximation": 0.01, "stretching": 0.002, "bending": 0.0003},
    "constraints": [
        {"id": "via", "kind": "point", "node": 22, "dual": 0.84, "active": True, "value": 0.0,
         "radius": 0.01, "perturbation": 0.0, "dual_unique": True, "u_upper": 0.21,
         "confidence": 0.95}
    ],
    "pruned": ["obstacle:box:3"],
    "confidence": 0.5,
    "clearance": 0.012,
    "solver": {"name": "osqp", "status": "optimal", "iterations": 75, "setup_ms": 0.4,
               "solve_ms": 0.3, "rounds": 1},
}  # fmt: skip

INVALID: dict[str, Any] = {
    "type": "https://springline.dev/problems/invalid-input",
    "title": "Invalid input",
    "status": 422,
    "detail": "constraints.1.node: node 99 out of range for 8 nodes (-8..7)",
    "errors": [{"loc": ["constraints", 1, "node"], "msg": "node 99 out of range for 8 nodes"}],
}
INFEASIBLE: dict[str, Any] = {
    "type": "https://springline.dev/problems/infeasible",
    "title": "Infeasible problem",
    "status": 422,
    "detail": "no reproduction satisfies the constraints",
    "constraints": ["start", "via"],
}
TIMEOUT: dict[str, Any] = {
    "type": "https://springline.dev/problems/timeout",
    "title": "Solver time limit reached",
    "status": 503,
    "detail": "the solve ran past its time limit of 30 s",
}
