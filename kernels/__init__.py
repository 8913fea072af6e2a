"""Warp kernels and ``wp.func``s of dgn-warp. Nothing here launches anything: orchestration lives in ``dgn_warp``.

Installed as ``dgn_warp.kernels``: pyproject.toml's ``package-dir`` maps this folder (``kernels/``) there, so import
it by that name, after ``pip install -e .``.

Modules:
    geometry      rotations (6D, axis-angle) and primitive signed distances
    fk            batched forward kinematics: pose vectors -> link frames
    object_sdf    the object's signed distance and normal on a ``wp.Mesh``
    contact_queries  the contacts' mesh queries off the tape: nearest faces and sides, snapping
    energy        the contacts and the DexGraspNet energy terms E_fc, E_dis, E_pen, E_spen, E_joints, weighted
    contact_forces  the best contact force magnitudes of the force-closure term (ForceClosure.force_ratio)
    annealing     the optimizer step: RMSProp proposal, contact resampling, Metropolis acceptance
    penetration   depth queries (filter, validation) and the fused E_pen and E_spen kernels with hand-written
                  adjoints
    validation    per-world set-up and end-of-run measurements of the Newton validation

Kernel conventions (MuJoCo Warp's): parameters in three commented groups, ``# Model:`` (the hand's and the object's
constant arrays and the launch's settings, plain names), ``# Inputs:`` (per-grasp data read, ``_in``) and
``# Outputs:`` (arrays written, ``_out``; an array updated in place or accumulated into is an output and is passed
in ``outputs=``); call sites list them in that order. Flags are ``bool``. Modules never on a ``wp.Tape`` set
``enable_backward=False`` module-wide.

Array conventions: the batch (grasps) is the leading dimension; lengths are metres, angles radians. A hand pose
vector is ``(3 translation [m], 6D rotation (first two columns of R), J joint angles [rad])``; its layout is
``dgn_warp.pose``, whose constants the kernels index it with.
"""
