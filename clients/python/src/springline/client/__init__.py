"""Springline Python SDK."""
