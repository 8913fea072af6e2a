"""Why grasps fail (dgn_warp.metrics.failure_breakdown): filter terms and validation directions counted on a
hand-built GraspSet whose failures are known, the per-direction record through a stage, and old stages."""

import numpy as np
import pytest

from dgn_warp.filter import FilterConfig, filter_term_failures, passes_filter
from dgn_warp.energy_terms import ENERGY_TERMS
from dgn_warp.grasps import DIRECTION_NOT_RUN, DIRECTION_STEADY, DIRECTION_TOUCHING, GraspSet
from dgn_warp.metrics import failure_breakdown, format_breakdown

T, S = DIRECTION_TOUCHING, DIRECTION_STEADY


def known_failures(hand) -> GraspSet:
    """8 grasps: 0-2 pass the filter and are validated; 3-7 fail the filter on known terms."""
    n = 8
    f32 = lambda a: np.asarray(a, np.float32)  # noqa: E731
    terms = {k: np.zeros(n, np.float32) for k in ENERGY_TERMS}
    cd = f32(np.full(n, 0.001))
    pen = f32(np.full(n, 0.0005))
    cd[3] = 0.004  # 3: contact distance only
    pen[4], terms["E_fc"][4] = 0.003, 0.5  # 4: penetration and E_fc
    terms["E_spen"][5] = 0.01  # 5: E_spen
    terms["E_joints"][6], cd[6] = 0.05, 0.01  # 6: E_joints and contact distance
    for k in ENERGY_TERMS:
        terms[k][7] = np.nan  # 7: never evaluated (e.g. imported)
    cd[7] = pen[7] = np.nan
    passed = passes_filter(terms, cd, pen)
    outcome = np.full((n, 6), DIRECTION_NOT_RUN, np.int8)
    outcome[0] = T | S  # holds in every direction
    outcome[1] = [T | S, T | S, T, T, T | S, 0]  # +y, -y: touching but moved; -z: lost
    outcome[2] = [T | S, T, T | S, T | S, T | S, T | S]  # -x: moved, still touching
    disp = f32(np.full(n, np.nan))
    disp[:3] = 0.001
    return GraspSet(hand=hand.name, joint_names=hand.joint_names, root_position=np.zeros((n, 3), np.float32),
                    root_orientation=np.tile(np.float32([1, 0, 0, 0]), (n, 1)),
                    joint_positions=np.tile(hand.canonical_joints.astype(np.float32), (n, 1)),
                    energy=np.zeros(n, np.float32), terms=terms, passed_filter=passed,
                    sim_success=np.array([1, 0, 1, 0, 0, 0, 0, 0], bool),
                    sim_success_strict=np.array([1, 0, 0, 0, 0, 0, 0, 0], bool),
                    object_displacement=disp, max_penetration=pen, contact_distance_max=cd,
                    direction_outcome=outcome)


def test_filter_term_failures_agree_with_the_filter(shadow):
    g = known_failures(shadow)
    per = filter_term_failures(g.terms, g.contact_distance_max, g.max_penetration)
    any_fail = np.any(list(per.values()), axis=0)
    np.testing.assert_array_equal(~any_fail, g.passed_filter)
    np.testing.assert_array_equal(g.passed_filter, [1, 1, 1, 0, 0, 0, 0, 0])
    strict = FilterConfig(max_contact_distance=0.0005)  # every finite contact distance (1 mm) now fails
    assert filter_term_failures(g.terms, g.contact_distance_max, g.max_penetration, strict)["contact distance"][:7].all()


def test_breakdown_counts_known_failures(shadow):
    b = failure_breakdown(known_failures(shadow))
    assert b.grasps == 8 and b.failed_filter == 5
    assert b.filter_terms == {"not evaluated": 1, "contact distance": 2, "penetration": 1, "E_fc": 1, "E_spen": 1,
                              "E_joints": 1}
    assert b.validated == 3 and b.failed_paper == 1 and b.failed_strict == 2
    assert b.directions_available
    assert b.paper_directions == (0, 0, 0, 0, 0, 1)  # grasp 1 lost the object under -z
    assert b.strict_directions == (0, 1, 1, 1, 0, 1)  # grasp 1: +y, -y, -z; grasp 2: -x
    text = format_breakdown(b)
    assert "failed the filter: 5 of 8" in text and "E_joints 1" in text
    assert "strict criterion, failed per direction: +x 0, -x 1, +y 1, -y 1, +z 0, -z 1" in text
    # the held shares with their Wilson intervals: 2 of 3 (21-94 %) and 1 of 3 (6-79 %)
    assert ("held: paper criterion 2 of 3, 66.7 % (95 % interval 21-94 %); strict 1 of 3, 33.3 % "
            "(95 % interval 6-79 %)") in text


