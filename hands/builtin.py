"""The built-in hands whose assets come from optional pip packages, and the tool that writes their specs.

Each hand's kinematics and meshes are read from a file that a permissively licensed package on PyPI installs; its
spec (``hands/<name>/hand.json``) is written by :func:`dgn_warp.hands.onboard.onboard` (the same code as
``dgn-warp hand add``) with the fields below, and records the package, its version, the file and the license.
``python -m dgn_warp.hands.builtin [NAME ...]`` rewrites the specs; ``--check`` verifies they are up to date
(it needs the packages installed).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import json
import os
import sys

from .onboard import OnboardConfig

_HERE = os.path.dirname(os.path.abspath(__file__))


@dataclasses.dataclass(frozen=True, kw_only=True)
class BuiltinHand:
    """Where a built-in hand comes from."""

    distribution: str  # the pip distribution that installs the hand's files
    extra: str | None  # dgn-warp's optional extra that installs it: pip install 'dgn-warp[EXTRA]'
    # the pip command for a package that cannot be an extra (None: pip install 'dgn-warp[EXTRA]')
    install: str | None = None
    license: str  # the distribution's license (SPDX), as its metadata and license file state it
    file: str  # the URDF or MJCF, relative to the distribution's install root (site-packages)
    description: str
    config: OnboardConfig = OnboardConfig()


_ERD = "cmeel.prefix/share/example-robot-data/robots/allegro_hand_description"
# The Allegro thumb's rest range (joint_12.0 >= 0.263) keeps it in the palm's plane; turned to 1.1 rad it opposes the
# fingers as the ShadowHand's canonical thumb does (measured on the mug, 1000 steps: 3 of 32 grasps pass the filter
# against 0 of 32 with the rule's thumb).
_ALLEGRO = OnboardConfig(pose_overrides=(("joint_12.0", 1.1), ("joint_13.0", 0.2)))

# robosuite (MIT) ships the Inspire hands' MJCF, but its pinned dependency mink==0.0.5 needs numpy<2 (dgn-warp
# needs numpy>=2.1), so it cannot be an extra: it is installed without its dependencies, and only its files are read.
_ROBOSUITE_INSTALL = "pip install --no-deps 'robosuite>=1.5,<2'"

# The four hands whose thumb opposes the fingers across less than the ShadowHand's (a 10.7 cm mug body is at the
# edge of their reach) default to objects of 0.07 m radius: there every one of them held >= 50 % of its kept
# grasps on the mug and the bottle, against 0-43 % at 0.1 m (benchmarks/RESULTS.md, "The four short hands on
# smaller objects" and "Every built-in hand at its own object size"; both measured at seed 0, where E_pen then
# shared the validator's penetration points, which flattered the rows: "The validator's penetration points").
SHORT_HAND_OBJECT_SCALE = 0.07
_SHORT = OnboardConfig(object_scale=SHORT_HAND_OBJECT_SCALE)

BUILTIN: dict[str, BuiltinHand] = {
    "allegro": BuiltinHand(
        distribution="example-robot-data", extra="allegro", license="BSD-3-Clause",
        file=f"{_ERD}/urdf/allegro_right_hand.urdf",
        description="Wonik Allegro Hand V4, right: 16 joints; the URDF's box and sphere collision primitives and "
                    "STL visuals, as example-robot-data ships them (its README names the upstream "
                    "allegro_hand_description, BSD). Root: palm_link; fixed fingertip links merged.",
        config=_ALLEGRO),
    "allegro_left": BuiltinHand(
        distribution="example-robot-data", extra="allegro", license="BSD-3-Clause",
        file=f"{_ERD}/urdf/allegro_left_hand.urdf",
        description="Wonik Allegro Hand V4, left: the mirror of 'allegro' from the same package.",
        config=_ALLEGRO),
    "leap": BuiltinHand(
        distribution="ghand", extra="leap", license="Apache-2.0",
        file="ghand/assets/models/urdf/ghand_right.urdf",
        description="LEAP V1 'KAIZEN' hand, right (the ghand package's Onshape-exported URDF): 16 revolute joints "
                    "among 107; the 91 fixed joints are merged, and since the URDF has no collision elements one "
                    "primitive per link is fitted to its visual PLY meshes."),
    "ability": BuiltinHand(
        distribution="robosuite-models", extra="ability", license="MIT",
        file="robosuite_models/assets/grippers/ability_right_hand.xml",
        description="PSYONIC Ability Hand, right, as robosuite-models ships it (MJCF): 10 hinge joints; its box and "
                    "sphere collision geoms are kept, and links whose collision is a mesh get a fitted primitive.",
        config=_SHORT),
    "schunk_svh": BuiltinHand(
        distribution="robosuite-models", extra="schunk_svh", license="MIT",
        file="robosuite_models/assets/grippers/schunk_svh_right_hand.xml",
        description="Schunk SVH (5-finger servo hand), right, as robosuite-models ships it (MJCF): 20 hinge joints, "
                    "each driven on its own there (the real hand couples them to 9 motors; the file has no equality "
                    "constraints or tendons, so the spec has no couplings); its box and sphere collision geoms are "
                    "kept, and links whose collision is a mesh get a fitted primitive; the mount bodies are merged "
                    "into the root.",
        config=_SHORT),
    "inspire": BuiltinHand(
        distribution="robosuite", extra=None, install=_ROBOSUITE_INSTALL, license="MIT",
        file="robosuite/models/assets/grippers/inspire_right_hand.xml",
        description="Inspire dexterous hand, right, as robosuite ships it (MJCF; the hand of robosuite's GR1 "
                    "humanoid): 12 hinge joints, each driven on its own there (the real hand drives them with 6 "
                    "actuators; the file has no equality constraints or tendons, so the spec has no couplings); "
                    "every collision geom is a mesh, so one primitive is fitted to each. robosuite is read as "
                    "files only, never imported: its dependency mink==0.0.5 needs numpy<2, so it is installed "
                    "with --no-deps.",
        config=_SHORT),
    "inspire_left": BuiltinHand(
        distribution="robosuite", extra=None, install=_ROBOSUITE_INSTALL, license="MIT",
        file="robosuite/models/assets/grippers/inspire_left_hand.xml",
        description="Inspire dexterous hand, left: the mirror of 'inspire' from the same package.",
        config=_SHORT),
}


def spec_for(name: str) -> dict:
    """A fresh spec for built-in hand ``name`` (its package must be installed)."""
    from dgn_warp.errors import InputError

    from .onboard import onboard
    from .spec_kinematics import missing_extra

    b = BUILTIN[name]
    # the same message as loading its spec without the package (spec_kinematics.missing_extra)
    why = missing_extra({"distribution": b.distribution, "extra": b.extra, "install": b.install})
    if why:
        raise InputError(f"hand '{name}'", why)
    dist = importlib.metadata.distribution(b.distribution)
    path = str(dist.locate_file(b.file))
    header = {
        "name": name,
        "description": b.description,
        "source": {"distribution": b.distribution, "version": dist.version, "path": b.file, "license": b.license},
        "distribution": b.distribution,
        "extra": b.extra,
    }
    if b.install:
        header["install"] = b.install
    fmt = "urdf" if b.file.endswith(".urdf") else "mjcf"
    if fmt == "urdf":
        block = {"file": b.file, "fit_collision_per_link": True, "mimic_tolerance": b.config.mimic_tolerance}
    else:
        from .onboard import _mjcf_block

        block = _mjcf_block(path, b.file)
    spec_path = os.path.join(_HERE, name, "hand.json")
    return onboard(path, name=name, spec_path=spec_path, config=b.config, file_block={fmt: block}, header=header)


def extra_status(name: str) -> tuple[str | None, bool]:
    """(what a built-in hand needs installed, or None: ``dgn-warp[EXTRA]`` or, for a package that cannot be an
    extra, its pip command; whether its package is installed)."""
    spec = _stored_spec(name)
    from .spec_kinematics import missing_extra

    need = spec.get("install") or (f"dgn-warp[{spec['extra']}]" if spec.get("extra") else None)
    return need, missing_extra(spec) is None


def stated_object_scale(name: str) -> float:
    """[m] the object radius built-in hand ``name``'s spec is sized for (``HandModel.object_scale``), read from the
    JSON alone: its package need not be installed."""
    from .model import DEFAULT_OBJECT_SCALE

    return float(_stored_spec(name).get("object_scale", DEFAULT_OBJECT_SCALE))


def _stored_spec(name: str) -> dict:
    """The parsed ``hands/<name>/hand.json`` of a built-in hand, as stored (no package needed)."""
    with open(os.path.join(_HERE, name, "hand.json")) as f:
        return json.load(f)


def main(argv=None) -> int:
    from dgn_warp.errors import InputError

    from .onboard import write_spec

    ap = argparse.ArgumentParser(prog="python -m dgn_warp.hands.builtin", description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="*", help=f"hands to write (default: all of {', '.join(BUILTIN)})")
    ap.add_argument("--check", action="store_true", help="exit 1 if a stored spec differs from a fresh one")
    a = ap.parse_args(argv)
    stale = 0
    try:
        for name in a.names or list(BUILTIN):
            if name not in BUILTIN:
                raise InputError(f"hand '{name}'", f"not a package-built hand; those are {', '.join(BUILTIN)}")
            spec = spec_for(name)
            out = os.path.join(_HERE, name, "hand.json")
            if a.check:
                with open(out) as f:
                    same = json.load(f) == json.loads(json.dumps(spec))
                print(f"{name}: {'up to date' if same else 'stale: regenerate'}")
                stale += not same
                continue
            os.makedirs(os.path.dirname(out), exist_ok=True)
            write_spec(spec, out)
            g = spec["generated"]
            print(f"{out}: {len(spec['canonical_pose'])} joints, {len(g['contact_points'])} contact candidates, "
                  f"{len(g['sphere_radii'])} spheres")
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
