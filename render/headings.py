"""Arrow headings from positions, smoothed so that standing agents do not flicker.

A heading taken straight from frame-to-frame differences spins wildly when an agent stands
still (the annotation jitter dominates the motion).  We smooth the track, and hold the last
heading whenever the agent is slower than a walking threshold, with hysteresis so the
arrow does not toggle around the threshold.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

#: Gaussian smoothing of positions before differencing, in seconds (about one step).
SMOOTH_SIGMA_S = 0.3
#: Below this world speed (m/s) an agent counts as standing and its arrow keeps its heading…
STILL_SPEED_MPS = 0.15
#: …until it is faster than this again (hysteresis band).
MOVE_SPEED_MPS = 0.3
#: Heading of an agent that never moves in the clip: pointing up the image.
DEFAULT_HEADING = -np.pi / 2


def smooth_headings(px: np.ndarray, world: np.ndarray, fps: float, *,
                    sigma_s: float = SMOOTH_SIGMA_S, still_speed: float = STILL_SPEED_MPS,
                    move_speed: float = MOVE_SPEED_MPS,
                    default: float = DEFAULT_HEADING) -> np.ndarray:
    """Heading of one agent at each frame of a contiguous track.

    Parameters
    ----------
    px : (T, 2) pixel positions (col, row), one per frame.
    world : (T, 2) the same positions in metres (only their speed is used).
    fps : frames per second.
    sigma_s, still_speed, move_speed, default : see the module constants.

    Returns
    -------
    (T,) headings in radians, ``atan2(d row, d col)``.  While the agent stands (speed below
    ``still_speed`` after having been below ``move_speed``), the last moving heading is kept;
    standing before the first motion takes the first moving heading.
    """
    px = np.asarray(px, dtype=float)
    world = np.asarray(world, dtype=float)
    n = len(px)
    if n == 0:
        return np.zeros(0)
    if n == 1:
        return np.full(1, default)
    sigma = max(sigma_s * fps, 1e-6)
    spx = gaussian_filter1d(px, sigma, axis=0, mode="nearest")
    sw = gaussian_filter1d(world, sigma, axis=0, mode="nearest")
    vel = np.gradient(spx, axis=0)
    speed = np.linalg.norm(np.gradient(sw, axis=0), axis=1) * fps
    raw = np.arctan2(vel[:, 1], vel[:, 0])

    out = np.empty(n)
    moving = False
    last = np.nan
    for t in range(n):  # hysteresis is sequential; T is a few hundred frames
        if speed[t] > move_speed:
            moving = True
        elif speed[t] < still_speed:
            moving = False
        if moving:
            last = raw[t]
        out[t] = last
    if np.isnan(last):  # never moved: face along the net displacement, if any
        d = px[-1] - px[0]
        return np.full(n, np.arctan2(d[1], d[0]) if np.hypot(*d) > 1.0 else default)
    first = np.flatnonzero(~np.isnan(out))[0]
    out[:first] = out[first]
    return out
