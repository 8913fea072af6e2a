"""A dataset folder's state: the job records (the truth), the index merged from them and the dataset stage.

Workers write records; only the driver writes ``index.json`` and ``dataset.usda``, from the records.
"""

from __future__ import annotations

import json
import math
import os

from dgn_warp.dataset.config import JobStatus
from dgn_warp.errors import InputError
from dgn_warp.io_utils import atomic_write_text

INDEX_FORMAT_VERSION = 1


def _read_json(path: str) -> dict | None:
    try:
        with open(path) as f:
            data = json.load(f)
        return data if isinstance(data, dict) else None
    except (OSError, ValueError):
        return None


def read_records(out: str) -> dict[str, dict]:
    """Every job record in ``out/jobs`` by job id. A DONE record counts only if its stage is there, whole."""
    folder = os.path.join(out, "jobs")
    records = {}
    for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
        if name.startswith(".") or not name.endswith(".json"):
            continue
        rec = _read_json(os.path.join(folder, name))
        if rec is None or "job" not in rec or rec.get("status") not in {s.value for s in JobStatus}:
            continue
        if rec["status"] == JobStatus.DONE.value:
            stage = os.path.join(out, rec.get("stage", ""))
            if not os.path.isfile(stage) or os.path.getsize(stage) != rec.get("stage_bytes"):
                continue
        records[rec["job"]] = rec
    return records


def check_settings(out: str, records: dict[str, dict], settings: dict) -> None:
    """Refuse to mix jobs made with other settings (or another dgn-warp version) into one dataset."""
    index = _read_json(os.path.join(out, "index.json"))
    theirs = [(r["job"], r.get("settings")) for r in records.values()]
    if index is not None and "settings" in index:
        theirs.insert(0, ("index.json", index["settings"]))
    for what, other in theirs:
        if other != settings:
            other = other if isinstance(other, dict) else {}
            key = next((k for k in [*settings, *other] if other.get(k) != settings.get(k)), "settings")
            # a key is left out of the settings only where its option is off (DatasetConfig.settings)
            shown = lambda d: repr(d[key]) if key in d else "off"  # noqa: E731
            raise InputError(out, f"holds a dataset made with other settings ({what}: {key} = {shown(other)}, "
                                  f"this run: {shown(settings)}); use another --out")


def remove_stale_temporaries(out: str) -> int:
    """Remove ``.tmp-*`` files a killed run left behind (this run holds the folder's lock)."""
    removed = 0
    for root, _, files in os.walk(out):
        for name in files:
            if name.startswith(".tmp-"):
                try:
                    os.remove(os.path.join(root, name))
                    removed += 1
                except OSError:
                    pass
    return removed


