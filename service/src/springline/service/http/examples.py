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
    "solver": {"name": "interior-point", "status": "optimal", "iterations": 14,
               "setup_ms": 0.0, "solve_ms": 0.9, "rounds": 1, "kkt_residual": 2.1e-15},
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

SENSITIVITY_RESULT: dict[str, Any] = {
    "constraint": "via",
    "radius": 0.01,
    "objective0": 0.0123,
    "dual0": 0.84,
    "u_upper": 0.21,
    "samples": [
        {"u": 0.0, "objective": 0.0123, "dual": 0.84, "lower_bound": 0.0123, "confidence": 0.95},
        {"u": 0.1, "objective": 0.0051, "dual": 0.41, "lower_bound": -0.0717, "confidence": 0.5},
    ],
}
FAMILY_RESULT: dict[str, Any] = {
    "levels": [0.0, 1.0],
    "reproductions": [REPRODUCTION, REPRODUCTION],
}
LIMITS: dict[str, Any] = {
    "max_nodes": 10000, "max_dimensions": 16, "max_demonstrations": 100, "max_points": 200000,
    "max_constraints": 1000, "max_obstacles": 1000, "max_samples": 1000, "max_levels": 100,
    "max_body_bytes": 16777216, "time_limit": 30.0,
}  # fmt: skip
HEALTH: dict[str, Any] = {
    "status": "ok",
    "ready": True,
    "instance": "lab-a",
    "version": "0.1.0",
    "pool": {"workers": 2, "busy": 1, "queued": 0},
    "store": "sqlite",
    "zenoh": True,
}
SKILL_ID = "sk5f0c1e2d3a4b5c6d7e8f901234567890"
SKILL_RESULT: dict[str, Any] = {
    "id": SKILL_ID,
    "name": "wipe",
    "description": "",
    "dim": 3,
    "demonstrations": [DEMO],
    "defaults": {"nodes": 8, "stretch": 1.0, "bend": 1.0},
    "reproductions": 0,
    "created_at": 1765620000.0,
}
SKILL_PAGE: dict[str, Any] = {
    "items": [
        {"id": SKILL_ID, "name": "wipe", "description": "", "dim": 3, "demonstrations": 1,
         "reproductions": 2, "created_at": 1765620000.0}
    ],
    "total": 1,
    "offset": 0,
    "limit": 50,
    "next_offset": None,
}  # fmt: skip
STORED: dict[str, Any] = {
    "id": "rp0a1b2c3d4e5f60718293a4b5c6d7e8f9",
    "skill_id": SKILL_ID,
    "created_at": 1765620001.0,
    "request": SKILL_REPRODUCE,
    "result": REPRODUCTION,
}
REPRODUCTION_PAGE: dict[str, Any] = {
    "items": [STORED],
    "total": 1,
    "offset": 0,
    "limit": 20,
    "next_offset": None,
}
DEMONSTRATIONS_ADDED: dict[str, Any] = {"id": SKILL_ID, "demonstrations": 2}
