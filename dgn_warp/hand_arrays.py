"""A :class:`~dgn_warp.hands.HandModel` uploaded to a Warp device, in the layout the kernels expect."""

from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from dgn_warp.hands import GeomType, HandModel
from dgn_warp.hands.kinematics import quat_to_matrix
from dgn_warp.kernels.fk import MAX_CHAIN
from dgn_warp.sampling import hand_surface_samples

# [m] spacing of the hand surface samples that FilterConfig / ValidationConfig.hand_surface_samples and
# Penetration.surface_weight measure (the validator's own contact samples are as far apart,
# ValidationConfig.sample_spacing). 3 mm finds the 1.7-3 mm a mug's rim reaches into a flat finger link
# as well as 1 mm does, where the mug's 2000 surface samples, ~7 mm apart, find 0-0.2 mm (benchmarks/RESULTS.md).
SURFACE_SAMPLE_SPACING = 0.003


def link_chains(hand: HandModel) -> np.ndarray:
    """(L, MAX_CHAIN) int32: for each link, the links from the root's child down to itself, -1 padded."""
    out = np.full((hand.num_links, int(MAX_CHAIN)), -1, dtype=np.int32)
    for li in range(hand.num_links):
        chain = []
        a = li
        while a > 0:
            chain.append(a)
            a = int(hand.link_parent[a])
        chain.reverse()
        if len(chain) > int(MAX_CHAIN):
            raise ValueError(f"hand '{hand.name}': link chain of {hand.link_names[li]} is longer than {MAX_CHAIN}")
        out[li, : len(chain)] = chain
    return out


def geom_bounds(hand: HandModel) -> np.ndarray:
    """(G,) [m] bounding-sphere radius of each collision primitive about its centre."""
    s = hand.geom_size
    return np.where(hand.geom_type == GeomType.CAPSULE, s[:, 0] + s[:, 1],
                    np.where(hand.geom_type == GeomType.BOX, np.linalg.norm(s, axis=1), s[:, 0])) + 1e-4


