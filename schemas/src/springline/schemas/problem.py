"""The Problem: demonstrations, point constraints and obstacles (API.md, "Problem")."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from ._base import (
    Coordinate,
    FiniteFloat,
    Length,
    LocatedErrors,
    Model,
    Stiffness,
    Time,
    Weight,
    matrix_errors,
)

Point = list[Coordinate]
"""d coordinates, each |x| <= 1e6 (`COORDINATE_MAX`)."""


class Demonstration(Model):
    """One demonstration: M_k x d points, optional strictly increasing times, a weight."""

    points: list[Point] = Field(
        description="M x d samples, one row per sample (metres; |x| <= 1e6)."
    )
    times: list[Time] | None = Field(
        default=None,
        description="Optional strictly increasing timestamps, one per sample (s; |t| <= 1e12).",
    )
    weight: Weight = Field(default=1.0, description="Weight of every sample (1e-6 to 1e6).")

    @model_validator(mode="after")
    def _check(self) -> Demonstration:
        errors = LocatedErrors("Demonstration")
        matrix_errors(errors, ("points",), self.points, min_rows=2)
        if self.times is not None:
            if len(self.times) != len(self.points):
                errors.add(
                    ("times",),
                    f"needs one time per point: {len(self.times)} times, {len(self.points)} points",
                )
            for i in range(1, len(self.times)):
                if self.times[i] <= self.times[i - 1]:
                    errors.add(("times", i), "times must be strictly increasing", self.times[i])
                    break
        errors.raise_if_any()
        return self

    @property
    def dim(self) -> int:
        """Number of dimensions d."""
        return len(self.points[0])


class PointConstraint(Model):
    """Start, goal or via point: ||y - x_node||_norm over `dims` <= radius + perturbation."""

    id: str = Field(default="", description="Unique id; defaults to c<index>.")
    node: int = Field(description="Node index; negative counts from the end, Python style.")
    center: Point = Field(
        description="The point y (d entries, |x| <= 1e6; those outside dims are ignored)."
    )
    radius: Length = Field(default=0.0, description="Radius r of the ball (0 to 1e6).")
    dims: list[int] | None = Field(default=None, description="Dimensions constrained (all).")
    norm: Literal["l1", "linf"] = Field(default="l1", description="Norm of the ball.")
    perturbation: Coordinate = Field(
        default=0.0, description="Perturbation u >= -radius (|u| <= 1e6)."
    )

    @model_validator(mode="after")
    def _check(self) -> PointConstraint:
        if self.perturbation < -self.radius:
            errors = LocatedErrors("PointConstraint")
            errors.add(
                ("perturbation",),
                f"perturbation u = {self.perturbation} is below -radius = {-self.radius}",
                self.perturbation,
            )
            errors.raise_if_any()
        return self


class BoxObstacle(Model):
    """Axis-aligned box over `obstacle_dims`."""

    kind: Literal["box"] = "box"
    id: str = Field(default="", description="Unique id; defaults to o<index>.")
    min: Point = Field(description="Lower corner (d entries, |x| <= 1e6).")
    max: Point = Field(description="Upper corner (d entries, |x| <= 1e6).")


class SphereObstacle(Model):
    """Euclidean ball over `obstacle_dims`."""

    kind: Literal["sphere"] = "sphere"
    id: str = Field(default="", description="Unique id; defaults to o<index>.")
    center: Point = Field(description="Centre (d entries, |x| <= 1e6).")
    radius: Length = Field(description="Radius (0 to 1e6).")


Obstacle = Annotated[BoxObstacle | SphereObstacle, Field(discriminator="kind")]


class Problem(Model):
    """An elastic-map reproduction problem (the input of solve, sensitivity and family)."""

    demonstrations: list[Demonstration] = Field(min_length=1)
    nodes: int | None = Field(default=None, description="N >= 3; default: first demo's length.")
    association: Literal["time", "nearest"] = "time"
    association_rounds: int = Field(
        default=10, ge=1, le=100, description="Rounds of nearest-node association (nearest only)."
    )
    stretch: Stiffness = Field(default=1.0, description="alpha: weight of stretching (0 to 1e6).")
    bend: Stiffness = Field(default=1.0, description="beta: weight of bending (0 to 1e6).")
    normalize: bool = Field(default=True, description="gamma = 1/sum(w) (false: gamma = 1).")
    constraints: list[PointConstraint] = Field(default_factory=list)
    obstacles: list[Obstacle] = Field(default_factory=list)
    obstacle_dims: list[int] | None = Field(default=None, description="Dims obstacles act in.")
    obstacle_confidence: FiniteFloat = Field(default=0.0, ge=0, le=1, description="sigma_s.")
    obstacle_scope: Literal["critical", "all"] = "critical"
    prune: bool = True
    segment_clearance: bool = True
    confidence: bool = True

    @model_validator(mode="before")
    @classmethod
    def _default_ids(cls, data: Any) -> Any:
        if isinstance(data, dict):
            data = dict(data)
            for key, prefix in (("constraints", "c"), ("obstacles", "o")):
                items = data.get(key)
                if isinstance(items, list):
                    filled = []
                    for i, item in enumerate(items):
                        if isinstance(item, dict) and not item.get("id"):
                            item = {**item, "id": f"{prefix}{i}"}
                        filled.append(item)
                    data[key] = filled
        return data

    @model_validator(mode="after")
    def _check(self) -> Problem:
        errors = LocatedErrors("Problem")
        d = demonstration_dim_errors(errors, self.demonstrations)
        n = self.n_nodes
        if n < 3:
            errors.add(("nodes",), f"needs at least 3 nodes, got {n}", n)
        seen: set[str] = set()
        for i, c in enumerate(self.constraints):
            if c.id in seen:
                errors.add(("constraints", i, "id"), f"duplicate constraint id {c.id!r}", c.id)
            if c.id.startswith("obstacle:"):
                errors.add(("constraints", i, "id"), "ids starting 'obstacle:' are reserved", c.id)
            seen.add(c.id)
            if not -n <= c.node < n:
                errors.add(
                    ("constraints", i, "node"),
                    f"node {c.node} out of range for {n} nodes (-{n}..{n - 1})",
                    c.node,
                )
            if len(c.center) != d:
                errors.add(("constraints", i, "center"), f"needs {d} entries, got {len(c.center)}")
            _dims_errors(errors, ("constraints", i, "dims"), c.dims, d)
        seen_obstacles: set[str] = set()
        for i, o in enumerate(self.obstacles):
            if o.id in seen_obstacles:
                errors.add(("obstacles", i, "id"), f"duplicate obstacle id {o.id!r}", o.id)
            if ":" in o.id:
                errors.add(("obstacles", i, "id"), "obstacle ids may not contain ':'", o.id)
            seen_obstacles.add(o.id)
            fields = ("min", "max") if isinstance(o, BoxObstacle) else ("center",)
            for f in fields:
                if len(getattr(o, f)) != d:
                    errors.add(("obstacles", i, f), f"needs {d} entries, got {len(getattr(o, f))}")
        _dims_errors(errors, ("obstacle_dims",), self.obstacle_dims, d)
        errors.raise_if_any()
        odims = self.obstacle_dim_list
        for i, o in enumerate(self.obstacles):
            if isinstance(o, BoxObstacle):
                for j in odims:
                    if o.min[j] > o.max[j]:
                        errors.add(("obstacles", i, "max", j), "max is below min", o.max[j])
        errors.raise_if_any()
        self._check_demos_clear(errors, odims)
        errors.raise_if_any()
        return self

    def _check_demos_clear(self, errors: LocatedErrors, odims: list[int]) -> None:
        """Refuse a demonstration that enters an obstacle, at a sample or between two
        (the method keeps reproductions near demonstrations that avoid the obstacles)."""
        for i, o in enumerate(self.obstacles):
            for k, demo in enumerate(self.demonstrations):
                entry = first_entry(o, demo.points, odims)
                if entry is None:
                    continue
                j, at_sample = entry
                if at_sample:
                    errors.add(
                        ("demonstrations", k, "points", j),
                        f"demonstration point enters obstacle {o.id!r} (obstacles[{i}])",
                    )
                else:
                    errors.add(
                        ("demonstrations", k, "points", j),
                        f"demonstration passes through obstacle {o.id!r} (obstacles[{i}]) "
                        f"between samples {j - 1} and {j}",
                    )

    @property
    def dim(self) -> int:
        """Number of dimensions d."""
        return self.demonstrations[0].dim

    @property
    def n_nodes(self) -> int:
        """N: `nodes` or the first demonstration's length."""
        return self.nodes if self.nodes is not None else len(self.demonstrations[0].points)

    @property
    def obstacle_dim_list(self) -> list[int]:
        """Dimensions the obstacles act in (sorted)."""
        return (
            sorted(self.obstacle_dims) if self.obstacle_dims is not None else list(range(self.dim))
        )

    def node_index(self, node: int) -> int:
        """Resolve a possibly negative node index to 0..N-1."""
        return node % self.n_nodes


