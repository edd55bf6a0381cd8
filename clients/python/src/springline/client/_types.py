"""Type aliases of the SDK's public signatures."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeAlias

from pydantic import BaseModel

JSONLike: TypeAlias = Mapping[str, Any] | BaseModel
"""A request: a schema model, or a mapping of its fields (numpy arrays allowed anywhere)."""

ArrayLike: TypeAlias = Any
"""Rows of numbers: a numpy array of shape (M, d), or nested lists."""

Timeout: TypeAlias = float | None
"""Seconds to wait for an answer (None: wait as long as the transport allows)."""

Headers: TypeAlias = dict[str, str]
