"""Synthesis of one hand on one object: initialize, anneal, evaluate, filter, in batches that reuse their buffers.

:class:`Synthesizer` is built once per (hand, object, device, config): it samples the object's surface, uploads
the hand and object, places the palm anchors and sizes the batches. :meth:`Synthesizer.run` then optimizes every
grasp; its energy and optimizer buffers (one set per batch shape, at most two: full batches and the last one) and,
on CUDA, the step's captured graph stay with the synthesizer, so a second run allocates and captures nothing.
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np
import warp as wp

from dgn_warp.annealing import Annealer, AnnealingConfig
from dgn_warp.config import SynthesisConfig
from dgn_warp.energy_terms import DEFAULT_TERMS, EnergyTerm
from dgn_warp.filter import passes_filter
from dgn_warp.grasp_energy import GraspEnergy
from dgn_warp.grasps import GraspSet
from dgn_warp.hand_arrays import HandArrays
from dgn_warp.hands import HandModel
from dgn_warp.initialization import PalmAnchors, initial_poses
from dgn_warp.object_arrays import ObjectArrays
from dgn_warp.pose import grasps_from_poses
from dgn_warp.progress import progress_bar
from dgn_warp.random_streams import GraspKeys, Stream, job_key, job_stream_seed

CUDA_READOUT_STEPS = 250  # fewest steps between progress readouts on CUDA (each one waits for the device)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SynthesisResult:
    """What one :meth:`Synthesizer.run` produced. Timings are seconds; sizes are counts and bytes, kept apart."""

    grasps: GraspSet  # every grasp, with its energy terms and filter flag
    contact_indices: np.ndarray  # (N, n_contact) int32, indices into the hand's contact candidates
    contact_points: np.ndarray  # (N, n_contact, 3) float32 [m], the final contact points in the object frame
    device: str
    batch_size: int  # grasps optimized together
    bytes_per_grasp: int  # [B] device memory one grasp of a batch needs (energy and optimizer buffers, gradients)
    # [s] "setup" (building the synthesizer: sampling, upload, anchors, memory probe; counted in its first result
    # only, 0 in later ones, so that summing results gives the wall time), "init", "optimize", "evaluate"
    timings: dict[str, float]


def memory_per_grasp(hand_arrays: HandArrays, obj_arrays: ObjectArrays, n_contact: int = 4,
                     terms: tuple[EnergyTerm, ...] = DEFAULT_TERMS, annealing: AnnealingConfig | None = None) -> int:
    """Device bytes one grasp needs in a batch (energy and optimizer buffers, gradients included); ``annealing``
    (default: AnnealingConfig() with ``n_contact``) decides the optimizer's buffers, the refinement's among them."""
    probe = 8
    energy = GraspEnergy(hand_arrays, obj_arrays, probe, n_contact, terms)
    opt = Annealer(energy, annealing or AnnealingConfig(n_contact=n_contact))
    total = 0
    for v in (*energy.device_arrays(), *vars(opt).values()):
        if isinstance(v, wp.array) and v.shape and v.shape[0] == probe:
            total += v.capacity + (v.grad.capacity if v.grad is not None else 0)
    return total // probe


def auto_batch_size(n_total: int, per_grasp: int, device) -> int:
    """All grasps on the CPU; on CUDA as many as fit in half the free memory (at most 131072)."""
    if not device.is_cuda:
        return n_total
    fit = int(0.5 * device.free_memory // max(per_grasp, 1))
    return max(1, min(n_total, fit, 131072))


def object_code(obj) -> str:
    """The name an object's grasps are keyed by: its file name without the extension, or the built-in name."""
    return os.path.splitext(obj.name)[0] or obj.name


