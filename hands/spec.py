"""Validation of a hand spec's JSON, field by field, before anything reads it.

``load_hand`` takes a spec apart in many places (the kinematics block, the canonical pose, the palm frame, the
generated contact candidates and spheres); a wrong type anywhere would surface as a KeyError or TypeError deep
inside. :func:`check_spec` looks at every field load_hand uses first and raises one :class:`InputError` that names
the file and the field. Unknown keys are allowed: specs may carry notes and the generator's settings.
"""

from __future__ import annotations

import math
import numbers

from dgn_warp.errors import InputError

ANGLE_UNITS = ("radian", "degree")


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(float(v))


def _describe(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


class _Checker:
    def __init__(self, path: str):
        self.path = path

    def fail(self, field: str, reason: str):
        raise InputError(self.path, f"hand spec field '{field}' {reason}")

    def string(self, block: dict, key: str, field: str, *, required: bool) -> None:
        if key not in block:
            if required:
                self.fail(field, "is missing")
            return
        if not isinstance(block[key], str) or not block[key]:
            self.fail(field, f"must be a non-empty string, got {_describe(block[key])}")

    def vector(self, v, field: str, width: int) -> None:
        if not (isinstance(v, list) and len(v) == width and all(_is_number(x) for x in v)):
            self.fail(field, f"must be a list of {width} finite numbers, got {_describe(v)}")

    def rows(self, block: dict, key: str, field: str, width: int) -> int:
        """A list of ``width``-vectors (or of numbers when width is 0); returns its length."""
        if key not in block:
            self.fail(field, "is missing")
        v = block[key]
        if not isinstance(v, list):
            self.fail(field, f"must be a list, got {_describe(v)}")
        for i, row in enumerate(v):
            if width == 0:
                if not _is_number(row):
                    self.fail(f"{field}[{i}]", f"must be a finite number, got {_describe(row)}")
            else:
                self.vector(row, f"{field}[{i}]", width)
        return len(v)

    def names(self, block: dict, key: str, field: str) -> int:
        if key not in block:
            self.fail(field, "is missing")
        v = block[key]
        if not (isinstance(v, list) and all(isinstance(x, str) and x for x in v)):
            self.fail(field, f"must be a list of link names, got {_describe(v)}")
        return len(v)


def check_spec(spec, path: str) -> None:
    """Raise InputError naming ``path`` and the field for the first malformed field of a parsed hand spec."""
    c = _Checker(path)
    if not isinstance(spec, dict):
        raise InputError(path, f"a hand spec must be a JSON object, got a JSON {type(spec).__name__}")
    c.string(spec, "name", "name", required=False)
    c.string(spec, "package", "package", required=False)
    if "object_scale" in spec and not (_is_number(spec["object_scale"]) and 0 < spec["object_scale"] <= 1):
        c.fail("object_scale", f"must be an object radius in (0, 1] m, got {_describe(spec['object_scale'])}")
    if "use_tendon_couplings" in spec and not isinstance(spec["use_tendon_couplings"], bool):
        c.fail("use_tendon_couplings", f"must be true or false, got {_describe(spec['use_tendon_couplings'])}")

    if "urdf" in spec:
        u = spec["urdf"]
        if not isinstance(u, dict):
            c.fail("urdf", f"must be an object, got {_describe(u)}")
        c.string(u, "file", "urdf.file", required=True)
        c.string(u, "root_link", "urdf.root_link", required=False)
        c.string(u, "mesh_dir", "urdf.mesh_dir", required=False)
        if "mimic_tolerance" in u and not (_is_number(u["mimic_tolerance"]) and u["mimic_tolerance"] >= 0):
            c.fail("urdf.mimic_tolerance",
                   f"must be a non-negative number [rad], got {_describe(u['mimic_tolerance'])}")
    elif "mjcf" in spec:
        m = spec["mjcf"]
        if not isinstance(m, dict):
            c.fail("mjcf", f"must be an object, got {_describe(m)}")
        c.string(m, "file", "mjcf.file", required=True)
        c.string(m, "root_body", "mjcf.root_body", required=True)
        for key in ("collision_class", "visual_class", "mesh_dir"):
            if m.get(key) is not None:
                c.string(m, key, f"mjcf.{key}", required=False)
        files = m.get("asset_files", [])
        if not (isinstance(files, list) and all(isinstance(f, str) and f for f in files)):
            c.fail("mjcf.asset_files", f"must be a list of file names, got {_describe(files)}")
        if m.get("angle", "radian") not in ANGLE_UNITS:
            c.fail("mjcf.angle", f"must be one of {', '.join(ANGLE_UNITS)}, got {_describe(m.get('angle'))}")
    else:
        c.fail("mjcf", "is missing (a hand spec needs an 'mjcf' or a 'urdf' block)")

    if "canonical_pose" not in spec:
        c.fail("canonical_pose", "is missing")
    pose = spec["canonical_pose"]
    if not isinstance(pose, dict):
        c.fail("canonical_pose", f"must be an object of joint name -> angle [rad], got {_describe(pose)}")
    for joint, angle in pose.items():
        if not _is_number(angle):
            c.fail(f"canonical_pose.{joint}", f"must be a finite number [rad], got {_describe(angle)}")

    for key in ("palm_normal", "palm_center"):
        if key not in spec:
            c.fail(key, "is missing")
        c.vector(spec[key], key, 3)
    if math.sqrt(sum(float(x) ** 2 for x in spec["palm_normal"])) < 1e-9:
        c.fail("palm_normal", "must not be the zero vector")

    if not spec.get("generated"):
        return  # a new spec before `python -m dgn_warp.hands.generate`: load_hand says so, after reading its kinematics
    g = spec["generated"]
    if not isinstance(g, dict):
        c.fail("generated", f"must be an object, got {_describe(g)}")
    k = c.names(g, "contact_links", "generated.contact_links")
    for key in ("contact_points", "contact_normals"):
        if c.rows(g, key, f"generated.{key}", 3) != k:
            c.fail(f"generated.{key}", f"must have one entry per contact link ({k})")
    s = c.names(g, "sphere_links", "generated.sphere_links")
    if c.rows(g, "sphere_centers", "generated.sphere_centers", 3) != s:
        c.fail("generated.sphere_centers", f"must have one entry per sphere link ({s})")
    if c.rows(g, "sphere_radii", "generated.sphere_radii", 0) != s:
        c.fail("generated.sphere_radii", f"must have one entry per sphere link ({s})")
    if any(r <= 0 for r in g["sphere_radii"]):
        c.fail("generated.sphere_radii", "must be positive [m]")
    c.rows(g, "sphere_pairs", "generated.sphere_pairs", 2)
    for i, (a, b) in enumerate(g["sphere_pairs"]):
        if not all(float(x).is_integer() and 0 <= x < s for x in (a, b)):
            c.fail(f"generated.sphere_pairs[{i}]", f"must be two sphere indices in [0, {s}), got {_describe([a, b])}")
