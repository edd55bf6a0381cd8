"""Springline engine and service."""
