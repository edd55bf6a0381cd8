"""A problem rescaled to unit size before it is solved, and its results mapped back.

Some of the engine's thresholds are absolute: bounds at 1e30 are infinite, the KKT
certificate's scales start at 1, tolerances and floors sit near 1e-12. So a problem whose
demonstrations span 1e-9 or 1e5, or whose weights are 1e-5 or 1e5, is solved as the same
problem in other units: every length divided by L, every weight of the objective
multiplied by s, both powers of two (the change of units is exact in floating point).
With x = L x', the objective is f(x) = (L^2 / s) f'(x') and a constraint
g(x) = ||y - x|| - r = L g'(x'), hence the scale law of every result:

    positions, radii, values, perturbations, u, u_upper, clearance   times L
    objective, energies, lower bounds                                 times L^2 / s
    duals (point, obstacle and segment constraints)                   times L / s
    confidence, levels, the solver's scaled KKT residual              unchanged

A problem of ordinary size (L and s within 2^10 of 1) is solved as it is given.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from springline.schemas import (
    BoxObstacle,
    FamilyResult,
    Problem,
    Reproduction,
    SensitivityRequest,
    SensitivityResult,
)

BAND = 10
"""L and s stay 1 while the natural scale lies within 2^-BAND..2^BAND."""


def _power_of_two(value: float) -> float:
    """1 within the band, else the power of two nearest `value` (a positive number)."""
    exponent = round(math.log2(value))
    return 1.0 if abs(exponent) <= BAND else math.ldexp(1.0, exponent)


def extents(
    problem: Problem, lengths: Iterable[float] = (), samples: np.ndarray | None = None
) -> tuple[float, float]:
    """(E, S): the demonstrations' extent (their largest range over one dimension; their
    largest magnitude when they are one point, 1 when that is 0) and the extent of the whole
    problem: demonstrations, constraints' balls, obstacles and `lengths` (at least E).
    `samples`: the demonstrations' points stacked, when the caller has them already."""
    if samples is None:
        samples = np.vstack([np.asarray(d.points, dtype=float) for d in problem.demonstrations])
    low, high = samples.min(axis=0), samples.max(axis=0)
    demo = float((high - low).max())
    if demo == 0.0:
        demo = float(np.abs(samples).max()) or 1.0
    lo, hi = low.tolist(), high.tolist()  # a handful of constraints: plain floats

    def cover(a: Iterable[float], b: Iterable[float]) -> None:
        for j, (x, y) in enumerate(zip(a, b, strict=True)):
            lo[j], hi[j] = min(lo[j], x), max(hi[j], y)

    reach = [float(x) for x in lengths]
    for c in problem.constraints:
        ball = c.radius + max(c.perturbation, 0.0)
        cover((x - ball for x in c.center), (x + ball for x in c.center))
        reach.append(ball)
    for o in problem.obstacles:
        if isinstance(o, BoxObstacle):
            cover(o.min, o.max)
        else:
            cover((x - o.radius for x in o.center), (x + o.radius for x in o.center))
    return demo, max(*(b - a for a, b in zip(lo, hi, strict=True)), *reach, demo)


def data_weight(problem: Problem) -> tuple[float, float]:
    """(gamma * sum(w) / N, gamma * smallest w): the mean data weight of a node and the
    smallest weight of one sample, in the objective."""
    total = sum(d.weight * len(d.points) for d in problem.demonstrations)
    gamma = 1.0 / total if problem.normalize else 1.0
    smallest = min(d.weight for d in problem.demonstrations)
    return gamma * total / problem.n_nodes, gamma * smallest


