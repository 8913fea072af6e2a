"""Warp kernels and ``wp.func``s of dgn-warp. Nothing here launches anything: orchestration lives in ``dgn_warp``.

Installed as ``dgn_warp.kernels``: pyproject.toml's ``package-dir`` maps this folder (``kernels/``) there, so import
it by that name, after ``pip install -e .``.

Modules:
    geometry      rotations (6D, axis-angle) and primitive signed distances
    fk            batched forward kinematics: pose vectors -> link frames
    object_sdf    the object's signed distance and normal on a ``wp.Mesh``
    energy        the DexGraspNet energy terms E_fc, E_dis, E_pen, E_spen, E_joints and their weighted sum
    annealing     the optimizer step: RMSProp proposal, contact resampling, Metropolis acceptance
    penetration   non-differentiable depth queries used by the filter and validation

Array conventions: the batch (grasps) is the leading dimension; lengths are metres, angles radians. A hand pose
vector is ``(3 translation [m], 6D rotation (first two columns of R), J joint angles [rad])``; its layout is
``dgn_warp.pose``, whose constants the kernels index it with.
"""