class Synthesizer:
    """Synthesizes ``config.num_grasps`` grasps of ``hand`` on ``obj`` (an :class:`~dgn_warp.objects.ObjectAsset`).

    Grasp i's random streams are keyed by (``config.seed``, ``code``, ``obj.scale``, i), ``code`` defaulting to
    :func:`object_code`; on the CPU the result is therefore bit-identical whatever ``config.batch_size`` is, and
    the same for every run.
    """

    def __init__(self, hand: HandModel, obj, config: SynthesisConfig = SynthesisConfig(), *, device=None,
                 code: str | None = None):
        from dgn_warp.sampling import sample_surface_points

        t0 = time.perf_counter()
        self.hand, self.obj, self.config = hand, obj, config
        self.device = device = wp.get_device(device)
        self.job = job_key(config.seed, object_code(obj) if code is None else code, obj.scale)
        points_seed = job_stream_seed(self.job, Stream.OBJECT_POINTS)
        surface = sample_surface_points(obj, config.object_points, seed=points_seed)
        self.object_arrays = ObjectArrays.upload(obj, surface, device)
        self.hand_arrays = HandArrays.upload(hand, device)
        self.num_grasps = n_total = int(config.num_grasps)
        self.anchors = PalmAnchors.build(obj, n_total,
                                         seed=job_stream_seed(self.job, Stream.PALM_ANCHORS), config=config.init)
        self.bytes_per_grasp = memory_per_grasp(self.hand_arrays, self.object_arrays, config.annealing.n_contact,
                                                config.terms, config.annealing)
        self.batch_size = int(config.batch_size or auto_batch_size(n_total, self.bytes_per_grasp, device))
        self._optimizers: dict[int, Annealer] = {}  # batch size -> its energy and optimizer buffers (and graph)
        self._setup_seconds = time.perf_counter() - t0  # the memory probe included: its first launch may be slow

    def _optimizer(self, n: int) -> Annealer:
        if n not in self._optimizers:
            ac = self.config.annealing
            energy = GraspEnergy(self.hand_arrays, self.object_arrays, n, ac.n_contact, self.config.terms,
                                 snap_contacts=ac.snap_probability > 0.0)
            self._optimizers[n] = Annealer(energy, ac)
        return self._optimizers[n]

    def run(self, *, progress: bool = True) -> SynthesisResult:
        """Optimize every grasp, batch by batch; return them all with their energy terms and filter flags."""
        config, hand, device = self.config, self.hand, self.device
        ac = config.annealing
        n_total, batch = self.num_grasps, self.batch_size
        # each progress readout synchronizes the device; on CUDA a step takes microseconds, so read rarely there
        readout = config.progress_interval if not device.is_cuda else max(config.progress_interval,
                                                                          CUDA_READOUT_STEPS)
        results, contact_idx, contact_pts = [], [], []
        t_init = t_opt = t_eval = 0.0
        for b0 in range(0, n_total, batch):
            n = min(batch, n_total - b0)
            t = time.perf_counter()
            keys = GraspKeys.of(self.job, np.arange(b0, b0 + n))
            pose0 = initial_poses(hand, self.anchors, keys, config.init)
            draw = keys.distinct_integers if ac.distinct_contacts else keys.integers
            contacts0 = draw(Stream.INITIAL_CONTACTS, ac.n_contact, len(hand.contact_link))
            opt = self._optimizer(n)
            energy = opt.energy
            opt.reset(pose0, contacts0, keys)
            t_init += time.perf_counter() - t
            t = time.perf_counter()
            desc = f"synth {b0 // batch + 1}/{-(-n_total // batch)}" if n_total > batch else "synth"
            with progress_bar(ac.steps, desc, "step", progress) as bar:
                for s in range(ac.steps):
                    opt.step()
                    if (s + 1) % readout == 0 or s + 1 == ac.steps:
                        acc = opt.accepted.numpy()
                        e = opt.current_energy.numpy()
                        bar.set_postfix_str(f"E={np.nanmean(e):.3f} accept={acc.mean():.0%}", refresh=False)
                        bar.update((s + 1) - bar.n)
            opt.refine()  # AnnealingConfig.refine_steps; nothing when 0
            wp.synchronize_device(device)
            t_opt += time.perf_counter() - t
            t = time.perf_counter()
            opt.final_evaluation()
            terms = energy.terms_numpy()
            pen = energy.penetration_depth(hand_surface=config.filter.hand_surface_samples)
            cdist = np.abs(energy.contact_dist.numpy()).max(axis=1)
            passed = passes_filter(terms, cdist, pen, config.filter, config.terms)
            pose = opt.pose.numpy()
            # copies: on the CPU .numpy() is a view of buffers the next batch overwrites
            contact_idx.append(opt.contacts.numpy().copy())
            contact_pts.append(energy.contact_pos.numpy().copy())
            batch_grasps = grasps_from_poses(hand, pose, energy.energy.numpy(), terms, passed, cdist, pen)
            if config.filter.closure_friction is not None:  # FilterConfig.closure_friction: after the other tests
                from dgn_warp.contacts import selected_q1  # trimesh's queries: loaded only when asked for

                batch_grasps.closure_q1 = selected_q1(hand, self.obj, batch_grasps, passed,
                                                      config.filter.closure_friction)
                batch_grasps.passed_filter &= batch_grasps.closure_q1 > 0
            results.append(batch_grasps)
            t_eval += time.perf_counter() - t
        setup, self._setup_seconds = self._setup_seconds, 0.0
        return SynthesisResult(grasps=GraspSet.concatenate(results),
                               contact_indices=np.concatenate(contact_idx).astype(np.int32),
                               contact_points=np.concatenate(contact_pts).astype(np.float32),
                               device=str(device), batch_size=batch, bytes_per_grasp=int(self.bytes_per_grasp),
                               timings={"setup": setup, "init": t_init, "optimize": t_opt, "evaluate": t_eval})


def synthesize(hand: HandModel, obj, config: SynthesisConfig = SynthesisConfig(), *, device=None,
               progress: bool = True, code: str | None = None) -> SynthesisResult:
    """One-shot synthesis: ``Synthesizer(hand, obj, config, device=device, code=code).run(progress=progress)``.

    Build a :class:`Synthesizer` instead to run again without reallocating buffers or recapturing graphs.
    """
    return Synthesizer(hand, obj, config, device=device, code=code).run(progress=progress)