def demonstration_dim_errors(errors: LocatedErrors, demonstrations: list[Demonstration]) -> int:
    """Record a demonstration whose d differs from the first one's; return that d."""
    d = demonstrations[0].dim
    for k, demo in enumerate(demonstrations):
        if demo.dim != d:
            errors.add(
                ("demonstrations", k, "points"),
                f"mismatched dimensions: {demo.dim} here, {d} in demonstrations[0]",
            )
    return d


def obstacle_bounds(
    o: BoxObstacle | SphereObstacle, dims: list[int]
) -> tuple[dict[int, float], dict[int, float]]:
    """The obstacle's bounding box over `dims` (lower and upper corner by dimension)."""
    if isinstance(o, BoxObstacle):
        return {j: o.min[j] for j in dims}, {j: o.max[j] for j in dims}
    return {j: o.center[j] - o.radius for j in dims}, {j: o.center[j] + o.radius for j in dims}


def first_entry(
    o: BoxObstacle | SphereObstacle, pts: list[list[float]], dims: list[int]
) -> tuple[int, bool] | None:
    """Where the polyline `pts` first enters obstacle `o` over `dims`: (j, True) when sample
    j lies inside it, (j, False) when the segment from sample j - 1 to j passes through it;
    None when it stays clear. Each sample and the segment after it are first screened
    against the obstacle's bounding box (written out here: this runs for every sample of
    every request, and a call per sample cost more than the test)."""
    lo, hi = obstacle_bounds(o, dims)
    box = [(j, lo[j], hi[j]) for j in dims]
    last = len(pts) - 1
    for j, p in enumerate(pts):
        q = pts[j + 1] if j < last else p
        for d, low, high in box:
            a, b = p[d], q[d]
            if a > b:
                a, b = b, a
            if b <= low or a >= high:
                break  # beside the box in this dimension: the sample and segment miss it
        else:
            if obstacle_contains(o, p, dims):
                return j, True
            if j < last and segment_enters(o, p, q, dims):
                return j + 1, False
    return None


