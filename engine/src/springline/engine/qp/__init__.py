"""The exact QP: min 1/2 v'Pv + q'v s.t. l <= Av <= u, its optimum and exact duals.

One interface for the engine:

    QP(P, q, A, blocks, var_node, layout)  a structure, set up once
    QP.solve(l, u, ...) -> QPResult        the exact optimum (or infeasibility certificate)
    QP.solve_without(l, u, freed, v)       with rows freed, from the last answer's factors
    QP.kkt_check(l, u, v, y) / kkt_residual  the KKT certificate of any answer

Behind it: a start (the previous answer of the same structure; else the structured
interior point of ipm.py, whose kernel is a compiled extension built with the package;
else PIQP, and Clarabel when PIQP fails), then the exact active-set polish on banded and
eliminated KKT factorizations, then the certificate, accepted at KKT_TOL.
"""

from .blocks import FlatBlocks, L1Block
from .certificate import INF, kkt_residual
from .kkt import ActiveSet
from .layout import NodeLayout
from .solver import KKT_TOL, QP, QPResult, Start
from .start import Started, StartFailed

__all__ = [
    "INF",
    "KKT_TOL",
    "QP",
    "ActiveSet",
    "FlatBlocks",
    "L1Block",
    "NodeLayout",
    "QPResult",
    "Start",
    "StartFailed",
    "Started",
    "kkt_residual",
]
