"""Datasets: many objects x scales, synthesized by a pool of worker processes (or Ray tasks), resumable.

A *job* is one (object, scale). Its output folder ``DIR`` holds::

    DIR/stages/<object>/<object>_scale<s>.usda   one grasp stage per finished job (stages/FORMAT.md)
    DIR/jobs/<object>_scale<s>.json              the job's record: status, counts, timings, settings, version
    DIR/index.json                               every record, merged (rebuilt from jobs/ on every run)
    DIR/dataset.usda                             a stage whose prims load every finished job's stage as a payload

Why it is safe to kill at any moment: a worker writes its job's stage to a temporary file and renames it into
place, and only then writes the job's record the same way. A record names a stage that is complete; a stage
without a record (killed between the two renames) is simply redone. Temporary files are dot-files named
``.tmp-*`` and are removed by the next run. Workers never touch ``index.json``: only the driver writes it, from
the records, so no lock serializes the workers.

Why the results do not depend on how the work is split: every grasp's random numbers come from
:mod:`dgn_warp.random_streams`, keyed by (seed, object code, scale, grasp index). On the CPU a dataset is
bit-identical whatever the number of workers, the batch size, the job order, or how often it was resumed.

The modules, in the order a run uses them: ``config`` (DatasetConfig, RunnerConfig, Job, JobStatus),
``inputs`` (meshes, scales, workers, the output folder), ``records`` (job records, the index, the dataset stage),
``job`` (one job: the pipeline, then its stage and record), ``workers`` (the process pool and Ray), ``build``
(build_dataset and its summary), ``export`` (reading a dataset back: DexGraspNet's layout, the quality table).

Heavy packages (Warp, pxr, Ray) are imported inside the functions that need them: a spawned worker imports this
package before it pins its GPU, so nothing here may start CUDA on import.
"""
