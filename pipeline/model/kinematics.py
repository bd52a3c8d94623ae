"""Kinematics of the game: every strategy of an agent rolled out at once as arrays.

A strategy is ``T`` heading changes ``u`` (paper: θ(t) = θ(t−1) + u, u from a set of 7) and,
for the Decelerate alternative of ComputeSolution, ``T`` speed factors.  Strategies are rows
of one table so an agent's whole strategy set is evaluated with array operations:

* rows ``0 … 7^T − 1``: heading sequences at full speed (``u`` in lexicographic order of the
  action indices),
* the last ``2^T`` rows: deceleration patterns — straight ahead, each step either kept at
  full speed or slowed to ``decelerate_factor`` (16 patterns for T = 4, one of them the
  straight line itself).

Positions follow Eq. (player position): p(t) = p(t−1) + v·f(t)·Δt·(cos θ(t), sin θ(t)).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class StrategyTable:
    """All strategies of one agent, independent of where the agent is.

    Attributes
    ----------
    u : (S, T) heading change of each step (rad).
    speed_factor : (S, T) fraction of the agent's speed on each step.
    unit_positions : (S, T+1, 2) positions for an agent at the origin heading along +x
        with v·Δt = 1; ``unit_positions[:, 0]`` is the origin.
    unit_headings : (S, T+1) heading relative to the initial heading.
    n_heading : number of heading strategies (the first rows); the rest are decelerations.
    straight : row of the straight, full-speed strategy.
    """

    u: np.ndarray
    speed_factor: np.ndarray
    unit_positions: np.ndarray
    unit_headings: np.ndarray
    n_heading: int
    straight: int

    @property
    def n(self) -> int:
        return self.u.shape[0]

    @property
    def horizon(self) -> int:
        return self.u.shape[1]

    @property
    def is_decelerate(self) -> np.ndarray:
        out = np.zeros(self.n, dtype=bool)
        out[self.n_heading:] = True
        return out


def heading_sequences(actions: tuple[float, ...], horizon: int) -> np.ndarray:
    """All ``len(actions)**horizon`` sequences of heading changes, shape (S, T)."""
    a = np.asarray(actions, dtype=float)
    idx = np.indices((len(a),) * horizon).reshape(horizon, -1).T
    return a[idx]


def decelerate_patterns(horizon: int, factor: float) -> np.ndarray:
    """All ``2**horizon`` keep/slow speed patterns, shape (2^T, T); row 0 keeps full speed."""
    bits = np.indices((2,) * horizon).reshape(horizon, -1).T
    return np.where(bits == 1, factor, 1.0)


def unit_rollout(u: np.ndarray, speed_factor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (S, T+1, 2) and headings (S, T+1) from the origin, heading 0, v·Δt = 1."""
    heading = np.concatenate([np.zeros((u.shape[0], 1)), np.cumsum(u, axis=1)], axis=1)
    step = speed_factor[..., None] * np.stack([np.cos(heading[:, 1:]), np.sin(heading[:, 1:])], axis=-1)
    pos = np.concatenate([np.zeros((u.shape[0], 1, 2)), np.cumsum(step, axis=1)], axis=1)
    return pos, heading


@lru_cache(maxsize=16)
def strategy_table(actions: tuple[float, ...], horizon: int, decelerate_factor: float | None) -> StrategyTable:
    """The strategy table (cached: it depends only on the action set, T and the factor)."""
    u = heading_sequences(actions, horizon)
    f = np.ones_like(u)
    n_heading = u.shape[0]
    if decelerate_factor is not None:
        f_dec = decelerate_patterns(horizon, decelerate_factor)
        u = np.concatenate([u, np.zeros_like(f_dec)])
        f = np.concatenate([f, f_dec])
    pos, head = unit_rollout(u, f)
    zero = np.flatnonzero(np.all(u[:n_heading] == 0, axis=1))
    if zero.size != 1:
        raise ValueError("the action set must contain 0 (keep heading) exactly once")
    for arr in (u, f, pos, head):
        arr.setflags(write=False)
    return StrategyTable(u, f, pos, head, n_heading, int(zero[0]))


def rollout(table: StrategyTable, position: np.ndarray, heading: float, speed: float,
            dt: float, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
    """World positions (S, T+1, 2) of an agent at ``position`` with ``heading`` and ``speed``."""
    c, s = np.cos(heading), np.sin(heading)
    local = table.unit_positions[rows] * (speed * dt)
    world = np.empty_like(local)
    world[..., 0] = position[0] + c * local[..., 0] - s * local[..., 1]
    world[..., 1] = position[1] + s * local[..., 0] + c * local[..., 1]
    return world


def straight_line(position: np.ndarray, heading: float, speed: float, dt: float, horizon: int) -> np.ndarray:
    """The FirstEstimation of one agent: (T+1, 2) positions straight ahead at constant speed."""
    t = np.arange(horizon + 1)[:, None]
    return np.asarray(position, float)[None] + t * speed * dt * np.array([np.cos(heading), np.sin(heading)])


def substeps(points: np.ndarray, k: int) -> np.ndarray:
    """``k`` evenly spaced points on each step's segment (end included, start excluded).

    ``points`` (..., T+1, 2) → (..., T*k, 2).  Used for the obstacle constraint so a long
    step cannot jump over a thin wall.
    """
    a = points[..., :-1, None, :]
    b = points[..., 1:, None, :]
    w = (np.arange(1, k + 1) / k)[:, None]
    seg = a + (b - a) * w
    return seg.reshape(*points.shape[:-2], -1, 2)


def interpolate_path(points: np.ndarray, dt: float, times: np.ndarray) -> np.ndarray:
    """Piecewise-linear positions at ``times`` (s from the start) of a path sampled every ``dt``.

    ``points`` (..., T+1, 2); times beyond ``T*dt`` are extrapolated along the last step.
    """
    T = points.shape[-2] - 1
    s = np.asarray(times, float) / dt
    i = np.clip(np.floor(s).astype(int), 0, T - 1)
    w = (s - i)[:, None]
    return points[..., i, :] + (points[..., i + 1, :] - points[..., i, :]) * w
