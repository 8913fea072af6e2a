"""Keyed random streams: every random number a grasp uses is a pure function of where it belongs.

A *job* is one (seed, object, scale); its key is a 64-bit hash of those three. A grasp's key is the job key
mixed with the grasp's index in the job. Each use of randomness (initial pose, initial contacts, contact
resampling, Metropolis acceptance) has its own :class:`Stream`, and the j-th draw of a stream is a hash of
(grasp key, stream, j). Nothing depends on which batch, worker or run a grasp is computed in, so a dataset comes
out the same however the work is split, ordered or resumed.

The hash is SplitMix64's finalizer (Steele, Lea and Flood, OOPSLA 2014): a bijection on 64-bit words whose
outputs pass BigCrush when fed a counter. On the host it is evaluated in vectorized numpy (unsigned arithmetic
wraps modulo 2^64); inside kernels the per-grasp, per-stream 32-bit seeds from :meth:`GraspKeys.kernel_seed` feed
Warp's own ``wp.rand_init(seed, offset)`` with the step and element as the offset.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import math

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)  # SplitMix64's increment: 2^64 / golden ratio, odd


class Stream(enum.IntEnum):
    """What a stream of random numbers is used for; each gets draws independent of every other's."""

    PALM_ANCHORS = 1  # per job: hull surface samples and the farthest-point start
    INITIAL_POSE_UNIFORM = 2  # per grasp: cone angle, roll, back-off gap
    INITIAL_POSE_NORMAL = 3  # per grasp: cone axis, joint jitter
    INITIAL_CONTACTS = 4  # per grasp: the first contact indices
    CONTACT_RESAMPLING = 5  # per grasp, in the kernel: which contacts are redrawn at each step, and to what
    METROPOLIS = 6  # per grasp, in the kernel: the acceptance draw at each step
    INITIAL_ROLL = 7  # per grasp: whether InitConfig.pinch_roll rolls it, which way round, and its jitter
    # per job: E_pen's object surface samples. Their own stream, never the bare seed: the validator's penetration
    # gate draws its samples with seed 0, and at seed 0 the two sets would be the same points, so that a kept grasp
    # pressing between them would pass both tests by construction (benchmarks/RESULTS.md, "The validator's
    # penetration points")
    OBJECT_POINTS = 8


def _mix(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finalizer, elementwise on uint64 arrays."""
    x = np.asarray(x, dtype=np.uint64)
    with np.errstate(over="ignore"):
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return x ^ (x >> np.uint64(31))


def job_key(seed: int, object_code: str, scale: float) -> int:
    """64-bit key of one (seed, object, scale). ``scale`` [m] enters by its exact binary value."""
    text = f"{int(seed)}\x00{object_code}\x00{float(scale).hex()}"
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "little")


def job_stream_seed(key: int, stream: Stream) -> int:
    """A non-negative 63-bit seed for numpy/trimesh generators used once per job (e.g. hull sampling)."""
    mixed = _mix(np.array([key], dtype=np.uint64) ^ _mix(np.array([int(stream)], dtype=np.uint64) * _GOLDEN))
    return int(mixed[0] >> np.uint64(1))


@dataclasses.dataclass(frozen=True)
class GraspKeys:
    """The keys of some grasps of one job: ``index`` (n,) their indices in the job, ``key`` (n,) uint64."""

    index: np.ndarray
    key: np.ndarray

    @classmethod
    def of(cls, job: int, index) -> "GraspKeys":
        index = np.asarray(index, dtype=np.int64).reshape(-1)
        if index.size and index.min() < 0:
            raise ValueError("grasp indices must be non-negative")
        with np.errstate(over="ignore"):
            key = _mix(np.uint64(job) ^ _mix(index.astype(np.uint64) * _GOLDEN + _GOLDEN))
        return cls(index=index, key=key)

    def __len__(self) -> int:
        return len(self.index)

    def _stream_keys(self, stream: Stream) -> np.ndarray:
        with np.errstate(over="ignore"):
            return _mix(self.key ^ _mix(np.uint64(int(stream)) * _GOLDEN))

    def bits(self, stream: Stream, count: int) -> np.ndarray:
        """(n, count) uint64: draws 0..count-1 of ``stream`` for every grasp (SplitMix64's output sequence)."""
        k = self._stream_keys(stream)
        j = np.arange(1, count + 1, dtype=np.uint64)
        with np.errstate(over="ignore"):
            return _mix(k[:, None] + j[None, :] * _GOLDEN)

    def uniform(self, stream: Stream, count: int) -> np.ndarray:
        """(n, count) float64, uniform in [0, 1) with 53 random bits each."""
        return (self.bits(stream, count) >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))

    def normal(self, stream: Stream, count: int) -> np.ndarray:
        """(n, count) float64 standard normals (Box-Muller over 2*count uniforms of the stream)."""
        u = self.uniform(stream, 2 * count)
        radius = np.sqrt(-2.0 * np.log1p(-u[:, :count]))  # 1 - u lies in (0, 1]: the log is finite
        return radius * np.cos(2.0 * math.pi * u[:, count:])

    def integers(self, stream: Stream, count: int, high: int) -> np.ndarray:
        """(n, count) int64 in [0, high). The bias of taking 64 bits modulo ``high`` is below high / 2^64."""
        return (self.bits(stream, count) % np.uint64(high)).astype(np.int64)

    def distinct_integers(self, stream: Stream, count: int, high: int) -> np.ndarray:
        """(n, count) int64 in [0, high), distinct within each row: the first ``count`` of a random permutation
        (the order of ``high`` uniforms of the stream). ``count`` must not exceed ``high``."""
        if count > high:
            raise ValueError(f"cannot draw {count} distinct integers below {high}")
        return np.argsort(self.uniform(stream, high), axis=1, kind="stable")[:, :count].astype(np.int64)

    def kernel_seed(self, stream: Stream) -> np.ndarray:
        """(n,) int32 seeds for ``wp.rand_init(seed, offset)`` inside kernels, one per grasp and stream."""
        return (self._stream_keys(stream) >> np.uint64(32)).astype(np.uint32).view(np.int32)
