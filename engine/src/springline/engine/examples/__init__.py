"""The paper's three experiments as Problems (used by the quickstart, examples, benchmarks).

The 1-D via-point experiment is generated from its formula; the 2-D obstacle and the
Jaco2 box-opening experiments read the authors' recordings from `shared/data` (h5py, the
`data` extra of springline-engine, imported only when a recording is read).
"""

from .paper import (
    DataMissing,
    data_dir,
    douglas_peucker,
    jaco_box_problem,
    obstacle_problem,
    via_point_problem,
)

__all__ = [
    "DataMissing",
    "data_dir",
    "douglas_peucker",
    "jaco_box_problem",
    "obstacle_problem",
    "via_point_problem",
]