def sphere_partners(pairs: np.ndarray, n_sphere: int) -> tuple[np.ndarray, np.ndarray]:
    """The sphere pairs as adjacency lists: (S + 1,) int32 starts and (2 n_pair,) int32 partners, each pair listed
    under both of its spheres, partners in pair order (the layout of ``self_penetration.self_penetration_fused``)."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    owner = np.concatenate([pairs[:, 0], pairs[:, 1]])
    other = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.argsort(owner, kind="stable")
    start = np.searchsorted(owner[order], np.arange(n_sphere + 1), side="left")
    return start.astype(np.int32), other[order].astype(np.int32)


def sphere_partner_groups(start: np.ndarray, partner: np.ndarray, sphere_link: np.ndarray,
                          sphere_center: np.ndarray, sphere_radius: np.ndarray):
    """Each sphere's partner list cut into runs of partners on one link, with a bounding sphere per run, for the
    broad phase of ``self_penetration.self_penetration_fused``: a run whose bound is apart from the sphere holds
    no overlapping pair. Returns ``group_start`` (S + 1,) int32 (sphere a's runs are [group_start[a],
    group_start[a + 1])), ``group_end`` (G,) int32 (run j covers partner entries [group_end[j - 1], group_end[j]),
    from ``start[a]`` for a's first run), ``group_rep`` (G,) int32 (the run's member sphere the bound is centred
    on) and ``group_radius`` (G,) float32 [m] (reaches every member's surface from the rep's centre, the members
    being rigid on one link, plus 1 um for float rounding)."""
    sphere_center = np.asarray(sphere_center, np.float64)
    group_start, group_end, group_rep, group_radius = [0], [], [], []
    for a in range(len(start) - 1):
        members = partner[start[a]:start[a + 1]]
        cuts = np.flatnonzero(np.diff(sphere_link[members]) != 0) + 1
        for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, len(members)]):
            run = members[lo:hi]
            # the rep that gives the tightest bound, over the run's own members
            reach = (np.linalg.norm(sphere_center[run][:, None] - sphere_center[run][None], axis=2)
                     + sphere_radius[run][None])
            best = int(np.argmin(reach.max(axis=1)))
            group_end.append(start[a] + hi)
            group_rep.append(run[best])
            group_radius.append(reach[best].max() + 1e-6)
        group_start.append(len(group_end))
    return (np.array(group_start, np.int32), np.array(group_end, np.int32), np.array(group_rep, np.int32),
            np.array(group_radius, np.float32))


@dataclasses.dataclass
class HandArrays:
    model: HandModel  # the hand these arrays are the device copy of
    device: wp.context.Device
    link_chain: wp.array
    offset_rot: wp.array
    offset_pos: wp.array
    link_joint: wp.array
    joint_axis: wp.array
    joint_anchor: wp.array
    joint_lower: wp.array
    joint_upper: wp.array
    geom_link: wp.array
    geom_rot: wp.array
    geom_pos: wp.array
    geom_type: wp.array
    geom_size: wp.array
    geom_bound: wp.array
    cand_link: wp.array
    cand_point: wp.array
    cand_group_start: wp.array  # (K,) first entry in cand_by_link of the candidates on each candidate's link
    cand_group_end: wp.array  # (K,) one past the last
    cand_by_link: wp.array  # (K,) candidate indices ordered by link
    sphere_link: wp.array
    sphere_center: wp.array
    surface_link: wp.array  # (P,) link of each hand surface sample (the optional penetration measure's)
    surface_point: wp.array  # (P,) [m] link frame, SURFACE_SAMPLE_SPACING apart on the primitives' outer surface
    sphere_radius: wp.array
    sphere_pairs: wp.array
    sphere_partner_start: wp.array  # (S + 1,) each sphere's partners in sphere_partner: [start[a], start[a + 1])
    sphere_partner: wp.array  # (2 n_pair,) the other sphere of every pair, listed under both of its spheres
    sphere_group_start: wp.array  # (S + 1,) each sphere's runs of partners on one link (sphere_partner_groups)
    sphere_group_end: wp.array  # (G,) one past each run's last entry in sphere_partner
    sphere_group_rep: wp.array  # (G,) the member sphere each run's bound is centred on
    sphere_group_radius: wp.array  # (G,) [m] each run's bound radius about its rep's centre
    coupling_follower: wp.array
    coupling_leader: wp.array
    coupling_ratio: wp.array
    coupling_tolerance: wp.array

    @classmethod
    def upload(cls, hand: HandModel, device=None) -> "HandArrays":
        device = wp.get_device(device)
        f32 = np.float32

        def arr(a, dtype):
            return wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)

        by_link = np.argsort(hand.contact_link, kind="stable").astype(np.int32)
        sorted_link = hand.contact_link[by_link]
        group_start = np.searchsorted(sorted_link, hand.contact_link, side="left").astype(np.int32)
        group_end = np.searchsorted(sorted_link, hand.contact_link, side="right").astype(np.int32)
        c = np.array(hand.couplings, dtype=np.float64).reshape(-1, 4)
        s_link, s_point, _ = hand_surface_samples(hand, SURFACE_SAMPLE_SPACING, outer_only=True)
        partner_start, partner = sphere_partners(hand.sphere_pairs, len(hand.sphere_radius))
        groups = sphere_partner_groups(partner_start, partner, hand.sphere_link, hand.sphere_center,
                                       hand.sphere_radius)
        return cls(
            model=hand,
            device=device,
            link_chain=arr(link_chains(hand), int),
            offset_rot=arr(quat_to_matrix(hand.link_offset_quat).astype(f32), wp.mat33),
            offset_pos=arr(hand.link_offset_pos.astype(f32), wp.vec3),
            link_joint=arr(hand.link_joint.astype(np.int32), int),
            joint_axis=arr(hand.joint_axis.astype(f32), wp.vec3),
            joint_anchor=arr(hand.joint_pos.astype(f32), wp.vec3),
            joint_lower=arr(hand.joint_lower.astype(f32), float),
            joint_upper=arr(hand.joint_upper.astype(f32), float),
            geom_link=arr(hand.geom_link.astype(np.int32), int),
            geom_rot=arr(quat_to_matrix(hand.geom_quat).astype(f32), wp.mat33),
            geom_pos=arr(hand.geom_pos.astype(f32), wp.vec3),
            geom_type=arr(hand.geom_type.astype(np.int32), int),
            geom_size=arr(hand.geom_size.astype(f32), wp.vec3),
            geom_bound=arr(geom_bounds(hand).astype(f32), float),
            cand_link=arr(hand.contact_link.astype(np.int32), int),
            cand_point=arr(hand.contact_point.astype(f32), wp.vec3),
            cand_group_start=arr(group_start, int),
            cand_group_end=arr(group_end, int),
            cand_by_link=arr(by_link, int),
            sphere_link=arr(hand.sphere_link.astype(np.int32), int),
            sphere_center=arr(hand.sphere_center.astype(f32), wp.vec3),
            surface_link=arr(s_link.astype(np.int32), int),
            surface_point=arr(s_point.astype(f32), wp.vec3),
            sphere_radius=arr(hand.sphere_radius.astype(f32), float),
            sphere_pairs=arr(hand.sphere_pairs.astype(np.int32), int),
            sphere_partner_start=arr(partner_start, int),
            sphere_partner=arr(partner, int),
            sphere_group_start=arr(groups[0], int),
            sphere_group_end=arr(groups[1], int),
            sphere_group_rep=arr(groups[2], int),
            sphere_group_radius=arr(groups[3], float),
            coupling_follower=arr(c[:, 0].astype(np.int32), int),
            coupling_leader=arr(c[:, 1].astype(np.int32), int),
            coupling_ratio=arr(c[:, 2].astype(f32), float),
            coupling_tolerance=arr(c[:, 3].astype(f32), float),
        )
