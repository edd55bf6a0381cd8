"""numpy in and out: requests may hold arrays anywhere; results turn into arrays on demand."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel


def to_wire(value: Any) -> Any:
    """`value` with numpy arrays and scalars (at any depth) turned into JSON-ready lists."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json", exclude_unset=True)
    if isinstance(value, Mapping):
        return {k: to_wire(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_wire(v) for v in value]
    return value


def as_array(rows: Sequence[Sequence[float]] | Any) -> np.ndarray:
    """Rows (for example `result.reproduction`) as a float64 array of shape (N, d)."""
    return np.asarray(rows, dtype=np.float64)


def demonstration(points: Any, times: Any = None, weight: float = 1.0) -> dict[str, Any]:
    """A demonstration from an array of shape (M, d) and optional times of shape (M,)."""
    demo: dict[str, Any] = {"points": as_array(points).tolist(), "weight": float(weight)}
    if times is not None:
        demo["times"] = np.asarray(times, dtype=np.float64).tolist()
    return demo
