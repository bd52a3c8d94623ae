"""The GT robot planner: the paper's game-theoretic model in a receding-horizon loop.

At every control cycle (2 Hz in the study) :meth:`GTPlanner.plan` builds the game from the
observation — every observed pedestrian (or recognised group) at its observed speed, goal
straight ahead; the robot at its nominal speed towards its real goal — plays it by
sequential best response with the robot moving first (so the robot yields rather than
expecting people to yield to it), and returns the first action of the robot's strategy as
a velocity, held for one control period.

* within ``goal_tolerance_m`` of the goal: stop (zero velocity);
* closer to the goal than one control period of travel: head straight for it and arrive
  (the discrete action set could otherwise circle the goal);
* the Decelerate pattern won: the first step's speed factor slows the robot down.

Pedestrians that cannot come within β of the robot during the horizon are culled from the
game (they keep their straight first estimate in the predictions).
"""
from __future__ import annotations

import numpy as np

from pipeline.model.costs import path_obstacle_violation
from pipeline.model.game import Agent, pedestrian_agent, play, robot_agent
from pipeline.model.groups import recognise_groups
from pipeline.model.kinematics import straight_line, substeps
from pipeline.model.params import ModelParams, load_params
from pipeline.paths import ROBOT_ID
from pipeline.planners.base import Command, Observation


class GTPlanner:
    """Game-theoretic planner (paper, Algorithms 1–3).

    Parameters
    ----------
    params : ModelParams, optional
        Model parameters; default :func:`pipeline.model.params.load_params` (``scenes/model.json``).
    cull : bool
        Leave out pedestrians that cannot interact with the robot within the horizon.
    """

    name = "GT"

    def __init__(self, params: ModelParams | None = None, *, cull: bool = True):
        self.params = load_params() if params is None else params
        self.cull = cull
        self.start = np.zeros(2)
        self.goal = np.zeros(2)
        self.speed = float(self.params.robot_speed_mps)
        self.rng = np.random.default_rng(0)

    def reset(self, *, start: np.ndarray, goal: np.ndarray, speed: float | None = None,
              rng: np.random.Generator | None = None) -> None:
        self.start = np.asarray(start, float).copy()
        self.goal = np.asarray(goal, float).copy()
        self.speed = float(self.params.robot_speed_mps if speed is None else speed)
        self.rng = np.random.default_rng(0) if rng is None else rng  # unused: the planner is deterministic

    # ------------------------------------------------------------------------------------
    def plan(self, obs: Observation) -> Command:
        p = self.params
        T, dt = int(p.horizon_steps), float(p.dt_s)
        pos = np.asarray(obs.robot_position, float)
        goal = np.asarray(obs.goal if obs.goal is not None else self.goal, float)
        ids = np.asarray(obs.pedestrian_ids, dtype=np.int64).reshape(-1)
        ped_p = np.asarray(obs.pedestrian_positions, float).reshape(-1, 2)
        ped_v = np.nan_to_num(np.asarray(obs.pedestrian_velocities, float).reshape(-1, 2))
        to_goal = goal - pos
        dist = float(np.linalg.norm(to_goal))
        straight_preds = {int(i): straight_line(ped_p[k], float(np.arctan2(ped_v[k, 1], ped_v[k, 0])),
                                                float(np.linalg.norm(ped_v[k])), dt, T)
                          for k, i in enumerate(ids)}
        base_debug = {"predictions": straight_preds, "groups": [], "collision_agents": False,
                      "collision_obstacles": False, "converged": True, "iterations": 0}
        if dist <= p.goal_tolerance_m:
            return Command(np.zeros(2), {**base_debug, "plan": np.repeat(pos[None], T + 1, axis=0),
                                         "arrived": True})
        period = float(obs.control_period)

        keep = np.ones(len(ids), dtype=bool)
        if self.cull and len(ids):
            reach = (self.speed + np.linalg.norm(ped_v, axis=1)) * T * dt + p.beta_m + p.culling_margin_m
            keep = np.linalg.norm(ped_p - pos, axis=1) <= reach
        kid = np.flatnonzero(keep)
        groups = recognise_groups(ped_p[kid], ped_v[kid], max_distance=p.group_distance_m,
                                  max_heading=p.group_heading_rad, min_speed=p.min_moving_speed_mps)
        agents: list[Agent] = [robot_agent(ROBOT_ID, pos, float(obs.robot_heading), self.speed, goal)]
        for g in groups:
            members = kid[g]
            agents.append(pedestrian_agent(ids[members], ped_p[members], ped_v[members], p))
        result = play(agents, p, obs.obstacles)
        s = int(result.strategies[0])
        tab = result.table
        heading = float(obs.robot_heading) + float(tab.u[s, 0])
        speed = self.speed * float(tab.speed_factor[s, 0])
        velocity = speed * np.array([np.cos(heading), np.sin(heading)])
        plan_path = result.paths[0][0]
        preds = dict(straight_preds)
        for aid, path in result.member_paths().items():
            if aid != ROBOT_ID:
                preds[int(aid)] = path
        arriving = False
        if dist <= self.speed * T * dt:
            # Final approach: constant-speed rollouts overshoot a goal inside the horizon and
            # the discrete headings rarely point at it, so head straight in and stop there
            # whenever that path keeps everybody's vital space under the game's predictions.
            direct = _direct_path(pos, goal, self.speed, dt, T)
            if _keeps_vital_space(direct, pos, list(preds.values()), p.beta_m, int(p.vital_substeps)) \
                    and not _hits_obstacle(direct, obs.obstacles, int(p.obstacle_substeps)):
                arriving = True
                plan_path = direct
                velocity = to_goal / dist * min(self.speed, dist / period)
        debug = {
            "plan": plan_path,
            "predictions": preds,
            "groups": [[int(x) for x in ids[kid[g]]] for g in groups if len(g) > 1],
            "collision_agents": bool(result.collision_agents[0]),
            "collision_obstacles": bool(result.collision_obstacles[0]),
            "converged": bool(result.converged),
            "iterations": int(result.iterations),
            "decelerated": bool(result.decelerated[0]),
            "fallback": bool(result.fallback[0]),
            "n_agents_in_game": len(agents),
            "arriving": arriving,
        }
        return Command(velocity, debug)


def _direct_path(pos: np.ndarray, goal: np.ndarray, speed: float, dt: float, T: int) -> np.ndarray:
    """(T+1, 2) straight towards ``goal`` at ``speed``, stopping on it."""
    d = goal - pos
    dist = float(np.linalg.norm(d))
    s = np.minimum(np.arange(T + 1) * speed * dt, dist)
    return pos[None] + (d / max(dist, 1e-12))[None] * s[:, None]


def _keeps_vital_space(path: np.ndarray, pos: np.ndarray, others: list[np.ndarray], beta: float,
                       k: int) -> bool:
    if not others:
        return True
    o = np.stack(others)                                   # (M, T+1, 2)
    d0 = np.linalg.norm(o[:, 0] - pos, axis=-1)
    b = np.minimum(beta, 0.99 * d0)
    own = substeps(path[None], k)[0]
    d = np.linalg.norm(substeps(o, k) - own[None], axis=-1)
    return bool((d >= b[:, None]).all())


def _hits_obstacle(path: np.ndarray, obstacles, k: int) -> bool:
    if obstacles is None or not obstacles.grid.any():
        return False
    pts = np.concatenate([path[:1], substeps(path[None], k)[0]])[None]
    return bool(path_obstacle_violation(pts, obstacles)[0] > 0)
