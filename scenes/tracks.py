"""Track resampling (pure, vectorised): keyframes → every frame, and tracks → any time grid."""
from __future__ import annotations

import numpy as np
import pandas as pd

from scenes.base import TRACK_COLUMNS


def fill_frames(agent: np.ndarray, frame: np.ndarray, values: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear interpolation of keyframes to every integer frame, per agent.

    Parameters
    ----------
    agent, frame : (N,) keyframe agent ids and integer frames, sorted by agent then frame,
        frames strictly increasing within an agent.
    values : (N, D) values at the keyframes (e.g. pixel or world positions).

    Returns
    -------
    agent, frame, values at every frame from each agent's first to last keyframe.
    """
    agent = np.asarray(agent)
    frame = np.asarray(frame, dtype=np.int64)
    values = np.asarray(values, dtype=float).reshape(len(frame), -1)
    if len(frame) == 0:
        return agent[:0], frame[:0], values[:0]
    same = agent[1:] == agent[:-1]
    # each keyframe k emits frames f_k .. f_{k+1}-1 if the next keyframe is the same agent,
    # else only f_k (an agent's last keyframe)
    n = np.ones(len(frame), dtype=np.int64)
    n[:-1][same] = frame[1:][same] - frame[:-1][same]
    if np.any(n <= 0):
        raise ValueError("frames must increase strictly within each agent")
    k = np.repeat(np.arange(len(frame)), n)
    offset = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    nxt = np.minimum(k + 1, len(frame) - 1)
    has_next = np.zeros(len(frame), dtype=bool)
    has_next[:-1] = same
    span = np.where(has_next[k], frame[nxt] - frame[k], 1)
    t = (offset / span)[:, None]
    v = np.where(has_next[k][:, None], values[k] + (values[nxt] - values[k]) * t, values[k])
    return agent[k], frame[k] + offset, v


def tracks_frame(agent: np.ndarray, frame: np.ndarray, xy: np.ndarray, fps: float
                 ) -> pd.DataFrame:
    """The canonical tracks table, sorted by frame then agent."""
    df = pd.DataFrame({
        "frame": np.asarray(frame, dtype=np.int64),
        "time_s": np.asarray(frame, dtype=float) / fps,
        "agent_id": np.asarray(agent, dtype=np.int64),
        "x_m": np.asarray(xy, float)[:, 0],
        "y_m": np.asarray(xy, float)[:, 1],
    }, columns=list(TRACK_COLUMNS))
    return df.sort_values(["frame", "agent_id"], kind="stable").reset_index(drop=True)


def resample(tracks: pd.DataFrame, times: np.ndarray, *, tol: float = 1e-9) -> pd.DataFrame:
    """Positions of every agent at the given times, while it is annotated.

    Linear interpolation between an agent's samples; no extrapolation (an agent appears
    only at times within ``[first, last]`` of its own samples, ±``tol`` seconds).

    Parameters
    ----------
    tracks : table with ``time_s, agent_id, x_m, y_m`` (e.g. :attr:`Scene.tracks`).
    times : (T,) query times in seconds (any grid, e.g. ``np.arange(t0, t1, 1.2)``).

    Returns
    -------
    DataFrame with columns ``time_s, agent_id, x_m, y_m``, sorted by time then agent.
    """
    times = np.sort(np.asarray(times, dtype=float).ravel())
    df = tracks.sort_values(["agent_id", "time_s"], kind="stable")
    a = df["agent_id"].to_numpy()
    t = df["time_s"].to_numpy(float)
    xy = df[["x_m", "y_m"]].to_numpy(float)
    cols = {"time_s": [], "agent_id": [], "x_m": [], "y_m": []}
    if len(a) == 0 or len(times) == 0:
        return pd.DataFrame({k: np.array([], dtype=float if k != "agent_id" else np.int64)
                             for k in cols})
    starts = np.flatnonzero(np.r_[True, a[1:] != a[:-1]])
    ends = np.r_[starts[1:], len(a)]
    # query index range per agent (vectorised), then one gather
    lo = np.searchsorted(times, t[starts] - tol, side="left")
    hi = np.searchsorted(times, t[ends - 1] + tol, side="right")
    n = np.maximum(hi - lo, 0)
    seg = np.repeat(np.arange(len(starts)), n)
    q = times[np.repeat(lo, n) + np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)]
    # global sample position: search within each agent's slice by offsetting times by agent
    # rank (times are finite, so a large stride keeps agents' slices disjoint)
    stride = (max(abs(t).max(), abs(times).max()) + 1.0) * 4
    key = np.repeat(np.arange(len(starts)), ends - starts) * stride + t
    qk = seg * stride + np.clip(q, t[starts][seg], t[ends - 1][seg])
    idx = np.searchsorted(key, qk, side="right") - 1
    idx = np.clip(idx, starts[seg], ends[seg] - 1)
    nxt = np.minimum(idx + 1, ends[seg] - 1)
    dt = t[nxt] - t[idx]
    w = np.where(dt > 0, (np.clip(q, t[idx], t[nxt]) - t[idx]) / np.where(dt > 0, dt, 1), 0.0)
    pos = xy[idx] + (xy[nxt] - xy[idx]) * w[:, None]
    out = pd.DataFrame({"time_s": q, "agent_id": a[starts][seg], "x_m": pos[:, 0],
                        "y_m": pos[:, 1]})
    return out.sort_values(["time_s", "agent_id"], kind="stable").reset_index(drop=True)