@dataclass(frozen=True)
class Scaling:
    """The change of units of one problem: lengths divided by `length`, the objective's
    weights multiplied by `weight` (both powers of two)."""

    length: float = 1.0
    weight: float = 1.0

    @classmethod
    def of(
        cls, problem: Problem, lengths: Iterable[float] = (), samples: np.ndarray | None = None
    ) -> Scaling:
        """The scaling that brings `problem` (and `lengths`, such as a sweep's ends) to
        unit size: L from the whole problem's extent (its largest bound is then near 1,
        where the certificate is relative: a far constraint keeps every bound well below the
        QP's infinity and the start's tolerances), s from the largest weight of the
        objective."""
        _, spread = extents(problem, lengths, samples)
        length = _power_of_two(spread)
        mean, _ = data_weight(problem)
        weight = 1.0 / _power_of_two(max(problem.stretch, problem.bend, mean))
        return cls(length, weight)

    @property
    def identity(self) -> bool:
        """True when the problem is solved as given."""
        return self.length == 1.0 and self.weight == 1.0

    @property
    def dual(self) -> float:
        """The factor of a dual: L / s."""
        return self.length / self.weight

    @property
    def energy(self) -> float:
        """The factor of an objective or energy: L^2 / s."""
        return self.length * self.length / self.weight

    # ----------------------------------------------------------------- into unit size

    def problem(self, problem: Problem) -> Problem:
        """`problem` in the scaled units (the same problem: validators are not re-run).
        Lengths are divided by L, never multiplied by 1/L, which overflows for the
        subnormal L of demonstrations 1e-320 wide."""
        if self.identity:
            return problem
        L, s = self.length, self.weight
        update: dict = {"stretch": problem.stretch * s, "bend": problem.bend * s}
        if s != 1.0 and problem.normalize:
            # gamma = 1 / sum(w) moves into the weights, so that s can scale the data term
            total = sum(d.weight * len(d.points) for d in problem.demonstrations)
            factor, update["normalize"] = s / total, False
        else:
            factor = s
        update["demonstrations"] = [
            d.model_copy(update={"points": _divided(d.points, L), "weight": d.weight * factor})
            for d in problem.demonstrations
        ]
        update["constraints"] = [
            c.model_copy(
                update={
                    "center": [x / L for x in c.center],
                    "radius": c.radius / L,
                    "perturbation": c.perturbation / L,
                }
            )
            for c in problem.constraints
        ]
        update["obstacles"] = [
            o.model_copy(update={"min": [x / L for x in o.min], "max": [x / L for x in o.max]})
            if isinstance(o, BoxObstacle)
            else o.model_copy(update={"center": [x / L for x in o.center], "radius": o.radius / L})
            for o in problem.obstacles
        ]
        return problem.model_copy(update=update)

    def sensitivity_request(
        self, request: SensitivityRequest, problem: Problem
    ) -> SensitivityRequest:
        """The request with its u range in the scaled units, on `problem` (its problem
        already scaled)."""
        if self.identity:
            return request
        L = self.length
        return request.model_copy(
            update={
                "problem": problem,
                "u_min": None if request.u_min is None else request.u_min / L,
                "u_max": request.u_max if isinstance(request.u_max, str) else request.u_max / L,
            }
        )

    # ----------------------------------------------------------------- back to the caller's

    def reproduction(self, rep: Reproduction) -> Reproduction:
        """A Reproduction of the scaled problem in the problem's own units."""
        if self.identity:
            return rep
        L, dual = self.length, self.dual
        constraints = [
            c.model_copy(
                update={
                    "dual": c.dual * dual,
                    "value": c.value * L,
                    "radius": c.radius * L,
                    "perturbation": c.perturbation * L,
                    "u_upper": None if c.u_upper is None else c.u_upper * L,
                    "u_upper_tol": None if c.u_upper_tol is None else c.u_upper_tol * L,
                }
            )
            for c in rep.constraints
        ]
        energies = rep.energies.model_copy(
            update={k: v * self.energy for k, v in rep.energies.model_dump().items()}
        )
        return rep.model_copy(
            update={
                "reproduction": _scaled(rep.reproduction, L),
                "objective": rep.objective * self.energy,
                "energies": energies,
                "constraints": constraints,
                "clearance": None if rep.clearance is None else rep.clearance * L,
                "segments": [s.model_copy(update={"dual": s.dual * dual}) for s in rep.segments],
            }
        )

    def sensitivity(self, result: SensitivityResult) -> SensitivityResult:
        """A SensitivityResult of the scaled problem in the problem's own units."""
        if self.identity:
            return result
        L, dual, energy = self.length, self.dual, self.energy
        samples = [
            s.model_copy(
                update={
                    "u": s.u * L,
                    "objective": s.objective * energy,
                    "dual": s.dual * dual,
                    "lower_bound": s.lower_bound * energy,
                    "reproduction": None if s.reproduction is None else _scaled(s.reproduction, L),
                }
            )
            for s in result.samples
        ]
        return result.model_copy(
            update={
                "radius": result.radius * L,
                "objective0": result.objective0 * energy,
                "dual0": result.dual0 * dual,
                "u_upper": None if result.u_upper is None else result.u_upper * L,
                "u_upper_tol": None if result.u_upper_tol is None else result.u_upper_tol * L,
                "samples": samples,
            }
        )

    def family(self, result: FamilyResult) -> FamilyResult:
        """A FamilyResult of the scaled problem in the problem's own units."""
        if self.identity:
            return result
        return result.model_copy(
            update={"reproductions": [self.reproduction(r) for r in result.reproductions]}
        )


def _scaled(rows: list[list[float]], k: float) -> list[list[float]]:
    return (np.asarray(rows, dtype=float) * k).tolist()


def _divided(rows: list[list[float]], k: float) -> list[list[float]]:
    return (np.asarray(rows, dtype=float) / k).tolist()
