"""Pure geometry: pixel conventions, rasterisation, distance fields, resampling."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scenes.homography import (H_INPUT_CENTRED_XY, H_INPUT_ROW_COL, apply, pixel_to_world,
                               vsp_to_pixel, world_to_pixel)
from scenes.obstacles import (distance_field, grid_for_bounds, obstacle_map, rasterise_circles,
                              rasterise_pixel_mask, rasterise_polygon, rasterise_segments)
from scenes.tracks import fill_frames, resample, tracks_frame

# derandomize: the same examples on every run (reproducible CI); no example database on disk
SETTINGS = settings(max_examples=50, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


def test_vsp_centre_and_y_flip():
    # (x_v, y_v) = (0, 0) is the image centre; y_v up means row decreases
    assert np.allclose(apply(vsp_to_pixel(), [[0, 0], [10, 20]]), [[360, 288], [370, 268]])


def test_row_col_input_order():
    # an H that returns its input: world = (row, col) for "row_col", whatever order we pass
    H = np.eye(3)
    p2w = pixel_to_world(H, H_INPUT_ROW_COL)
    assert np.allclose(apply(p2w, [[100, 7]]), [[7, 100]])  # (col, row) → (row, col)
    w2p = world_to_pixel(H, H_INPUT_ROW_COL, (1.0, 2.0))
    assert np.allclose(apply(w2p, [[8, 102]]), [[100, 7]])


def test_students_h_hand_example():
    """students03 H.txt: (0.02104651·(x_v+360), 0.02386598·(y_v+288)) (data-formats.md §4)."""
    H = np.array([[0.02104651, 0, 7.57676355], [0, 0.02386598, 6.87340224], [0, 0, 1]])
    p2w = pixel_to_world(H, H_INPUT_CENTRED_XY)
    # pixel (col 0, row 576) is the bottom-left corner: world origin
    assert np.allclose(apply(p2w, [[0, 576]]), [[0, 0]], atol=1e-4)  # file rounding: 2e-5 m
    assert np.allclose(apply(p2w, [[720, 0]]), [[0.02104651 * 720, 0.02386598 * 576]], atol=1e-6)


@SETTINGS
@given(st.lists(st.floats(-2, 2, allow_nan=False), min_size=6, max_size=6),
       st.sampled_from([H_INPUT_ROW_COL, H_INPUT_CENTRED_XY]),
       st.tuples(st.floats(-20, 20), st.floats(-20, 20)))
def test_world_to_pixel_inverts_pixel_to_world(vals, order, shift):
    H = np.array(vals + [0.0, 0.0, 1.0]).reshape(3, 3)
    H[0, 0] += 3  # keep it well conditioned
    H[1, 1] += 3
    px = np.array([[0.0, 0.0], [719, 575], [360, 12.5]])
    world = apply(pixel_to_world(H, order, shift), px)
    assert np.allclose(apply(world_to_pixel(H, order, shift), world), px, atol=1e-6)


def test_grid_and_segments():
    origin, shape = grid_for_bounds([0, 0], [1, 0.5], 0.1)
    assert origin == (0.0, 0.0) and shape == (6, 11)
    g = rasterise_segments(np.array([[0, 0.2, 1, 0.2]]), origin, shape, 0.1)
    assert g[2].all() and g.sum() == 11  # one full row, nothing else
    g = rasterise_segments(np.array([[0, 0, 0.5, 0.5]]), origin, shape, 0.1)
    assert all(g[i, i] for i in range(6))


def test_circles_and_polygon():
    origin, shape = (0.0, 0.0), (21, 21)
    g = rasterise_circles([[1.0, 1.0]], [0.3], origin, shape, 0.1)
    assert g.sum() == 29  # lattice points with i² + j² ≤ 9 (hand count: 1 + 4·3 + 4·4 … = 29)
    sq = rasterise_polygon([[0.5, 0.5], [1.5, 0.5], [1.5, 1.5], [0.5, 1.5]], origin, shape, 0.1)
    assert sq.sum() == 121 and sq[5:16, 5:16].all()


def test_pixel_mask_sampling():
    mask = np.zeros((10, 20), bool)
    mask[2, 5] = True
    # world = pixel / 10 (col → x, row → y)
    w2p = np.diag([10.0, 10.0, 1.0])
    g = rasterise_pixel_mask(mask, w2p, (0.0, 0.0), (11, 21), 0.1)
    assert g.sum() == 1 and g[2, 5]


def test_distance_field_hand_example():
    grid = np.zeros((5, 5), bool)
    grid[0, 0] = True
    dist, nearest = distance_field(grid, 0.5)
    assert dist[3, 4] == pytest.approx(0.5 * 5)  # 3-4-5 triangle
    assert (nearest[..., 0] == 0).all() and (nearest[..., 1] == 0).all()
    om = obstacle_map(grid, (10.0, 20.0), 0.5)
    assert om.occupied(np.array([[10.1, 20.1], [11, 20]])).tolist() == [True, False]
    assert np.allclose(om.closest_point(np.array([[12, 21.5]])), [[10, 20]])
    assert om.distance_to(np.array([[13.0, 24.0]]))[0] == pytest.approx(5.0)


def test_distance_field_empty():
    dist, _ = distance_field(np.zeros((3, 4), bool), 0.1)
    assert np.isinf(dist).all()


@SETTINGS
@given(st.lists(st.tuples(st.integers(0, 29), st.integers(0, 29)), min_size=1, max_size=15),
       st.floats(0.01, 1.0))
def test_distance_field_matches_brute_force(cells, res):
    grid = np.zeros((30, 30), bool)
    for i, j in cells:
        grid[i, j] = True
    dist, nearest = distance_field(grid, res)
    occ = np.argwhere(grid)
    ii, jj = np.mgrid[:30, :30]
    brute = np.min(np.hypot(ii[..., None] - occ[:, 0], jj[..., None] - occ[:, 1]), axis=-1) * res
    assert np.allclose(dist, brute, rtol=1e-5)
    assert grid[nearest[..., 0], nearest[..., 1]].all()


# --- tracks ------------------------------------------------------------------------------

def test_fill_frames_hand_example():
    a, f, v = fill_frames(np.array([7, 7, 9]), np.array([10, 14, 3]),
                          np.array([[0.0, 0], [4, 8], [1, 1]]))
    assert a.tolist() == [7] * 5 + [9]
    assert f.tolist() == [10, 11, 12, 13, 14, 3]
    assert v[:, 1].tolist() == [0, 2, 4, 6, 8, 1]


@st.composite
def _keyframes(draw):
    n_agents = draw(st.integers(1, 4))
    a, f, v = [], [], []
    for k in range(n_agents):
        gaps = draw(st.lists(st.integers(1, 12), min_size=0, max_size=5))
        f0 = draw(st.integers(0, 50))
        fr = np.concatenate([[f0], f0 + np.cumsum(gaps)]).astype(int)
        a += [k + 1] * len(fr)
        f += fr.tolist()
        v += [[draw(st.floats(-10, 10)), draw(st.floats(-10, 10))] for _ in fr]
    return np.array(a), np.array(f), np.array(v)


@SETTINGS
@given(_keyframes())
def test_fill_frames_properties(kf):
    a, f, v = kf
    oa, of, ov = fill_frames(a, f, v)
    # one row per frame from first to last keyframe of each agent
    for agent in np.unique(a):
        fr = of[oa == agent]
        assert fr.tolist() == list(range(f[a == agent].min(), f[a == agent].max() + 1))
    # keyframes are reproduced exactly
    idx = {(x, y): i for i, (x, y) in enumerate(zip(oa, of))}
    for ai, fi, vi in zip(a, f, v):
        assert np.allclose(ov[idx[(ai, fi)]], vi)


def test_resample_hand_example():
    tr = tracks_frame(np.array([1, 1, 2]), np.array([0, 10, 5]),
                      np.array([[0.0, 0.0], [2.0, 4.0], [9.0, 9.0]]), 10.0)
    out = resample(tr, np.array([0.0, 0.25, 0.5, 1.0, 1.2]))
    assert out["agent_id"].tolist() == [1, 1, 1, 2, 1]
    assert np.allclose(out["x_m"], [0, 0.5, 1.0, 9.0, 2.0])
    assert np.allclose(out["y_m"], [0, 1.0, 2.0, 9.0, 4.0])


@SETTINGS
@given(_keyframes(), st.floats(0.05, 2.0), st.floats(-1, 1), st.floats(-1, 1))
def test_resample_reproduces_linear_motion(kf, dt, vx, vy):
    """On straight constant-velocity tracks, resampling to any grid is exact and stays
    inside each agent's annotated span."""
    a, f, _ = kf
    oa, of, _ = fill_frames(a, f, np.zeros((len(f), 2)))
    xy = np.stack([oa * 100 + vx * of, vy * of], axis=1)
    tr = tracks_frame(oa, of, xy, 25.0)
    times = np.arange(0, of.max() / 25.0 + dt, dt)
    out = resample(tr, times)
    assert np.allclose(out["x_m"], out["agent_id"] * 100 + vx * out["time_s"] * 25, atol=1e-9)
    assert np.allclose(out["y_m"], vy * out["time_s"] * 25, atol=1e-9)
    span = tr.groupby("agent_id")["time_s"].agg(["min", "max"])
    s = span.loc[out["agent_id"]].to_numpy()
    assert ((out["time_s"].to_numpy() >= s[:, 0] - 1e-9) & (out["time_s"].to_numpy() <= s[:, 1] + 1e-9)).all()
    # every agent gets every grid time within its span
    for agent, (t0, t1) in span.iterrows():
        expected = ((times >= t0 - 1e-9) & (times <= t1 + 1e-9)).sum()
        assert (out["agent_id"] == agent).sum() == expected


def test_resample_empty():
    tr = pd.DataFrame({"frame": [], "time_s": [], "agent_id": [], "x_m": [], "y_m": []})
    assert resample(tr, np.array([0.0, 1.0])).empty


def test_empty_map_queries():
    om = obstacle_map(np.zeros((4, 4), bool), (0.0, 0.0), 0.5)
    q = np.array([[0.2, 0.3], [5.0, 5.0]])
    assert np.isinf(om.distance_to(q)).all()
    assert not om.occupied(q).any()
    assert np.isnan(om.closest_point(q)).all()