def lock_output_folder(out: str):
    """An exclusive lock on ``out`` held while this run writes into it; released when the process ends."""
    import fcntl

    fh = open(os.path.join(out, ".dgn-dataset.lock"), "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise InputError(out, "another `dgn-warp dataset` run is writing into this folder") from None
    return fh


def finished_jobs(out: str) -> list[dict]:
    """Records of the finished jobs in ``out``, sorted by object and scale; InputError if it is no dataset."""
    if not os.path.isdir(os.path.join(out, "jobs")):
        raise InputError(out, "not a dgn-warp dataset folder (no jobs/)")
    return sorted((r for r in read_records(out).values() if r["status"] == JobStatus.DONE.value),
                  key=lambda r: (r["object"], r["scale"]))


def write_index(out: str, records: dict[str, dict], settings: dict) -> str:
    """``index.json``: the settings once, then every job's record (sorted by object and scale) and totals."""
    from dgn_warp import __version__

    jobs = sorted(records.values(), key=lambda r: (r["object"], r["scale"]))
    done = [r for r in jobs if r["status"] == JobStatus.DONE.value]
    totals = {
        "jobs": len(jobs),
        "done": len(done),
        "failed": sum(r["status"] == JobStatus.FAILED.value for r in jobs),
        "error": sum(r["status"] == JobStatus.ERROR.value for r in jobs),
        "grasps": sum(r["grasps"] for r in done),
        "kept": sum(r["kept"] for r in done),
        "validated_strict": sum(r["validated_strict"] or 0 for r in done),
        "validated_paper": sum(r["validated_paper"] or 0 for r in done),
    }
    index = {"format": "dgn-warp dataset", "format_version": INDEX_FORMAT_VERSION, "dgn_warp_version": __version__,
             "settings": settings, "totals": totals,
             "jobs": [{k: v for k, v in r.items() if k != "settings"} for r in jobs]}
    path = os.path.join(out, "index.json")
    atomic_write_text(path, json.dumps(index, indent=1, sort_keys=True) + "\n")
    return path


def write_dataset_stage(out: str, records: dict[str, dict]) -> str:
    """``dataset.usda``: /Dataset/<object>/<scale> prims, each loading one finished job's stage as a payload.

    Payloads, not copies: the file stays small, and a viewer can open the dataset unloaded and load objects one
    at a time (``usdview --unloaded``). Objects sit on a grid 0.6 m apart, their scales side by side along y;
    time code i shows grasp i of every job, as in the job stages."""
    from pxr import Sdf, Tf, Usd, UsdGeom

    from dgn_warp.stages.writer import TIME_CODES_PER_SECOND, export_layer

    done = sorted((r for r in records.values() if r["status"] == JobStatus.DONE.value),
                  key=lambda r: (r["object"], r["scale"]))
    layer = Sdf.Layer.CreateAnonymous(".usda")
    stage = Usd.Stage.Open(layer, Usd.Stage.LoadNone)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/Dataset")
    stage.SetDefaultPrim(root.GetPrim())
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(max([r["grasps"] - 1 for r in done] + [0]))
    stage.SetTimeCodesPerSecond(TIME_CODES_PER_SECOND)
    stage.SetFramesPerSecond(TIME_CODES_PER_SECOND)
    objects = sorted({r["object"] for r in done})
    columns = max(1, math.ceil(math.sqrt(len(objects))))
    prim_names: dict[str, str] = {}
    for code in objects:
        name = Tf.MakeValidIdentifier(code)
        while name in prim_names.values():
            name += "_"
        prim_names[code] = name
    spacing = 0.6  # [m] more than the largest object (0.3 m across) plus the hand's reach on both sides
    row_height = spacing * max(1, len({r["scale"] for r in done}))  # an object's scales stand in a column
    for k, code in enumerate(objects):
        xf = UsdGeom.Xform.Define(stage, f"/Dataset/{prim_names[code]}")
        xf.AddTranslateOp().Set((spacing * (k % columns), row_height * (k // columns), 0.0))
        xf.GetPrim().CreateAttribute("dgn:objectCode", Sdf.ValueTypeNames.String, custom=True).Set(code)
    by_object: dict[str, int] = {}
    for r in done:
        slot = by_object.get(r["object"], 0)
        by_object[r["object"]] = slot + 1
        path = f"/Dataset/{prim_names[r['object']]}/{Tf.MakeValidIdentifier('scale_' + format(r['scale'], 'g'))}"
        xf = UsdGeom.Xform.Define(stage, path)
        xf.AddTranslateOp().Set((0.0, spacing * slot, 0.0))
        prim = xf.GetPrim()
        prim.GetPayloads().AddPayload(Sdf.Payload("./" + r["stage"], Sdf.Path("/World")))
        for attr, type_name, value in (("dgn:scale", Sdf.ValueTypeNames.Float, r["scale"]),
                                       ("dgn:numGrasps", Sdf.ValueTypeNames.Int, r["grasps"]),
                                       ("dgn:numKept", Sdf.ValueTypeNames.Int, r["kept"])):
            prim.CreateAttribute(attr, type_name, custom=True).Set(value)
    path = os.path.join(out, "dataset.usda")
    export_layer(layer, path, "usda")
    return path