def obstacle_contains(o: BoxObstacle | SphereObstacle, p: list[float], dims: list[int]) -> bool:
    """True when point p lies strictly inside obstacle o over `dims`."""
    if isinstance(o, BoxObstacle):
        return all(o.min[j] < p[j] < o.max[j] for j in dims)
    return sum((p[j] - o.center[j]) ** 2 for j in dims) < o.radius**2


def segment_enters(
    o: BoxObstacle | SphereObstacle, p: list[float], q: list[float], dims: list[int]
) -> bool:
    """True when the segment p-q passes through the interior of obstacle o over `dims`."""
    if isinstance(o, BoxObstacle):
        t0, t1 = 0.0, 1.0
        for j in dims:
            d = q[j] - p[j]
            if d == 0.0:
                if not o.min[j] < p[j] < o.max[j]:
                    return False
                continue
            a, b = (o.min[j] - p[j]) / d, (o.max[j] - p[j]) / d
            t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        return t1 > t0
    v = [q[j] - p[j] for j in dims]
    w = [o.center[j] - p[j] for j in dims]
    vv = sum(x * x for x in v)
    t = min(max(sum(a * b for a, b in zip(v, w, strict=True)) / vv, 0.0), 1.0) if vv else 0.0
    return sum((t * a - b) ** 2 for a, b in zip(v, w, strict=True)) < o.radius**2


def _dims_errors(errors: LocatedErrors, loc: tuple, dims: list[int] | None, d: int) -> None:
    if dims is None:
        return
    if not dims:
        errors.add(loc, "needs at least one dimension", dims)
    for i, j in enumerate(dims):
        if not 0 <= j < d:
            errors.add((*loc, i), f"dimension {j} out of range 0..{d - 1}", j)
    if len(set(dims)) != len(dims):
        errors.add(loc, "duplicate dimensions", dims)


EXPORT = ["Problem", "Demonstration", "PointConstraint", "BoxObstacle", "SphereObstacle"]
