"""Assembly-state semantics on furniture whose answer is known by hand."""

from __future__ import annotations

import numpy as np
import pytest

from builder.states import (
    COMPLETE,
    INCOMPLETE,
    MISASSEMBLED,
    WRONG_ANGLE,
    WRONG_SITE,
    EnumerationConfig,
    assembly_order,
    enumerate_states,
)
from tests.builder.handmade import make_chair, make_table


@pytest.fixture(scope="module")
def table():
    f = make_table()
    return f, enumerate_states(f, EnumerationConfig(cap=10_000))


@pytest.fixture(scope="module")
def chair():
    f = make_chair()
    return f, enumerate_states(f, EnumerationConfig(cap=10_000))


def test_square_legs_are_one_group(table):
    f, _ = table
    assert f.groups == [(0,), (1, 2, 3, 4)]


def test_table_correct_states_by_hand(table):
    f, e = table
    kinds = [s.kind for s in e.states]
    assert kinds.count(COMPLETE) == 1
    # every subset of the 4 leg slots, minus the full one: 15, whatever the leg or angle
    assert kinds.count(INCOMPLETE) == 15
    assert e.counts["incomplete"] == 15


def test_leg_turned_90_is_not_a_new_state(table):
    f, e = table
    # no state carries the wrong-angle family: a square leg turned 90 deg is the same state
    assert e.counts["misassembled_by_family"]["wrong_angle"] == 0
    assert all(WRONG_ANGLE not in s.errors for s in e.states)


def test_table_mistakes_exist_and_are_physical(table):
    f, e = table
    fam = e.counts["misassembled_by_family"]
    assert fam["wrong_face"] > 0 and fam["wrong_end"] > 0
    for s in e.states:
        if s.kind == MISASSEMBLED:
            assert s.wrong and set(s.wrong) <= set(s.placed)
            assert s.errors  # every misassembly says which mistake made it


def test_complete_state_is_the_target(table):
    f, e = table
    c = e.complete
    assert c.placed == tuple(range(f.n_parts))
    for p in f.parts:
        np.testing.assert_array_equal(c.pose_of(p.index), p.target)


def test_ids_unique_and_deterministic(table):
    f, e = table
    ids = [s.id for s in e.states]
    assert len(set(ids)) == len(ids)
    again = enumerate_states(f, EnumerationConfig(cap=10_000))
    assert [s.id for s in again.states] == ids


def test_left_right_legs_are_not_interchangeable(chair):
    f, _ = chair
    assert f.group_of[1] != f.group_of[2]


def _leg_at(f, state, leg, slot_part):
    """Whether ``leg`` sits where ``slot_part`` belongs (by centroid)."""
    c = f.parts[leg].moments[0]
    at = state.pose_of(leg)[:3, :3] @ c + state.pose_of(leg)[:3, 3]
    want = f.parts[slot_part].target[:3, :3] @ c + f.parts[slot_part].target[:3, 3]
    return np.linalg.norm(at - want) < 0.02


def test_left_leg_in_right_place_is_misassembled(chair):
    f, e = chair
    hits = [s for s in e.states if 1 in s.placed and 2 not in s.placed and _leg_at(f, s, 1, 2)]
    assert hits, "the left leg mounted on the right leg's connector must be enumerated"
    for s in hits:
        assert s.kind == MISASSEMBLED and s.wrong == (1,)
    assert any(WRONG_SITE in s.errors for s in hits)


def test_swapped_legs_is_misassembled(chair):
    f, e = chair
    swapped = [
        s for s in e.states if s.n_placed == 3 and _leg_at(f, s, 1, 2) and _leg_at(f, s, 2, 1)
    ]
    assert swapped
    assert all(s.kind == MISASSEMBLED and set(s.wrong) == {1, 2} for s in swapped)


def test_cap_is_deterministic_and_stratified():
    f = make_chair()
    full = enumerate_states(f, EnumerationConfig(cap=10_000))
    small = enumerate_states(f, EnumerationConfig(cap=12))
    again = enumerate_states(f, EnumerationConfig(cap=12))
    assert [s.id for s in small.states] == [s.id for s in again.states]
    assert small.counts["total_after_cap"] == 13  # the complete state + 12 negatives
    assert small.counts["total_before_cap"] == full.counts["total_before_cap"]
    assert {s.id for s in small.states} <= {s.id for s in full.states}
    kinds = {s.kind for s in small.states}
    assert {INCOMPLETE, MISASSEMBLED} <= kinds


def test_assembly_order_reproduces_complete(table):
    f, e = table
    order = assembly_order(f, e.complete)
    assert [s.n_placed for s in order] == list(range(1, f.n_parts + 1))
    assert order[-1].id == e.complete.id
    ids = {s.id for s in e.states}
    assert all(s.id in ids for s in order)


# ------------------------------------------- bounded enumeration (issue 16 item 7)


def test_total_option_budget_stops_early_records_it_and_keeps_the_positive():
    f = make_table()
    full = enumerate_states(f, EnumerationConfig(cap=10_000))
    assert "bounded_by" not in full.counts  # unbounded records keep their old keys
    small = enumerate_states(f, EnumerationConfig(cap=10_000, option_budget_total=12))
    assert small.effort["options"] <= 12
    assert small.exhaustive is False and small.counts["exhaustive"] is False
    assert small.counts["bounded_by"] == ["options_total"]
    assert small.complete.n_placed == f.n_parts  # finished along correct attaches
    assert len(small.states) < len(full.states)
    # deterministic: the options bound gives the same states every time
    again = enumerate_states(f, EnumerationConfig(cap=10_000, option_budget_total=12))
    assert [s.id for s in again.states] == [s.id for s in small.states]


