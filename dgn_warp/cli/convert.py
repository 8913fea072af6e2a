"""``dgn-warp convert``: a stage to DexGraspNet's .npy and back, or a dataset folder to DexGraspNet's layout."""

from __future__ import annotations

import os

from dgn_warp.cli.common import check_out, is_dataset_folder, positive_float, stage_inputs
from dgn_warp.errors import InputError


def add_convert_parser(sub) -> None:
    """The ``convert`` subcommand's arguments."""
    c = sub.add_parser("convert", help="convert between a grasp stage and DexGraspNet's .npy grasp files")
    c.add_argument("input", help="a stage (.usda/.usdc/.usd), a DexGraspNet .npy, or a dataset folder")
    c.add_argument("output", help="a DexGraspNet .npy or a stage; for a dataset folder, the folder to write "
                                  "DexGraspNet's <object-code>.npy files into; missing folders are created")
    c.add_argument("--to", choices=["dexgraspnet"], default=None,
                   help="for a dataset folder: the layout to write (only DexGraspNet's is known)")
    c.add_argument("--object", default=None, help="for .npy -> stage: the object (built-in name or mesh file)")
    c.add_argument("--scale", type=positive_float, default=None,
                   help="for .npy -> stage: object scale [m] (default: the file's own, if all grasps share it)")
    c.add_argument("--hand", default="shadow", help="the hand the grasps are for (default: %(default)s)")
    c.add_argument("--layout", choices=["dexgraspnet", "config-dict"], default="dexgraspnet",
                   help="for stage -> .npy: DexGraspNet's list of qpos dicts, or Get a Grip's config dict of arrays "
                        "(read either way) (default: %(default)s)")


def _convert_dataset(a) -> int:
    from dgn_warp.dataset.export import export_dexgraspnet
    from dgn_warp.io_utils import check_writable

    if os.path.exists(a.output) and not os.path.isdir(a.output):
        raise InputError(a.output, "is a file; converting a dataset needs a folder to write .npy files into")
    check_writable(os.path.join(a.output, "probe.npy"))
    paths = export_dexgraspnet(a.input, a.output)
    print(f"{len(paths)} objects -> {a.output} (DexGraspNet's <object-code>.npy layout: scale and qpos dicts, "
          f"the filter-passing grasps)")
    return 0


def cmd_convert(a) -> int:
    import numpy as np

    from dgn_warp.hands import load_hand
    from dgn_warp.io_utils import check_writable
    from dgn_warp.reference_format import absent_fields, from_reference, read_reference_entries, save_reference
    from dgn_warp.stages import write_grasp_stage

    if is_dataset_folder(a.input):
        return _convert_dataset(a)
    if a.to is not None:
        raise InputError("--to", f"applies to a dataset folder, and {a.input} is not one")
    stage_ext = (".usda", ".usdc", ".usd")
    src, dst = a.input.lower(), a.output.lower()
    if src.endswith(stage_ext) and dst.endswith(".npy"):
        check_writable(a.output)
        stage, hand = stage_inputs(a.input, None if a.hand == "shadow" else a.hand)
        grasps, obj = stage.grasps, stage.obj
        save_reference(a.output, grasps, obj.scale, layout=a.layout)
        print(f"{len(grasps)} grasps -> {a.output} (poses, energies, filter flags and validation results; "
              f"the object mesh is not stored: converting back needs --object {obj.source})")
        return 0
    if src.endswith(".npy") and dst.endswith(stage_ext):
        from dgn_warp.objects import load_object

        check_out(a.output)
        if a.object is None:
            raise InputError("--object", "converting a .npy to a stage needs the object (a built-in name or a mesh)")
        hand = load_hand(a.hand)
        entries = read_reference_entries(a.input, hand.joint_names)
        grasps, scales = from_reference(entries, hand, what=a.input)
        scale = a.scale
        if scale is None:
            bad = np.flatnonzero(~(np.isfinite(scales) & (scales > 0)))
            if len(bad):
                raise InputError(a.input, f"grasp {bad[0]} has no valid scale; pass --scale")
            if not np.allclose(scales, scales[0]):
                raise InputError(a.input, "its grasps have different scales; pass --scale to pick one")
            scale = float(scales[0])
        obj = load_object(a.object, scale=scale)
        path = write_grasp_stage(a.output, grasps, hand=hand, obj=obj)
        print(f"{len(grasps)} grasps -> {path}")
        missing = absent_fields(entries)
        if missing:
            print(f"note: {a.input} does not carry {', '.join(missing)}; the stage holds NaN / false for them "
                  "(not computed)" + ("; dgn-warp validate selects grasps never filtered, so it validates them"
                                       if "passed_filter" in missing else ""))
        return 0
    raise InputError(f"{a.input} -> {a.output}", "convert needs one stage (.usda/.usdc/.usd) and one .npy")
