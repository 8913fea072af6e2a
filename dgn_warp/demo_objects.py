"""Built-in demo objects, built in code with manifold3d so they need no files and are always watertight.

Each builder returns ``(vertices (V, 3) float64, faces (F, 3) int32)`` in arbitrary units; :func:`dgn_warp.objects.
load_object` centres and normalizes them to the unit sphere and applies the scale, so only proportions matter here.
Proportions are chosen so that at the default scale (0.1 m, the radius of the normalized object) every object is a
hand-sized, graspable thing. Circle segment counts are given explicitly (never manifold3d's global defaults) so the
geometry, and with it the content hash and every cache keyed on it, is the same on every run.
"""

from __future__ import annotations

import numpy as np


def _to_arrays(m) -> tuple[np.ndarray, np.ndarray]:
    if m.status().name != "NoError" or m.is_empty():
        raise RuntimeError(f"built-in object construction failed: {m.status()}")  # a bug, not a user mistake
    mesh = m.to_mesh64()
    vertices = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int32)
    return np.ascontiguousarray(vertices), np.ascontiguousarray(faces)


def _mug():
    """A cylindrical cup (outer radius 0.4, height 1) hollowed by a CSG difference, with a torus handle.

    At scale 0.1 the cup is ~9.5 cm across and the handle leaves a ~2.6 cm finger gap.
    """
    from manifold3d import CrossSection, Manifold

    outer = Manifold.cylinder(1.0, 0.4, 0.4, 64)
    # the cavity overshoots the rim so the difference does not leave a zero-thickness skin at the top
    cavity = Manifold.cylinder(1.1, 0.35, 0.35, 64).translate((0.0, 0.0, 0.07))
    # torus around z, then stood up in the xz plane and pushed so that its inner half sinks into the wall
    torus = Manifold.revolve(CrossSection.circle(0.06, 24).translate((0.22, 0.0)), 48)
    handle = torus.rotate((90.0, 0.0, 0.0)).translate((0.44, 0.0, 0.5))
    # subtract the cavity after the union so the handle does not poke into the cup
    return _to_arrays((outer + handle) - cavity)


def _bottle():
    """A solid bottle revolved from a profile: body radius 0.32, shoulder, neck radius 0.12, a cap lip."""
    from manifold3d import CrossSection, Manifold

    # (radius, height) counter-clockwise in the xy plane of the cross-section; revolve maps y to z
    profile = np.array(
        [
            (0.0, 0.0),
            (0.30, 0.0),
            (0.32, 0.02),
            (0.32, 0.58),
            (0.28, 0.68),
            (0.13, 0.80),
            (0.12, 0.84),
            (0.12, 0.96),
            (0.135, 0.96),
            (0.135, 1.06),
            (0.0, 1.06),
        ],
        dtype=np.float64,
    )
    return _to_arrays(Manifold.revolve(CrossSection([profile]), 64))


def _plate():
    """A flat disc: radius 1, thickness 0.08, i.e. ~20 cm across and ~8 mm thick at scale 0.1."""
    from manifold3d import Manifold

    return _to_arrays(Manifold.cylinder(0.08, 1.0, 1.0, 96, center=True))


def _box():
    """A cuboid 1 x 0.7 x 0.45: ~15 x 11 x 7 cm at scale 0.1."""
    from manifold3d import Manifold

    return _to_arrays(Manifold.cube((1.0, 0.7, 0.45), center=True))


def _sphere():
    from manifold3d import Manifold

    return _to_arrays(Manifold.sphere(1.0, 48))


def _cylinder():
    """A can: radius 0.45, height 1.6."""
    from manifold3d import Manifold

    return _to_arrays(Manifold.cylinder(1.6, 0.45, 0.45, 64, center=True))


BUILDERS = {
    "box": _box,
    "bottle": _bottle,
    "cylinder": _cylinder,
    "mug": _mug,
    "plate": _plate,
    "sphere": _sphere,
}


def build(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float64 and faces (F, 3) int32 of the built-in object ``name`` (a key of BUILDERS)."""
    return BUILDERS[name]()

