"""dgn-warp: dexterous grasp synthesis at dataset scale, in NVIDIA Warp.

The public API (each name has this one import path)::

    import dgn_warp as dgn
    hand = dgn.load_hand("shadow")
    obj = dgn.load_object("mug", scale=0.1)            # or a mesh file path
    synth = dgn.Synthesizer(hand, obj, dgn.SynthesisConfig(num_grasps=64), device="cpu")   # buffers, graph
    result = synth.run()                                  # SynthesisResult: .grasps (a GraspSet), .timings [s]
    validator = dgn.Validator(hand, obj, dgn.ValidationConfig(), device="cpu")  # object arrays, Newton models
    checked = validator.validate(result.grasps, mask=result.grasps.passed_filter)  # ValidationResult, Q1 too
    dgn.write_grasp_stage("grasps.usda", checked.grasps, hand=hand, obj=obj,
                          validation_protocol=checked.protocol.value)
    stage = dgn.read_grasp_stage("grasps.usda")          # GraspStage: .grasps, .obj (ObjectAsset), .validation_protocol

``dgn.synthesize(hand, obj, config)`` and ``dgn.validate_grasps(hand, obj, grasps)`` are the one-shot forms.

Kernels and ``wp.func``s for use from other Warp code live in :mod:`dgn_warp.kernels`; the batched energy with
preallocated buffers is :class:`dgn_warp.GraspEnergy`.
"""

from __future__ import annotations

import importlib

__version__ = "0.2.0"

_EXPORTS = {
    "InputError": "dgn_warp.errors",
    "HandModel": "dgn_warp.hands",
    "load_hand": "dgn_warp.hands",
    "builtin_hands": "dgn_warp.hands",
    "ObjectAsset": "dgn_warp.objects",
    "load_object": "dgn_warp.objects",
    "builtin_objects": "dgn_warp.objects",
    "convex_decomposition": "dgn_warp.convex_parts",
    "GraspSet": "dgn_warp.grasps",
    "SynthesisConfig": "dgn_warp.config",
    "AnnealingConfig": "dgn_warp.annealing",
    "InitConfig": "dgn_warp.initialization",
    "EnergyTerm": "dgn_warp.energy_terms",
    "ForceClosure": "dgn_warp.energy_terms",
    "ContactDistance": "dgn_warp.energy_terms",
    "Penetration": "dgn_warp.energy_terms",
    "SelfPenetration": "dgn_warp.energy_terms",
    "JointLimits": "dgn_warp.energy_terms",
    "FilterConfig": "dgn_warp.filter",
    "GraspEnergy": "dgn_warp.grasp_energy",
    "Synthesizer": "dgn_warp.pipeline.synthesizer",
    "SynthesisResult": "dgn_warp.pipeline.synthesizer",
    "synthesize": "dgn_warp.pipeline.synthesizer",
    "ValidationConfig": "dgn_warp.validation",
    "ValidationProtocol": "dgn_warp.validation",
    "Validator": "dgn_warp.pipeline.validator",
    "ValidationResult": "dgn_warp.pipeline.validator",
    "validate_grasps": "dgn_warp.pipeline.validator",
    "DatasetConfig": "dgn_warp.dataset.config",
    "RunnerConfig": "dgn_warp.dataset.config",
    "scales_for_hand": "dgn_warp.dataset.config",
    "build_dataset": "dgn_warp.dataset.build",
    "evaluate_dataset": "dgn_warp.dataset.export",
    "export_dexgraspnet": "dgn_warp.dataset.export",
    "write_grasp_stage": "dgn_warp.stages",
    "read_grasp_stage": "dgn_warp.stages",
    "GraspStage": "dgn_warp.stages",
    "check_grasp_stage": "dgn_warp.stages",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    # Lazy: `import dgn_warp` stays cheap; Warp, trimesh and pxr load on first use.
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'dgn_warp' has no attribute '{name}'")


def __dir__():
    return __all__
