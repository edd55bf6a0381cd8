"""Springline robot bridge."""
