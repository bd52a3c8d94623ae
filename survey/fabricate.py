"""A tiny fabricated video set in the render stage's layout, for tests and the load bench.

Writes ``<build>/videos/{part2,part3,training}/<id>.{mp4,webm}`` (H.264 yuv420p and VP9),
``key.csv``, ``arrows.csv`` and per-video JSON exactly per the shared contract, with
``n_per_condition`` videos per condition and part.  Arrows are drawn as white triangles on
black moving on straight lines; the robot (agent ``ROBOT_ID``) is one of them in GT/VFH.
Everything derives from ``seed`` (same seed → same files).
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from pipeline.paths import CONDITIONS, ROBOT_ID

WIDTH, HEIGHT = 320, 240
N_ARROWS = 4


def _write_video(path: Path, frames: np.ndarray, fps: int) -> None:
    import imageio_ffmpeg

    codec = ["-c:v", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart"] if path.suffix == ".mp4" else \
        ["-c:v", "libvpx-vp9", "-pix_fmt", "yuv420p", "-deadline", "realtime", "-cpu-used", "8", "-b:v", "200k"]
    import subprocess

    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{frames.shape[2]}x{frames.shape[1]}", "-r", str(fps), "-i", "-", "-an", *codec,
           "-frames:v", str(len(frames)), str(path)]
    subprocess.run(cmd, input=frames.tobytes(), check=True)


def _draw(xs: np.ndarray, ys: np.ndarray, hs: np.ndarray, circle: int | None) -> np.ndarray:
    import cv2

    n_frames = xs.shape[1]
    frames = np.zeros((n_frames, HEIGHT, WIDTH, 3), np.uint8)
    for f in range(n_frames):
        for a in range(xs.shape[0]):
            c, s = np.cos(hs[a, f]), np.sin(hs[a, f])
            tip = (xs[a, f] + 10 * c, ys[a, f] + 10 * s)
            left = (xs[a, f] - 6 * c - 6 * s, ys[a, f] - 6 * s + 6 * c)
            right = (xs[a, f] - 6 * c + 6 * s, ys[a, f] - 6 * s - 6 * c)
            pts = np.round(np.array([tip, left, right])).astype(np.int32)
            cv2.fillPoly(frames[f], [pts], (255, 255, 255))
            if circle == a:
                cv2.circle(frames[f], (int(xs[a, f]), int(ys[a, f])), 16, (255, 0, 0), 2)
    return frames


def fabricate_video_set(build: str | Path, *, n_per_condition: int = 3, n_training: int = 1,
                        seconds: float = 1.0, fps: int = 10, seed: int = 0) -> Path:
    """Write the fabricated set under ``build/videos`` and return that folder."""
    rng = np.random.default_rng(seed)
    out = Path(build) / "videos"
    for s in ("part2", "part3", "training"):
        (out / s).mkdir(parents=True, exist_ok=True)
    n_frames = int(round(seconds * fps))
    key_rows, arrow_rows = [], []
    specs = [("training", "", "", i) for i in range(n_training)]
    for part in ("part2", "part3"):
        for c in CONDITIONS:
            specs += [(part, c, f"exp{i + 1}", i) for i in range(n_per_condition)]
    for n, (s, cond, exp, _) in enumerate(specs):
        vid = f"v{n:03d}{rng.integers(1000, 9999)}"
        # slow enough to stay inside the frame for clips up to 2 s
        start = rng.uniform([60, 60], [WIDTH - 60, HEIGHT - 60], size=(N_ARROWS, 2))
        vel = rng.uniform(-25, 25, size=(N_ARROWS, 2)) / fps
        t = np.arange(n_frames)
        xs = start[:, :1] + vel[:, :1] * t
        ys = start[:, 1:] + vel[:, 1:] * t
        hs = np.repeat(np.arctan2(vel[:, 1:], vel[:, :1]), n_frames, axis=1)
        agents = list(rng.permutation(np.arange(1, N_ARROWS + 1)))
        if cond in ("GT", "VFH"):
            agents[int(rng.integers(N_ARROWS))] = ROBOT_ID
        # the circled agent in part 3: the robot in GT/VFH, a pedestrian in HO
        target = "" if s != "part3" else str(agents.index(ROBOT_ID) if ROBOT_ID in agents else int(rng.integers(N_ARROWS)))
        frames = _draw(xs, ys, hs, int(target) if target else None)
        for ext in ("mp4", "webm"):
            _write_video(out / s / f"{vid}.{ext}", frames, fps)
        meta = {"video_id": vid, "fps": fps, "width": WIDTH, "height": HEIGHT, "n_frames": n_frames,
                "agents": [{"arrow": a, "first_frame": 0, "x": xs[a].round(2).tolist(), "y": ys[a].round(2).tolist(),
                            "heading": hs[a].round(4).tolist()} for a in range(N_ARROWS)]}
        (out / f"{vid}.json").write_text(json.dumps(meta), encoding="utf-8")
        key_rows.append([vid, cond, exp, s, target])
        arrow_rows += [[vid, a, int(agents[a])] for a in range(N_ARROWS)]
    with (out / "key.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["video_id", "condition", "experiment", "set", "target_agent"])
        w.writerows(key_rows)
    with (out / "arrows.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["video_id", "arrow", "agent_id"])
        w.writerows(arrow_rows)
    return out


def fabricate_key_only(build: str | Path, *, n_per_condition: int = 7, seed: int = 0) -> Path:
    """Like :func:`fabricate_video_set` but with 1-frame videos (fast; for the load bench)."""
    return fabricate_video_set(build, n_per_condition=n_per_condition, n_training=1, seconds=0.2,
                               fps=5, seed=seed)
