"""The paper's three experiments as Problems (used by the quickstart, examples, benchmarks).

The 1-D via-point experiment is generated from its formula; the 2-D obstacle and the
Jaco2 box-opening experiments read the authors' recordings (h5py, the `data` extra of
springline-engine, imported only when a recording is read), which ship with the project
(the repository's `data/`, carried inside a wheel) unless `$SPRINGLINE_DATA` names another
folder; see `springline.engine.examples.data`. `douglas_peucker` is the paper's path simplification.
"""

from .data import DataMissing, data_dir, find_data_dir, find_reference_dir, recording
from .paper import (
    douglas_peucker,
    jaco_box_problem,
    obstacle_problem,
    via_point_problem,
)

__all__ = [
    "DataMissing",
    "data_dir",
    "douglas_peucker",
    "find_data_dir",
    "find_reference_dir",
    "jaco_box_problem",
    "obstacle_problem",
    "recording",
    "via_point_problem",
]
