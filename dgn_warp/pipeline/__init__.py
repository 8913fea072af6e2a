"""The pipeline: config -> object -> result, for every stage a caller runs (after cuRobo's IKSolverConfig ->
IKSolver -> IKResult).

- :class:`~dgn_warp.pipeline.synthesizer.Synthesizer` (``synthesizer.py``): built once per (hand, object,
  device, :class:`~dgn_warp.config.SynthesisConfig`); keeps its device buffers and, on CUDA, its captured step
  graph across batches and runs; :meth:`~dgn_warp.pipeline.synthesizer.Synthesizer.run` returns a
  :class:`~dgn_warp.pipeline.synthesizer.SynthesisResult`.
- :class:`~dgn_warp.pipeline.validator.Validator` (``validator.py``): built once per (hand, object, device,
  :class:`~dgn_warp.validation.ValidationConfig`); keeps the object's device arrays, collision parts and Newton
  models; :meth:`~dgn_warp.pipeline.validator.Validator.validate` returns a
  :class:`~dgn_warp.pipeline.validator.ValidationResult` (a new GraspSet; the input is never changed), Q1
  included.

The CLI, the dataset runner and the benchmarks call these; they call the stage modules below them (energy,
annealing, filter, validation runner, contacts), never the other way round. Each public name has one import path:
the module that defines it (``dgn_warp.<Name>`` resolves to it).
"""
