"""The USD layer: grasp sets as USD stages that usdview shows and other tools read back.

The contract (prim layout, attribute names, types, units) is ``stages/FORMAT.md``. ``pxr`` is imported only
inside the functions, so importing this package is cheap.
"""

from .check import check_grasp_stage
from .reader import read_grasp_stage
from .writer import write_grasp_stage, write_validation

__all__ = ["write_grasp_stage", "read_grasp_stage", "write_validation", "check_grasp_stage"]
