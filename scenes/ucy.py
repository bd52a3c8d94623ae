"""UCY scenes ("Crowds by Example"): ``annotation.vsp`` splines → world metres.

Control points are linearly interpolated to every video frame (25 fps) in vsp pixels, as
obsmat and the SGAN text files do, then pushed through the scene's ``pixel_to_world``
(the H file with its input order, plus the zara02 shift).  ``frame`` is the vsp (video)
frame, 0-based; zara's ``obsmat.txt`` frame is ``frame + UCY_OBSMAT_FRAME_OFFSET``.
Agent ids are the 1-based spline index (= the zara obsmat id).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from scenes import catalog
from scenes.base import Scene
from scenes.common import assemble_scene
from scenes.eth import parse_obsmat
from scenes.homography import H_INPUT_ROW_COL, apply, parse_h, pixel_to_world, vsp_to_pixel
from scenes.source import Source
from scenes.tracks import fill_frames, tracks_frame
from scenes.vsp import parse_vsp

#: A students03 obsmat id is matched to the spline whose H-old track has the smallest median
#: distance to it, if that is below this (the one-to-one ids match at a median 0.044 m,
#: data-formats.md §4) and the two overlap for at least half of the obsmat rows.
STUDENTS03_MATCH_MAX_M = 0.5
STUDENTS03_MATCH_MIN_OVERLAP = 0.5


def vsp_keyframes(splines: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Agent id (1-based spline index), frame and centred (x_v, y_v) of all control points."""
    if not splines:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2))
    agent = np.concatenate([np.full(len(s), k + 1, np.int64) for k, s in enumerate(splines)])
    allp = np.vstack(splines)
    return agent, allp[:, 2].astype(np.int64), allp[:, :2]


def vsp_tracks_pixels(splines: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every-frame (agent, frame, [col, row]) from the splines (linear in pixels)."""
    agent, frame, xyv = vsp_keyframes(splines)
    a, f, v = fill_frames(agent, frame, xyv)
    return a, f, apply(vsp_to_pixel(), v)


def build(spec: catalog.SceneSpec, src: Source) -> Scene:
    """Read one UCY scene folder into a :class:`Scene`."""
    vsp_rel = f"{spec.folder}/annotation.vsp"
    vsp = parse_vsp(src.text(vsp_rel), str(src.path(vsp_rel)))
    H = parse_h(src.text(spec.h_file), str(src.path(spec.h_file)))
    p2w = pixel_to_world(H, spec.h_input, spec.world_shift)
    agent, frame, px = vsp_tracks_pixels(vsp.splines)
    tracks = tracks_frame(agent, frame, apply(p2w, px), spec.fps)

    segs = None
    if len(vsp.line_obstacles):
        ends = apply(vsp_to_pixel(), vsp.line_obstacles[:, :4].reshape(-1, 2))
        segs = apply(p2w, ends).reshape(-1, 4)
    extra = {"frame_convention": "vsp frame (0-based video frame); obsmat frame = frame + "
                                 f"{catalog.UCY_OBSMAT_FRAME_OFFSET}",
             "sampling": "every video frame, linear between vsp control points (in pixels)",
             "n_splines": len(vsp.splines),
             "n_control_points": int(sum(len(s) for s in vsp.splines))}
    if len(vsp.cylinders):
        # The trailer's cylinders have time spans (standing people), so they are not static
        # obstacles; kept in the metadata, in the track frame.
        c = vsp.cylinders
        centre = apply(p2w, apply(vsp_to_pixel(), c[:, :2]))
        extra["cylinders"] = [{"x": float(x), "y": float(y), "radius_px": float(r),
                               "start_frame": int(s), "end_frame": int(e)}
                              for (x, y), r, s, e in zip(centre, c[:, 2], c[:, 4], c[:, 5])]
    id_map = None
    if spec.groups_id_space == "obsmat_match" and src.exists(f"{spec.folder}/groups.txt"):
        id_map, stats = match_obsmat_ids(spec, src, agent, frame, px)
        extra["obsmat_id_match"] = stats
    return assemble_scene(spec, src, tracks=tracks, H=H, fps=spec.fps,
                          default_size=catalog.UCY_FRAME_SIZE, extra_segments=segs,
                          group_id_map=id_map, extra_meta=extra)


def match_obsmat_ids(spec: catalog.SceneSpec, src: Source, agent: np.ndarray,
                     frame: np.ndarray, px: np.ndarray) -> tuple[dict[int, int], dict]:
    """students03: obsmat id → spline agent id, by matching positions in the H-old frame."""
    obs_rel = f"{spec.folder}/obsmat.txt"
    obs = parse_obsmat(src.text(obs_rel), str(src.path(obs_rel)))
    Hold = parse_h(src.text(catalog.STUDENTS03_OBSMAT_H_FILE),
                   str(src.path(catalog.STUDENTS03_OBSMAT_H_FILE)))
    ours = pd.DataFrame({"frame": frame, "agent": agent})
    ours[["x", "y"]] = apply(pixel_to_world(Hold, H_INPUT_ROW_COL), px)
    theirs = pd.DataFrame({"frame": obs[:, 0].astype(np.int64) - catalog.UCY_OBSMAT_FRAME_OFFSET,
                           "obs_id": obs[:, 1].astype(np.int64), "ox": obs[:, 2],
                           "oy": obs[:, 3]})
    j = theirs.merge(ours, on="frame")
    j["d"] = np.hypot(j["x"] - j["ox"], j["y"] - j["oy"])
    g = j.groupby(["obs_id", "agent"])["d"].agg(["median", "size"]).reset_index()
    n_rows = theirs.groupby("obs_id").size()
    g = g[g["size"] >= STUDENTS03_MATCH_MIN_OVERLAP * n_rows.loc[g["obs_id"]].to_numpy()]
    best = g.sort_values(["obs_id", "median"]).drop_duplicates("obs_id")
    best = best[best["median"] <= STUDENTS03_MATCH_MAX_M]
    id_map = dict(zip(best["obs_id"].tolist(), best["agent"].tolist()))
    stats = {"obsmat_ids": int(len(n_rows)), "matched": int(len(id_map)),
             "median_residual_m": float(best["median"].median()) if len(best) else None,
             "rule": f"min median distance in the H-old frame ≤ {STUDENTS03_MATCH_MAX_M} m, "
                     f"overlap ≥ {STUDENTS03_MATCH_MIN_OVERLAP:.0%} of the obsmat rows"}
    return id_map, stats