def test_seconds_budget_is_a_recorded_safety_net():
    f = make_table()
    e = enumerate_states(f, EnumerationConfig(seconds_budget=0.0))
    assert e.counts["bounded_by"] == ["seconds_total"] and e.exhaustive is False
    assert e.complete.n_placed == f.n_parts


def test_late_budget_fields_are_recorded_only_when_set():
    d = EnumerationConfig().to_dict()
    assert "option_budget_total" not in d and "seconds_budget" not in d
    assert EnumerationConfig(option_budget_total=5).to_dict()["option_budget_total"] == 5


def test_pegboard_of_any_part_count():
    from builder import synthetic

    f = synthetic.pegboard(20)
    f.validate()
    assert f.n_parts == 20 and len(f.groups) == 3  # board, square pegs, round pegs
    e = enumerate_states(f, EnumerationConfig(option_budget_total=2000))
    assert e.complete.n_placed == 20 and e.counts["bounded_by"] == ["options_total"]


def test_physics_shortcuts_answer_as_the_full_tests(table):
    """The box pre-test of the penetration and the few-samples test of equal placements
    decide as the tests over every point do (random poses, some near, most apart)."""
    from builder import geometry
    from builder.space import AssemblySpace

    f, _ = table
    sp = AssemblySpace(f, EnumerationConfig())
    rng = np.random.default_rng(3)
    checked, same, memo_hits = 0, set(), 0
    for _ in range(300):
        a, b = (int(i) for i in rng.choice(f.n_parts, size=2, replace=False))
        pose_a = f.parts[a].target
        jitter = geometry.rot_z(float(rng.choice([0.0, 90.0, 3.0])))
        scale = rng.choice([0.0, 0.01, 0.2, 1.0]) * sp.size
        jitter[:3, 3] = rng.normal(scale=scale, size=3) if scale else 0.0
        pose_b = f.parts[b].target @ jitter
        # the reference: every probe point, as before the pre-test
        pts = geometry.transform_points(geometry.invert(pose_a) @ pose_b, sp.probe[b])
        v = f.parts[a].vertices
        lo, hi = v.min(axis=0) + sp.pen_tol, v.max(axis=0) - sp.pen_tol
        inside = np.all((pts > lo) & (pts < hi), axis=1)
        want = 0.0
        if inside.any():
            depth = sp.queries[a].penetration(pts[inside])
            want = float((depth > sp.pen_tol).sum() / len(pts))
        assert sp._deep_fraction(b, pose_b, a, pose_a) == want
        checked += want > 0
        g = sp.group_of[b]
        rep_a, rep_b = pose_b @ geometry.invert(f.to_rep[b]), f.parts[b].target
        rep_b = rep_b @ geometry.invert(f.to_rep[b])
        got = sp.same_pose(g, rep_a, rep_b)
        assert got == (sp.deviation(g, rep_a, rep_b) <= sp.same_tol)
        # both moved by one rigid motion: the same relative pose, answered from the memo
        m = geometry.rot_z(float(rng.uniform(0, 360)))
        m[:3, 3] = rng.normal(scale=sp.size, size=3)
        hits = len(sp._same)
        assert sp.same_pose(g, m @ rep_a, m @ rep_b) == got
        assert got == (sp.deviation(g, m @ rep_a, m @ rep_b) <= sp.same_tol)
        memo_hits += len(sp._same) == hits
        same.add(got)
    assert checked > 0 and same == {True, False}  # both answers were tested
    assert memo_hits > 250


def test_state_keys_are_the_rounded_poses_in_canonical_order():
    """``states._key`` (memoized per entry) gives the plain formula's text: entries sorted
    by (group, pose rounded to 1e-5), each written to 5 decimals, -0.0 as 0.0."""
    from builder import states

    def plain(fid, entries):
        def rounded(q):
            return np.round(q[:3], 5) + 0.0

        ordered = sorted(entries, key=lambda e: (e[0], tuple(rounded(e[1]).ravel())))
        return fid + "|" + ";".join(
            f"{g}:" + ",".join(f"{v:.5f}" for v in rounded(q).ravel()) for g, q in ordered)

    rng = np.random.default_rng(7)
    for _ in range(300):
        entries = []
        for _ in range(int(rng.integers(1, 7))):
            q = np.eye(4)
            q[:3] = rng.normal(size=(3, 4)) * 10.0 ** rng.integers(-7, 2)
            if rng.random() < 0.3:  # on a rounding boundary, and the sign of zero
                q[:3] = np.round(q[:3], 5) + rng.choice([0.0, 5e-6, -5e-6])
                q[0, 0] = -0.0
            entries.append((int(rng.integers(0, 3)), q))
        if len(entries) > 1 and rng.random() < 0.3:
            entries[1] = (entries[0][0], entries[0][1].copy())  # a tie
        assert states._key("f", entries) == plain("f", entries)
        assert states._key("f", entries[::-1]) == plain("f", entries)  # order-free
