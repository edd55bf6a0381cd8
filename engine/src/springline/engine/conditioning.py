"""The `ill-conditioned` refusal: a problem within the wire's ranges that the solver cannot
certify in double precision, refused with the inputs that make it so.

Every answer the engine gives passes the KKT certificate; when no solver meets it (or the
arithmetic overflows, or a factorization breaks down) on a problem already brought to unit
size (`scaling`), what is left is the problem's own conditioning: weights of the objective
many orders of magnitude apart, or constraints and obstacles far beyond the
demonstrations' extent. The refusal names the larger of the two. One case is no matter
of conditioning and is refused as what it is: a constraint its node's obstacle free ball
cannot reach (infeasible, proved by the triangle inequality where the solvers could not
resolve the margin).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from springline.schemas import BoxObstacle, Problem

from . import geometry
from .assembly import demos_of
from .errors import IllConditionedError, InfeasibleError, SolverFailedError
from .scaling import data_weight, extents

Loc = tuple[str | int, ...]


def _far(problem: Problem) -> tuple[float, Loc]:
    """The farthest constraint centre or obstacle from the demonstrations' box, as a
    multiple of their extent, and its location."""
    samples = np.vstack([np.asarray(d.points, dtype=float) for d in problem.demonstrations])
    lo, hi = samples.min(axis=0), samples.max(axis=0)
    demo, _ = extents(problem)

    def gap(p: list[float]) -> float:
        x = np.asarray(p, dtype=float)
        return float(np.maximum(np.maximum(lo - x, x - hi), 0.0).max())

    best: tuple[float, Loc] = (0.0, ("demonstrations",))
    for i, c in enumerate(problem.constraints):
        best = max(best, (gap(c.center) / demo, ("constraints", i, "center")))
    for i, o in enumerate(problem.obstacles):
        if isinstance(o, BoxObstacle):
            far = max(gap(o.min), gap(o.max))
            best = max(best, (far / demo, ("obstacles", i, "min")))
        else:
            best = max(best, (gap(o.center) / demo, ("obstacles", i, "center")))
    return best


def causes(problem: Problem) -> list[tuple[Loc, str]]:
    """The located cause of ill-conditioning most likely for `problem` (one entry)."""
    _, smallest = data_weight(problem)
    stiff, name = max((problem.stretch, "stretch"), (problem.bend, "bend"))
    weight_ratio = stiff / smallest
    far, where = _far(problem)
    if weight_ratio >= far and weight_ratio > 1.0:
        return [
            (
                (name,),
                f"{stiff:g} is {weight_ratio:.1e} times the smallest weight of a sample in "
                "the objective: lower it, or raise the demonstrations' weights",
            )
        ]
    if far > 1.0:
        return [
            (
                where,
                f"lies {far:.1e} times the demonstrations' extent away from them: "
                "bring it nearer, or use demonstrations that span more",
            )
        ]
    return [(("demonstrations",), "the demonstrations cannot be resolved in double precision")]


def free_ball_conflict(problem: Problem) -> InfeasibleError | None:
    """A point constraint that no node in its obstacle free ball can meet, as the refusal
    it proves (None when there is none): every node stays within L1 distance D_j of its
    anchor over the obstacle dims (phase 1, docs/engine.md), so when the anchor lies
    farther than D_j + b' from the constraint's centre over the dims they share (b' its
    radius plus perturbation, times their count for `linf`), the problem is infeasible.
    Solvers can miss it where the margin is a tiny fraction of the problem's extent."""
    if not problem.obstacles:
        return None
    anchors = demos_of(problem).anchors
    odims = np.asarray(problem.obstacle_dim_list, dtype=np.int64)
    shapes = [
        geometry.Box(np.asarray(o.min, float)[odims], np.asarray(o.max, float)[odims])
        if isinstance(o, BoxObstacle)
        else geometry.Sphere(np.asarray(o.center, float)[odims], float(o.radius))
        for o in problem.obstacles
    ]
    for c in problem.constraints:
        j = problem.node_index(c.node)
        dims = set(c.dims if c.dims is not None else range(problem.dim))
        shared = [k for k, d in enumerate(odims.tolist()) if d in dims]
        if not shared:
            continue
        b = c.radius + c.perturbation
        reach = b if c.norm == "l1" else b * len(shared)
        a = anchors[j, odims]
        gap = float(np.abs(a[shared] - np.asarray(c.center, dtype=float)[odims][shared]).sum())
        for o, shape in zip(problem.obstacles, shapes, strict=True):
            D = float(geometry.l1_distance(shape, a[None, :])[0])
            if gap > (D + reach) * (1.0 + 1e-9) + 1e-300:
                return InfeasibleError(
                    f"no reproduction satisfies the constraints: {c.id} (its centre lies "
                    f"{gap:.10g} from node {j}'s demonstration point, which keeps within "
                    f"{D:.10g} of it for obstacle {o.id!r})",
                    [c.id, f"obstacle:{o.id}:{j}"],
                )
    return None


@contextmanager
def certified(problem: Problem) -> Iterator[None]:
    """Turn a solver that cannot certify its answer, an overflow or a broken-down
    factorization inside the block into the refusal it stands for: infeasible when a
    constraint provably leaves its node's free ball, else an IllConditionedError naming
    the cause."""
    try:
        yield
    except (SolverFailedError, ArithmeticError, np.linalg.LinAlgError) as exc:
        conflict = free_ball_conflict(problem)
        if conflict is not None:
            raise conflict from exc
        found = causes(problem)
        raise IllConditionedError(
            f"the problem is too ill-conditioned to solve in double precision ({exc}); "
            f"{'.'.join(map(str, found[0][0]))}: {found[0][1]}",
            found,
        ) from exc
