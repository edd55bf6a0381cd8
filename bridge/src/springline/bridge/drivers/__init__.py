"""Drivers: how the bridge reaches an arm (the mock robot over zenoh, a Jaco2 through its SDK)."""

from .base import Driver, DriverError, StateSample

__all__ = ["Driver", "DriverError", "StateSample"]
