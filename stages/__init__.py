"""The USD layer: grasp sets as USD stages that usdview shows and other tools read back.

Installed as ``dgn_warp.stages``: pyproject.toml's ``package-dir`` maps this folder (``stages/``) there.

The contract (prim layout, attribute names, types, units) is ``stages/FORMAT.md``; its table of per-grasp arrays,
the stage path formats and ``open_stage`` are in ``schema``, which both the writer and the reader import (neither
imports the other; the checker builds on the reader). ``pxr`` is imported only inside the functions, so importing this package is cheap.
"""

from .check import check_grasp_stage
from .reader import GraspStage, read_grasp_stage
from .writer import write_grasp_stage, write_validation

__all__ = ["write_grasp_stage", "read_grasp_stage", "GraspStage", "write_validation", "check_grasp_stage"]