def test_breakdown_without_direction_records(shadow):
    g = known_failures(shadow)
    g.direction_outcome[:] = DIRECTION_NOT_RUN  # as read from a stage written before the record existed
    b = failure_breakdown(g)
    assert not b.directions_available and b.paper_directions is None and b.strict_directions is None
    assert b.failed_strict == 2  # the totals are still known
    assert "by direction: unavailable" in format_breakdown(b)


def test_direction_outcome_through_a_stage_and_an_old_stage(shadow, tmp_path):
    from pxr import Usd

    from dgn_warp.objects import object_from_arrays
    from dgn_warp.stages import check_grasp_stage, read_grasp_stage, write_grasp_stage, write_validation

    g = known_failures(shadow)
    import trimesh

    m = trimesh.creation.box((0.1, 0.05, 0.08))
    path = str(tmp_path / "g.usda")
    write_grasp_stage(path, g, hand=shadow, obj=object_from_arrays(m.vertices, m.faces, scale=0.08, source="box"))
    back = read_grasp_stage(path).grasps
    assert back.direction_outcome.dtype == np.int8
    np.testing.assert_array_equal(back.direction_outcome, g.direction_outcome)
    assert check_grasp_stage(path) == []
    # an old stage: the attribute removed
    stage = Usd.Stage.Open(path)
    stage.GetPrimAtPath("/World/Grasps").RemoveProperty("dgn:directionOutcome")
    stage.GetRootLayer().Save()
    old = read_grasp_stage(path).grasps
    assert (old.direction_outcome == DIRECTION_NOT_RUN).all() and check_grasp_stage(path) == []
    np.testing.assert_array_equal(old.sim_success_strict, g.sim_success_strict)
    # validating it again writes the record
    write_validation(path, g)
    np.testing.assert_array_equal(read_grasp_stage(path).grasps.direction_outcome, g.direction_outcome)


def test_bad_direction_values_are_refused(shadow, tmp_path):
    from pxr import Usd, Vt

    from dgn_warp.errors import InputError
    from dgn_warp.objects import object_from_arrays
    from dgn_warp.stages import read_grasp_stage, write_grasp_stage

    import trimesh

    g = known_failures(shadow)
    m = trimesh.creation.box((0.1, 0.05, 0.08))
    path = str(tmp_path / "g.usda")
    write_grasp_stage(path, g, hand=shadow, obj=object_from_arrays(m.vertices, m.faces, scale=0.08, source="box"))
    stage = Usd.Stage.Open(path)
    stage.GetPrimAtPath("/World/Grasps").GetAttribute("dgn:directionOutcome").Set(Vt.IntArray([7] * 48))
    stage.GetRootLayer().Save()
    with pytest.raises(InputError, match="directionOutcome"):
        read_grasp_stage(path)


def test_closure_failures_are_counted_where_the_test_ran(shadow, tmp_path):
    """GraspSet.closure_q1 (FilterConfig.closure_friction): a grasp it tested with Q1 = 0 fails the closure test
    and eval's breakdown names it; untested grasps (NaN) do not fail it, and a set it never ran on has no
    closure entry at all."""
    from dgn_warp.filter import CLOSURE, filter_terms
    from dgn_warp.objects import object_from_arrays
    from dgn_warp.stages import read_grasp_stage, write_grasp_stage

    g = known_failures(shadow)
    assert CLOSURE not in failure_breakdown(g).filter_terms  # never ran
    assert "closure" not in format_breakdown(failure_breakdown(g))
    assert filter_terms()[-1] == CLOSURE
    g.closure_q1[:3] = [0.05, 0.0, 0.01]  # grasps 0-2 passed the other tests; grasp 1 has no force closure
    g.passed_filter[1] = False
    per = filter_term_failures(g.terms, g.contact_distance_max, g.max_penetration, closure=g.closure_q1)
    np.testing.assert_array_equal(per[CLOSURE], [0, 1, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(~np.any(list(per.values()), axis=0), g.passed_filter)
    b = failure_breakdown(g)
    assert b.failed_filter == 6 and b.filter_terms[CLOSURE] == 1
    assert "closure 1" in format_breakdown(b)
    import trimesh  # and through a stage, where dgn:closureQ1 carries it

    m = trimesh.creation.box((0.1, 0.05, 0.08))
    path = str(tmp_path / "g.usda")
    write_grasp_stage(path, g, hand=shadow, obj=object_from_arrays(m.vertices, m.faces, scale=0.08, source="box"))
    assert failure_breakdown(read_grasp_stage(path).grasps).filter_terms[CLOSURE] == 1


def test_closure_friction_is_checked():
    with pytest.raises(ValueError, match="closure_friction"):
        FilterConfig(closure_friction=0.0)
    assert FilterConfig(closure_friction=0.5).closure_friction == 0.5 and FilterConfig().closure_friction is None
