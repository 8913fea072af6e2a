"""Check a stage against the grasp-stage contract (``stages/FORMAT.md``): data, metadata and viewer layout."""

from __future__ import annotations

from .reader import inspect_stage


def _metadata(stage) -> list[str]:
    from pxr import UsdGeom

    out = []
    if UsdGeom.GetStageUpAxis(stage) != UsdGeom.Tokens.z:
        out.append(f"upAxis is {UsdGeom.GetStageUpAxis(stage)}, expected Z")
    if not stage.HasAuthoredMetadata("metersPerUnit") or UsdGeom.GetStageMetersPerUnit(stage) != 1.0:
        out.append("metersPerUnit is not authored as 1")
    dp = stage.GetDefaultPrim()
    if not dp or dp.GetPath() != "/World":
        out.append("defaultPrim is not /World")
    return out


def _viewer(stage, n: int) -> list[str]:
    """/World/Hand: Xform children (one per link), each with an xformOp:transform sampled at 0..N-1."""
    from pxr import UsdGeom

    out = []
    if not stage.HasAuthoredTimeCodeRange() or stage.GetStartTimeCode() != 0 \
            or stage.GetEndTimeCode() != max(n - 1, 0):
        out.append(f"time code range is not [0, {max(n - 1, 0)}]")
    hand = stage.GetPrimAtPath("/World/Hand")
    if not hand:
        return out + ["no /World/Hand prim"]
    links = [c for c in hand.GetChildren() if c.IsA(UsdGeom.Xform)]
    if not links:
        out.append("/World/Hand has no link Xforms")
    want = list(range(n))
    for c in links:
        if not c.HasAttribute("dgn:linkName"):
            out.append(f"{c.GetPath()} lacks dgn:linkName")
        op = c.GetAttribute("xformOp:transform")
        if not op:
            out.append(f"{c.GetPath()} lacks xformOp:transform")
            continue
        if n and [int(t) for t in op.GetTimeSamples()] != want:
            out.append(f"{c.GetPath()}.xformOp:transform is not sampled at time codes 0..{n - 1}")
    return out


def check_grasp_stage(path: str) -> list[str]:
    """Every contract violation of the stage at ``path`` as a one-line string; [] if it is a valid grasp stage."""
    problems, grasps, _, stage = inspect_stage(path)
    if stage is None:
        return problems
    problems += _metadata(stage)
    if grasps is not None:
        problems += _viewer(stage, len(grasps))  # the expected sample count needs a readable N
    return problems
