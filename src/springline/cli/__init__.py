"""Springline command line."""
