"""Springline service: HTTP and zenoh fronts, solver pool, skill store (uses springline.engine)."""
