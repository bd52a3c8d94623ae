"""The game (Algorithms 1–3): FirstEstimation, CheckCollision, ComputeSolution, sequential best response.

Every agent (a pedestrian, a recognised group, or the robot) is an :class:`Agent` with a
reference position, heading, constant speed and goal; group members ride along at fixed
offsets and share one strategy.  :func:`play` returns every agent's chosen strategy and
predicted positions, and whether sequential best response reached a Nash equilibrium
(a full sweep in which no agent changed its strategy) within ``max_iterations`` sweeps.

Reading of the paper's algorithm, where it leaves room:

* **Cost per agent.**  J = Φ_goal + Φ_smooth, plus Φ_obs only for an agent whose straight
  first estimate meets an obstacle (Implementation: "Φ_obs can be neglected if the first
  estimation ... does not intersect any static obstacle").
* **Constraints.**  Vital space ‖p_i(t) − p_j(t)‖ ≥ β against every other agent's current
  plan, checked at ``vital_substeps`` points per step (at the step ends only, two walkers
  meeting head-on at 2.4 m/s would pass through each other between samples), and no rollout point (``obstacle_substeps`` per step) inside an
  obstacle.  A pair already closer than β now must not get closer than it is (β_ij =
  min(β, 0.99·d_ij(0))), otherwise every strategy of both would be infeasible.  An agent
  that starts inside an obstacle cell (people entering shops) ignores the obstacle constraint.
* **ComputeSolution.**  (i) straight plan violates someone's vital space → the lower-cost
  of the best heading strategy (the game) and the best of the 2^T deceleration patterns;
  (ii) only the first estimate meets an obstacle → best heading strategy (individual
  optimisation, still subject to the constraints); (iii) otherwise keep straight.  For a
  pedestrian, (iii) *is* its best response: its goal lies straight ahead at v·T·Δt, which
  only the straight line reaches with zero detour.  The robot's goal is real and usually
  not straight ahead, so the robot always takes case (i)/(ii) (it always optimises).
* **No feasible strategy.**  Fall back to the strategy that is least inside obstacles, then
  least inside vital spaces, then cheapest; the agent is flagged ``fallback``.
* **Culling.**  Agent j is left out of i's constraint when they cannot come within β
  during the horizon: ‖p_i − p_j‖ > reach_i + reach_j + β + margin, reach = v·T·Δt +
  group radius.  This changes no result, only the work.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.model.costs import (goal_cost, obstacle_cost, obstacle_violation, smooth_cost,
                                  vital_space_violation_pairs)
from pipeline.model.kinematics import StrategyTable, rollout, strategy_table, substeps
from pipeline.model.params import ModelParams
from scenes.base import ObstacleMap


@dataclass(frozen=True)
class Agent:
    """One player of the game.

    ``position`` is the reference point (a group's centroid), ``offsets`` (K, 2) the members'
    positions relative to it (``[[0, 0]]`` for a single agent), ``ids`` the members' agent ids.
    """

    position: np.ndarray
    heading: float
    speed: float
    goal: np.ndarray
    offsets: np.ndarray = field(default_factory=lambda: np.zeros((1, 2)))
    ids: tuple[int, ...] = (0,)
    is_robot: bool = False

    @property
    def radius(self) -> float:
        return float(np.linalg.norm(self.offsets, axis=1).max())


def pedestrian_agent(ids, positions, velocities, params: ModelParams) -> Agent:
    """A pedestrian or group: constant observed speed, goal straight ahead at v·T·Δt (paper)."""
    p = np.asarray(positions, float).reshape(-1, 2)
    v = np.asarray(velocities, float).reshape(-1, 2)
    centre = p.mean(axis=0)
    vel = v.mean(axis=0)
    speed = float(np.linalg.norm(vel))
    heading = float(np.arctan2(vel[1], vel[0])) if speed > 0 else 0.0
    goal = centre + speed * params.horizon_steps * params.dt_s * np.array([np.cos(heading), np.sin(heading)])
    return Agent(centre, heading, speed, goal, p - centre, tuple(int(i) for i in np.atleast_1d(ids)))


def robot_agent(agent_id: int, position, heading: float, speed: float, goal) -> Agent:
    """The robot player: its real goal and nominal speed."""
    return Agent(np.asarray(position, float), float(heading), float(speed), np.asarray(goal, float),
                 np.zeros((1, 2)), (int(agent_id),), True)


@dataclass
class GameResult:
    """Outcome of :func:`play`.

    ``strategies[i]`` is a row of ``table``; ``paths[i]`` (K_i, T+1, 2) the predicted positions
    of agent i's members; ``collision_agents`` / ``collision_obstacles`` the CheckCollision
    flags of the first estimate; ``decelerated`` whether a deceleration pattern was chosen.
    """

    agents: list[Agent]
    table: StrategyTable
    strategies: np.ndarray
    paths: list[np.ndarray]
    costs: np.ndarray
    collision_agents: np.ndarray
    collision_obstacles: np.ndarray
    decelerated: np.ndarray
    fallback: np.ndarray
    converged: bool
    iterations: int
    _game: "_Game" = field(repr=False, default=None)

    def member_paths(self) -> dict[int, np.ndarray]:
        """Agent id → (T+1, 2) predicted positions, for every member of every agent."""
        return {aid: path[k] for a, path in zip(self.agents, self.paths) for k, aid in enumerate(a.ids)}

    def unilateral_costs(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Cost J of every strategy of agent i and whether it is feasible, others fixed at their plans."""
        return self._game.evaluate(i, self.strategies)


class _Game:
    """Per-agent arrays, computed lazily (most agents never need their full strategy set)."""

    def __init__(self, agents: list[Agent], params: ModelParams, obstacles: ObstacleMap | None):
        self.agents = agents
        self.p = params
        self.obstacles = obstacles if (obstacles is not None and obstacles.grid.any()) else None
        self.table = strategy_table(tuple(params.actions_rad), int(params.horizon_steps),
                                    float(params.decelerate_factor) if params.decelerate_enabled else None)
        self.gamma = np.asarray(params.gamma, float)
        self.smooth = smooth_cost(self.table.u, self.gamma)
        n = len(agents)
        self._rolls: dict[int, np.ndarray] = {}
        self._base: dict[int, np.ndarray] = {}
        self._obs_bad: dict[int, np.ndarray] = {}
        self._vital: dict[int, np.ndarray] = {}
        self.k_vital = int(params.vital_substeps)
        T, dt = self.table.horizon, params.dt_s
        ref = np.array([a.position for a in agents]).reshape(n, 2)
        reach = np.array([a.speed * T * dt + a.radius for a in agents])
        dist = np.linalg.norm(ref[:, None] - ref[None], axis=-1)
        near = dist <= reach[:, None] + reach[None, :] + params.beta_m + params.culling_margin_m
        np.fill_diagonal(near, False)
        self.neighbours = [np.flatnonzero(near[i]) for i in range(n)]
        self.inside = np.zeros(n, dtype=bool)
        if self.obstacles is not None:
            for i, a in enumerate(agents):
                self.inside[i] = bool(self.obstacles.occupied(a.position + a.offsets).any())
        self.c_obs = np.zeros(n, dtype=bool)
        straight = self.table.straight
        for i in range(n):
            if self.obstacles is not None and not self.inside[i]:
                pts = self.points(i, np.array([straight]))
                self.c_obs[i] = obstacle_violation(substeps(pts, params.obstacle_substeps), self.obstacles)[0] > 0

    # -- arrays of one agent -------------------------------------------------------------
    def points(self, i: int, rows: np.ndarray | slice) -> np.ndarray:
        """Member positions (S, K, T+1, 2) for the given strategy rows."""
        if isinstance(rows, slice) and i in self._rolls:
            return self._rolls[i]
        a = self.agents[i]
        centre = rollout(self.table, a.position, a.heading, a.speed, self.p.dt_s, rows)
        pts = centre[:, None] + a.offsets[None, :, None, :]
        if isinstance(rows, slice):
            self._rolls[i] = pts
        return pts

    def base_cost(self, i: int) -> np.ndarray:
        """J without the (other-dependent) constraints, all strategies."""
        if i not in self._base:
            a = self.agents[i]
            pts = self.points(i, slice(None))
            J = goal_cost(pts.mean(axis=1), a.goal, self.gamma) + self.smooth
            if self.c_obs[i]:
                J = J + obstacle_cost(pts, self.obstacles, self.p.rho, self.p.obstacle_min_distance_m)
            self._base[i] = J
        return self._base[i]

    def obstacle_bad(self, i: int) -> np.ndarray:
        if i not in self._obs_bad:
            if self.obstacles is None or self.inside[i]:
                self._obs_bad[i] = np.zeros(self.table.n)
            else:
                pts = self.points(i, slice(None))
                self._obs_bad[i] = obstacle_violation(substeps(pts, self.p.obstacle_substeps), self.obstacles)
        return self._obs_bad[i]

    def vital_points(self, i: int) -> np.ndarray:
        """All strategies' member sample points for the vital-space check (S, K, T*k, 2)."""
        if i not in self._vital:
            self._vital[i] = substeps(self.points(i, slice(None)), self.k_vital)
        return self._vital[i]

    def others(self, i: int, paths: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Neighbours' member sample points that any strategy of i could come within β of.

        Returns points (Q, 2), their sample index (Q,) and the per-pair β (K_i, Q).  At
        sample time τ every strategy of i lies within v_i·τ + radius_i of its reference
        position, so points farther than that plus β are dropped (an exact pruning).
        """
        a = self.agents[i]
        nb = self.neighbours[i]
        K = len(a.offsets)
        if nb.size == 0:
            return np.zeros((0, 2)), np.zeros(0, dtype=int), np.zeros((K, 0))
        pts = np.concatenate([paths[j] for j in nb], axis=0)            # (M, T+1, 2)
        own0 = a.position + a.offsets
        d0 = np.linalg.norm(own0[:, None] - pts[None, :, 0], axis=-1)   # (K, M)
        beta = np.minimum(self.p.beta_m, 0.99 * d0)
        sub = substeps(pts, self.k_vital)                               # (M, P, 2)
        P = sub.shape[1]
        tau = self.p.dt_s * np.arange(1, P + 1) / self.k_vital
        bound = a.speed * tau + a.radius + self.p.beta_m
        close = np.linalg.norm(sub - a.position, axis=-1) <= bound[None]  # (M, P)
        m, s = np.nonzero(close)
        return sub[m, s], s, beta[:, m]

    def violation(self, i: int, paths: list[np.ndarray], rows: slice | np.ndarray = slice(None)) -> np.ndarray:
        """Vital-space violation of i's strategies (all, or ``rows``) against the others' plans."""
        pts, sample, beta = self.others(i, paths)
        own = self.vital_points(i) if isinstance(rows, slice) else \
            substeps(self.points(i, rows), self.k_vital)
        return vital_space_violation_pairs(own, pts, sample, beta)

    def evaluate(self, i: int, strategies: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J, feasible) of all of i's strategies against the others' ``strategies``."""
        paths = [self.points(j, np.array([s]))[0] for j, s in enumerate(strategies)]
        va = self.violation(i, paths)
        return self.base_cost(i), (va == 0) & (self.obstacle_bad(i) == 0)

    # -- Algorithm 2 -------------------------------------------------------------------------
    def check_collision(self, i: int, paths: list[np.ndarray]) -> tuple[bool, bool]:
        """CheckCollision: does i's straight plan break a vital space / meet an obstacle?"""
        c_agents = self.violation(i, paths, np.array([self.table.straight]))[0] > 0
        return bool(c_agents), bool(self.c_obs[i])

    def compute_solution(self, i: int, paths: list[np.ndarray]) -> tuple[int, bool]:
        """ComputeSolution → (strategy row, fallback?)."""
        c_agents, c_obs = self.check_collision(i, paths)
        tab = self.table
        if not (c_agents or c_obs or self.agents[i].is_robot):
            return tab.straight, False
        J = self.base_cost(i)
        ob = self.obstacle_bad(i)
        va = self.violation(i, paths)
        cand = np.ones(tab.n, dtype=bool) if c_agents else ~tab.is_decelerate
        feasible = cand & (va == 0) & (ob == 0)
        if feasible.any():
            return int(np.argmin(np.where(feasible, J, np.inf))), False
        rows = np.flatnonzero(cand)
        order = np.lexsort((J[rows], va[rows], ob[rows]))
        return int(rows[order[0]]), True


def first_estimation(agents: list[Agent], table: StrategyTable) -> np.ndarray:
    """FirstEstimation: every agent straight ahead (strategy row of u = 0 at full speed)."""
    return np.full(len(agents), table.straight, dtype=int)


def _sweep_until_stable(game: _Game, order: np.ndarray, max_iterations: int):
    """Sequential best response over ``order`` from the first estimate (Algorithm 3)."""
    tab = game.table
    n = len(game.agents)
    strategies = first_estimation(game.agents, tab)
    paths = [game.points(i, np.array([tab.straight]))[0] for i in range(n)]
    fallback = np.zeros(n, dtype=bool)
    converged = False
    sweeps = 0
    for sweeps in range(1, int(max_iterations) + 1):
        changed = False
        for i in order:
            s, fb = game.compute_solution(i, paths)
            fallback[i] = fb
            if s != strategies[i]:
                strategies[i] = s
                paths[i] = game.points(i, np.array([s]))[0]
                changed = True
        if not changed:
            converged = True
            break
    return strategies, paths, fallback, converged, sweeps


def _result(game: _Game, strategies, paths, c_agents, fallback, converged, sweeps) -> GameResult:
    tab = game.table
    n = len(game.agents)
    costs = np.array([game.base_cost(i)[s] for i, s in enumerate(strategies)]) if n else np.zeros(0)
    return GameResult(game.agents, tab, np.asarray(strategies, int), paths, costs, c_agents,
                      game.c_obs.copy(), tab.is_decelerate[strategies] if n else np.zeros(0, bool),
                      fallback, converged, sweeps, game)


def play(agents: list[Agent], params: ModelParams, obstacles: ObstacleMap | None = None, *,
         order: np.ndarray | list[int] | None = None) -> GameResult:
    """Play the game by sequential best response (Algorithm 3) from the first estimate.

    Agents take turns in ``order`` (default: list order); a sweep in which nobody changes
    strategy ends the game at a Nash equilibrium (``converged=True``).  After
    ``max_iterations`` sweeps the current strategies are returned with ``converged=False``.
    """
    game = _Game(list(agents), params, obstacles)
    n = len(agents)
    order = np.arange(n) if order is None else np.asarray(order, int)
    paths0 = [game.points(i, np.array([game.table.straight]))[0] for i in range(n)]
    c_agents = np.array([game.check_collision(i, paths0)[0] for i in range(n)], dtype=bool)
    strategies, paths, fallback, converged, sweeps = _sweep_until_stable(game, order, params.max_iterations)
    return _result(game, strategies, paths, c_agents, fallback, converged, sweeps)


def solve_perspective(agents: list[Agent], params: ModelParams,
                      obstacles: ObstacleMap | None = None) -> GameResult:
    """Algorithm 1 read literally: each agent solves the game from its own point of view.

    Every agent i checks its straight first estimate against everybody else's
    (CheckCollision on FirstEstimation).  Without a collision it keeps straight, or
    optimises alone when it meets an obstacle (the robot always optimises); with one it
    plays the game with itself moving first (Algorithm 3, order i, i+1, …, i−1), restricted
    to the agents it is connected to through possible interactions, and keeps its own part
    of that equilibrium.  So in a head-on encounter *both* walkers step aside, each
    expecting to be the one who yields — which is what people do.  The joint result is not
    a Nash equilibrium in general; ``converged`` is True when every agent's game converged,
    ``iterations`` the largest number of sweeps.
    """
    game = _Game(list(agents), params, obstacles)
    tab = game.table
    n = len(agents)
    paths0 = [game.points(i, np.array([tab.straight]))[0] for i in range(n)]
    c_agents = np.array([game.check_collision(i, paths0)[0] for i in range(n)], dtype=bool)
    strategies = first_estimation(agents, tab)
    fallback = np.zeros(n, dtype=bool)
    converged, iterations = True, 1
    comp = _components(game.neighbours)
    for i in range(n):
        if not c_agents[i]:
            s, fb = game.compute_solution(i, paths0)
        else:
            members = comp[i]
            k = int(np.flatnonzero(members == i)[0])
            sub_order = np.concatenate([members[k:], members[:k]])
            sub = _SubGame(game, members)
            st, _, fbs, conv, sw = _sweep_until_stable(sub, np.searchsorted(members, sub_order),
                                                       params.max_iterations)
            s, fb = int(st[k]), bool(fbs[k])
            converged &= conv
            iterations = max(iterations, sw)
        strategies[i] = s
        fallback[i] = fb
    paths = [game.points(i, np.array([s]))[0] for i, s in enumerate(strategies)]
    return _result(game, strategies, paths, c_agents, fallback, converged, iterations)


def _components(neighbours: list[np.ndarray]) -> list[np.ndarray]:
    """Connected component (sorted indices) of each agent in the interaction graph."""
    n = len(neighbours)
    label = -np.ones(n, dtype=int)
    comps: list[np.ndarray] = []
    for s in range(n):
        if label[s] >= 0:
            continue
        stack, comp = [s], []
        label[s] = len(comps)
        while stack:
            k = stack.pop()
            comp.append(k)
            for j in neighbours[k]:
                if label[j] < 0:
                    label[j] = len(comps)
                    stack.append(int(j))
        comps.append(np.array(sorted(comp)))
    return [comps[label[i]] for i in range(n)]


class _SubGame:
    """A view of a :class:`_Game` restricted to some agents (shares the cached arrays)."""

    def __init__(self, game: _Game, members: np.ndarray):
        self.g = game
        self.members = members
        self.agents = [game.agents[m] for m in members]
        self.table = game.table
        self._local = {int(m): k for k, m in enumerate(members)}

    def points(self, k, rows):
        return self.g.points(int(self.members[k]), rows)

    def compute_solution(self, k, paths):
        full = [None] * len(self.g.agents)
        for kk, m in enumerate(self.members):
            full[m] = paths[kk]
        return self.g.compute_solution(int(self.members[k]), full)
