"""Key expressions of the robot side (ARCHITECTURE.md, "Key expressions")."""

from __future__ import annotations

PREFIX = "springline/v1"


def robot_key(robot: str, name: str) -> str:
    """`springline/v1/robots/<robot>/<name>`: execute, plan, cancel, joint_state, status, ..."""
    return f"{PREFIX}/robots/{robot}/{name}"


def alive_key(role: str, name: str) -> str:
    """Liveliness token `springline/v1/alive/<role>/<name>` (roles: bridge, robot, service)."""
    return f"{PREFIX}/alive/{role}/{name}"


def skill_reproduction_key(skill: str, reproduction_id: str) -> str:
    """Where the service answers for one stored reproduction of a skill."""
    return f"{PREFIX}/skills/{skill}/reproductions/{reproduction_id}"


EXECUTE, PLAN, CANCEL = "execute", "plan", "cancel"
JOINT_COMMAND, JOINT_STATE, STATUS, ESTOP = "joint_command", "joint_state", "status", "estop"
REFUSALS = "refusals"
ESTOP_RESET = "estop/reset"  # resets only: access control can keep it to operators
PLANS = "plans"
"""bridge -> everyone: `{"plan": Plan, "reproduction": [[x, y, z], ...]}` of each execution
it starts (recorders and live viewers draw the planned path from it)."""
