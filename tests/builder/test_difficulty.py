"""Difficulty tiers on a hand-made bookcase whose answers are known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from builder import difficulty
from tests.builder.handmade import make_bookcase

SHELF = 5


@pytest.fixture(scope="module")
def bookcase():
    f = make_bookcase()
    return f, difficulty.StateDrawer(f)


def _draw(drawer, poses, azimuth):
    return drawer.renderer(poses).render(drawer.camera(azimuth, drawer.size))


def _measure(bookcase, azimuth):
    f, drawer = bookcase
    complete = {p.index: p.target for p in f.parts}
    without_shelf = {i: p for i, p in complete.items() if i != SHELF}
    pos = _draw(drawer, complete, azimuth)
    neg = _draw(drawer, without_shelf, azimuth)
    return difficulty.compare(neg, pos)


def test_missing_shelf_seen_through_the_open_front_is_subtle(bookcase):
    o, lf = _measure(bookcase, 0.0)
    tiers = difficulty.Tiers()
    assert o >= 0.9, o  # the shelf is inside the outline
    assert lf <= 0.9, lf  # its edges are lines of the drawing
    assert tiers.subtle(o, lf) and not tiers.ambiguous(lf)


def test_missing_shelf_hidden_behind_the_back_panel_is_ambiguous(bookcase):
    o, lf = _measure(bookcase, 200.0)
    tiers = difficulty.Tiers()
    assert o == pytest.approx(1.0)
    assert lf >= 0.98, lf
    assert tiers.ambiguous(lf) and not tiers.subtle(o, lf)


def test_the_bottom_board_alone_is_not_subtle(bookcase):
    f, drawer = bookcase
    complete = {p.index: p.target for p in f.parts}
    bottom = {2: complete[2]}
    o, lf = difficulty.compare(_draw(drawer, bottom, 20.0), _draw(drawer, complete, 20.0))
    assert o < 0.5 and not difficulty.Tiers().subtle(o, lf)


def test_line_f1_and_outline_iou_by_hand():
    a = np.full((64, 64), 255, np.uint8)
    a[10:50, 10] = a[10:50, 50] = a[10, 10:51] = a[50, 10:51] = 0  # a square outline
    b = a.copy()
    b[30, 10:51] = 0  # plus a line across: same outline, more lines
    o, lf = difficulty.compare(b, a)
    assert o == pytest.approx(1.0)
    n_a, n_b = int((a < 200).sum()), int((b < 200).sum())
    # every line pixel of a is in b (recall 1); b's extra row is >= 2 px from a's lines
    # but for its ends
    assert lf == pytest.approx(2 * (n_a + 4) / n_b / (1 + (n_a + 4) / n_b), abs=0.02)
    assert difficulty.compare(a, a) == (1.0, 1.0)


def test_posed_renderer_draws_what_the_full_constructor_draws(bookcase):
    from builder import render

    f, drawer = bookcase
    poses = {p.index: p.target for p in f.parts if p.index != 2}
    full = render.LineRenderer.from_furniture(f, poses).render(drawer.camera(35.0, 256))
    assert np.array_equal(_draw(drawer, poses, 35.0), full)


def test_chamfer_is_zero_for_the_same_cloud_and_grows_with_a_shift():
    rng = np.random.default_rng(0)
    p = rng.random((600, 3))
    assert difficulty.chamfer(p, p) == 0.0
    assert difficulty.chamfer(p + [0.1, 0, 0], p) > difficulty.chamfer(p + [0.01, 0, 0], p)


# ------------------------------------------- fast paths give the reference's answers
def _states(f):
    complete = {p.index: p.target for p in f.parts}
    yield complete
    for i in complete:  # every part missing in turn
        yield {j: p for j, p in complete.items() if j != i}


def test_one_merged_scene_draws_what_per_part_scenes_draw(bookcase):
    from builder import render

    f, drawer = bookcase
    for poses in _states(f):
        t = drawer._transforms(poses)
        merged = render.LineRenderer.posed(drawer._prepared, t, f.id, merge_faces=10**9)
        per_part = render.LineRenderer.posed(drawer._prepared, t, f.id, merge_faces=0)
        assert merged._scene is not None and per_part._part_scenes
        for az in (0.0, 35.0, 200.0):
            cam = drawer.camera(az, 256)
            assert np.array_equal(merged.render(cam), per_part.render(cam))


def _moved(f, rng):
    """The complete bookcase with one random part turned and shifted (a misplaced part)."""
    from builder.geometry import pose

    poses = {p.index: p.target for p in f.parts}
    i = int(rng.integers(len(poses)))
    half = rng.uniform(-np.pi, np.pi) / 2  # a turn about z
    turn = pose((rng.uniform(-0.05, 0.05), 0.0, rng.uniform(-0.05, 0.05)),
                (np.cos(half), 0.0, 0.0, np.sin(half)))
    poses[i] = turn @ poses[i]
    return poses


def _static_by_global_sort(parts):
    """The static arrays as the renderer first computed them, for the whole scene at
    once (a stable sort of all edges by kind): the oracle for the per-part pieces."""
    from builder import render

    faces, ev, f0, f1, kind, open_ = [], [], [], [], [], []
    v_off = f_off = 0
    for v, f, _, e, a, b, k, closed in (p[:8] for p in parts):
        faces.append(f + v_off)
        ev.append(e + v_off)
        f0.append(a + f_off)
        f1.append(b + f_off)
        kind.append(k)
        open_.append(np.full(len(e), not closed))
        v_off += len(v)
        f_off += len(f)
    faces, kind = np.concatenate(faces), np.concatenate(kind)
    order = np.concatenate([np.flatnonzero(kind == 0), np.flatnonzero(kind != 0)])
    edges, f0 = np.concatenate(ev)[order], np.concatenate(f0)[order]
    tri = faces[f0]
    opp = np.where((tri != edges[:, :1]) & (tri != edges[:, 1:]), tri, -1).max(axis=1)
    n_smooth = int((kind == 0).sum())
    return {
        "faces": faces, "edges": edges, "f0": f0, "f1": np.concatenate(f1)[order],
        "kind": kind[order], "open": np.concatenate(open_)[order], "opp": opp,
        "n_smooth": n_smooth,
        "components": render.LineRenderer._components(edges[n_smooth:]),
    }


def test_memoized_posed_parts_draw_what_fresh_ones_draw(bookcase):
    # a state's parts are posed once per (part, pose) and reused by later states: the
    # floats, and so the drawings, must be those of posing them afresh
    from builder import render

    f, drawer = bookcase
    rng = np.random.default_rng(3)
    states = [_moved(f, rng) for _ in range(6)] + list(_states(f))
    for merge in (0, 10**9):
        memo = render.LineRenderer.prepare([(p.vertices, p.faces) for p in f.parts], f.id)
        plain = list(memo)  # a plain list of the same parts: nothing memoized
        for poses in states + states:  # the second round is served from the memo
            t = drawer._transforms(poses)
            a = render.LineRenderer.posed(memo, t, f.id, merge_faces=merge)
            b = render.LineRenderer.posed(plain, t, f.id, merge_faces=merge)
            assert np.array_equal(a.vertices, b.vertices)
            assert np.array_equal(a._normals, b._normals)
            # the static arrays put together from per-part pieces are those of sorting
            # the whole scene's edges at once
            parts = [(v, p[1], n, *p[3:8]) for (v, n), p in (
                (render._posed_arrays(memo[i], t[i]), memo[i]) for i in sorted(t))]
            want = _static_by_global_sort(parts)
            for r in (a, b):
                for name in ("faces", "edges", "f0", "f1", "kind", "open"):
                    got = getattr(r, name if name == "faces" else "_" + name)
                    assert np.array_equal(got, want[name]) and got.dtype == want[name].dtype
                assert np.array_equal(r._opp, want["opp"]) and r._n_smooth == want["n_smooth"]
                assert np.array_equal(r._feature_size, r._component_sizes(want["components"]))
            assert a._extent == b._extent
            cam = drawer.camera(float(rng.uniform(0, 360)), 128)
            assert np.array_equal(a.render(cam), b.render(cam))
        assert len(memo.posed) > 0 and memo.posed.nbytes <= render.POSED_BYTES


def test_memoized_cheap_outline_is_the_fresh_one(bookcase):
    f, _ = bookcase
    drawer = difficulty.StateDrawer(f)
    rng = np.random.default_rng(4)
    states = [_moved(f, rng) for _ in range(5)]
    first = [drawer.cheap_outline(s, az) for s in states for az in (0.0, 35.0)]
    assert drawer._hulls2d  # the projected hulls are kept
    again = [drawer.cheap_outline(s, az) for s in states for az in (0.0, 35.0)]
    fresh = difficulty.StateDrawer(f)
    alone = [fresh.cheap_outline(s, az) for s in reversed(states) for az in (35.0, 0.0)][::-1]
    for a, b, c in zip(first, again, alone, strict=True):
        assert np.array_equal(a, b) and np.array_equal(a, c)
    # a moved part changes the outline: the memo is keyed by the pose, not the part
    assert any(not np.array_equal(first[0], m) for m in first[2::2])


def test_chamfer_reference_gives_chamfer_exactly():
    rng = np.random.default_rng(5)
    ref = rng.random((700, 3))
    to_ref = difficulty.ChamferReference(ref)
    for k in range(4):
        p = ref + rng.normal(scale=0.01 * (k + 1), size=ref.shape)
        assert to_ref(p) == difficulty.chamfer(p, ref)


def test_near_lines_is_the_distance_transform_within_the_tolerance():
    rng = np.random.default_rng(0)
    for density in (0.0, 0.002, 0.02, 0.2):
        lines = rng.random((96, 96)) < density
        lines[0, :7] = lines[-1, -3:] = True  # at the border too
        want = difficulty.distance_to_lines(lines) <= difficulty.TOL_PX
        assert np.array_equal(difficulty.near_lines(lines), want)


def test_packed_comparison_gives_the_floats_of_compare(bookcase):
    f, drawer = bookcase
    complete = {p.index: p.target for p in f.parts}
    for az in (0.0, 35.0, 200.0):
        pos = _draw(drawer, complete, az)
        for poses in _states(f):
            neg = _draw(drawer, poses, az)
            got = difficulty.compare_packed(
                difficulty.PackedDrawing.of(neg), difficulty.PackedDrawing.of(pos)
            )
            assert got == difficulty.compare(neg, pos)  # exactly, not approximately
    blank = np.full((64, 64), 255, np.uint8)
    packed = difficulty.PackedDrawing.of(blank)
    assert difficulty.compare_packed(packed, packed) == difficulty.compare(blank, blank)


def _mine(bookcase, pool_poses, **kw):
    """mine_subtle over ``pool_poses`` (incomplete states) at views 0 and 20 deg;
    returns (found, states tried)."""
    from types import SimpleNamespace

    f, drawer = bookcase
    complete = {p.index: p.target for p in f.parts}
    views = [0.0, 20.0]
    refs = {v: difficulty.Drawing.of(_draw(drawer, complete, az)) for v, az in enumerate(views)}
    cheap = {v: drawer.cheap_outline(complete, az) for v, az in enumerate(views)}
    pool = [SimpleNamespace(kind="incomplete", errors=(), n_placed=len(p)) for p in pool_poses]
    tried = []

    def to_poses(i):
        tried.append(i)
        return pool_poses[i]

    found = difficulty.mine_subtle(
        drawer, pool, to_poses, views, refs, cheap, quota=5, tiers=difficulty.Tiers(),
        rng=np.random.default_rng(0), max_candidates=len(pool), azimuths_per_state=2, **kw)
    return found, len(tried)


def test_mining_gives_up_on_a_furniture_without_subtle_states(bookcase):
    f, _ = bookcase
    complete = {p.index: p.target for p in f.parts}
    # the bottom board alone (the outline shows it) 40 times: nothing to find
    hopeless = [{2: complete[2]}] * 40
    found, tried = _mine(bookcase, hopeless)
    assert found == [] and tried == 40  # without a stop: every state tried
    found, tried = _mine(bookcase, hopeless, stop_after=10, min_rate=0.1)
    assert found == [] and tried == 10
    # the shelf missing (subtle from the front) is still found under the stop rule
    shelf = [{i: p for i, p in complete.items() if i != SHELF}]
    found, tried = _mine(bookcase, shelf * 3 + hopeless, stop_after=10, min_rate=0.1)
    assert len(found) >= 3 and all(m.pool_index < 3 for m in found)
    assert all(difficulty.Tiers().subtle(m.outline_iou, m.line_f1) for m in found)


def test_parts_scene_answers_each_part_queried_in_its_own_frame(bookcase):
    # the per-part scene moves every ray into every part's frame with one matrix product
    # and asks every part about every ray: the answer must be the one of asking each
    # part alone, in its frame, and of one merged scene of the posed parts
    from builder import render

    f, drawer = bookcase
    rng = np.random.default_rng(5)
    poses = _moved(f, rng)
    t = drawer._transforms(poses)
    r = render.LineRenderer.posed(drawer._prepared, t, f.id, merge_faces=0)
    eye = np.array([0.3, -2.5, 1.1])
    targets = r.vertices[rng.integers(len(r.vertices), size=400)] + rng.normal(0, 0.05, (400, 3))
    d = targets - eye
    dist = np.linalg.norm(d, axis=1)
    d /= dist[:, None]
    o32 = np.ascontiguousarray(np.broadcast_to(eye, d.shape), dtype=np.float32)
    d32 = np.ascontiguousarray(d, dtype=np.float32)
    tfar = np.ascontiguousarray(dist, dtype=np.float32)
    got = np.asarray(r._scene.run(o32, d32, dists=tfar, query="OCCLUDED")) >= 0
    alone = np.zeros(len(d), dtype=bool)
    for scene, inv in r._part_scenes:
        lo = o32.astype(np.float64) @ inv[:3, :3].T + inv[:3, 3]
        ld = d32.astype(np.float64) @ inv[:3, :3].T
        hit = scene.run(lo.astype(np.float32), ld.astype(np.float32), dists=tfar, query="OCCLUDED")
        alone |= np.asarray(hit) >= 0
    assert np.array_equal(got, alone)
    assert 0 < got.sum() < len(got)  # both answers occur
    merged = render.LineRenderer.posed(drawer._prepared, t, f.id, merge_faces=10**9)
    same = np.asarray(merged._scene.run(o32, d32, dists=tfar, query="OCCLUDED")) >= 0
    assert (same == got).mean() > 0.98  # float32 rounding of grazing rays only


def test_the_cheap_slack_decides_which_views_get_a_full_drawing(bookcase):
    # a view whose cheap outline IoU is below the subtle threshold minus the slack is not
    # drawn: with a negative slack the bar is above 1 and nothing can be found
    f, _ = bookcase
    complete = {p.index: p.target for p in f.parts}
    shelf = [{i: p for i, p in complete.items() if i != SHELF}] * 3
    found, _ = _mine(bookcase, shelf)
    assert len(found) >= 3
    found, tried = _mine(bookcase, shelf, cheap_slack=-0.2)
    assert found == [] and tried == 3
    assert len(_mine(bookcase, shelf, cheap_slack=0.5)[0]) == len(_mine(bookcase, shelf)[0])


def test_world_frame_part_scenes_draw_what_one_merged_scene_draws(bookcase):
    # world_parts: a low-poly state is queried as one cached scene per posed part (in the
    # world frame) instead of one scene of its triangles: the same drawings, the same
    # answers to any ray, and a part at a pose already seen reuses its scene
    from builder import render

    f, drawer = bookcase
    prepared = render.LineRenderer.prepare([(p.vertices, p.faces) for p in f.parts], f.id)
    rng = np.random.default_rng(11)
    states = list(_states(f)) + [_moved(f, rng) for _ in range(3)]
    for poses in states:
        t = drawer._transforms(poses)
        merged = render.LineRenderer.posed(drawer._prepared, t, f.id, merge_faces=10**9)
        world = render.LineRenderer.posed(prepared, t, f.id, merge_faces=10**9, world_parts=True)
        assert isinstance(world._scene, render._UnionScene)
        assert len(world._scene.scenes) == len(poses)
        for az in (0.0, 35.0, 200.0):
            cam = drawer.camera(az, 256)
            assert np.array_equal(world.render(cam), merged.render(cam))
        eye = np.array([0.4, -2.5, 1.2])
        targets = merged.vertices[rng.integers(len(merged.vertices), size=300)]
        d = targets + rng.normal(0, 0.05, targets.shape) - eye
        dist = np.linalg.norm(d, axis=1)
        d /= dist[:, None]
        o32 = np.ascontiguousarray(np.broadcast_to(eye, d.shape), dtype=np.float32)
        d32, t32 = d.astype(np.float32), dist.astype(np.float32)
        a = np.asarray(world._scene.run(o32, d32, dists=t32, query="OCCLUDED")) >= 0
        b = np.asarray(merged._scene.run(o32, d32, dists=t32, query="OCCLUDED")) >= 0
        assert (a == b).mean() > 0.98 and 0 < a.sum() < len(a)  # grazing rays aside
    complete = drawer._transforms({p.index: p.target for p in f.parts})
    again = render.LineRenderer.posed(prepared, complete, f.id, merge_faces=10**9,
                                      world_parts=True)
    first = render.LineRenderer.posed(prepared, complete, f.id, merge_faces=10**9,
                                      world_parts=True)
    assert all(x is y for x, y in zip(again._scene.scenes, first._scene.scenes, strict=True))
    # more triangles than merge_faces: the per-part scenes in the parts' frames, as before
    big = render.LineRenderer.posed(prepared, complete, f.id, merge_faces=0, world_parts=True)
    assert isinstance(big._scene, render._PartsScene)


def test_distance_and_recall_hand_counted():
    from builder.difficulty import Drawing, distance_and_recall

    goal_lines = np.zeros((32, 32), bool)
    goal_lines[10, 5:25] = True  # 20 px
    goal = Drawing(goal_lines, goal_lines)
    drawn = np.zeros((32, 32), bool)
    drawn[10, 5:15] = True  # on the goal: distance 0, covers 10 (+2 within 2 px)
    drawn[20, 5] = True  # 10 px away
    d, r = distance_and_recall(drawn, goal)
    # the distance transform is cv2's 3x3 approximation of 10 px
    assert goal.dist[20, 5] == pytest.approx(10.0, abs=0.5)
    assert d == pytest.approx(goal.dist[20, 5] / 11.0)
    assert r == pytest.approx(12 / 20)
    assert distance_and_recall(np.zeros_like(drawn), goal) == (0.0, 0.0)
    d1, r1 = distance_and_recall(drawn, goal, tol=1.0)
    assert r1 == pytest.approx(11 / 20) and d1 == d
    empty = Drawing(np.zeros_like(drawn), np.zeros_like(drawn))
    assert distance_and_recall(drawn, empty) == (float("inf"), 0.0)
    assert distance_and_recall(np.zeros_like(drawn), empty) == (0.0, 0.0)
