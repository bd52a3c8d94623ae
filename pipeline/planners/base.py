"""The planner interface: observe the scene at time t → a velocity command.

The GT planner, the VFH+ baseline and a user's own planner all implement :class:`Planner`.
The simulation loop (``pipeline.simulate``) calls :meth:`Planner.reset` once per run and
:meth:`Planner.plan` at every control cycle (2 Hz in the study), then moves the robot with
the returned velocity for one control period.  Planners are pure: they never touch files;
whatever they want inspected (predictions, groups, collision flags) goes in
:attr:`Command.debug` and the simulation loop logs it to rerun.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from scenes.base import ObstacleMap


@dataclass(frozen=True)
class Observation:
    """What the robot sees at one control cycle (world metres, seconds)."""

    t: float
    robot_position: np.ndarray            # (2,)
    robot_heading: float                  # rad, world frame, atan2(vy, vx)
    goal: np.ndarray                      # (2,)
    pedestrian_ids: np.ndarray            # (N,) int
    pedestrian_positions: np.ndarray      # (N, 2) at time t
    pedestrian_velocities: np.ndarray     # (N, 2) m/s, estimated from the recent past
    obstacles: ObstacleMap | None
    control_period: float = 0.5           # s, how long the command will be applied


@dataclass(frozen=True)
class Command:
    """A velocity to hold for one control period, plus anything worth inspecting."""

    velocity: np.ndarray                  # (2,) m/s in the world frame
    debug: dict = field(default_factory=dict)
    # Recognised keys (all optional), logged by the simulation loop:
    #   "plan": (T+1, 2) the robot's planned positions
    #   "predictions": {agent_id: (T+1, 2)} predicted pedestrian positions
    #   "groups": list[list[int]]   "collision_agents": bool   "collision_obstacles": bool
    #   "converged": bool   "iterations": int


@runtime_checkable
class Planner(Protocol):
    """A robot planner.  ``name`` is used in logs and reports."""

    name: str

    def reset(self, *, start: np.ndarray, goal: np.ndarray, speed: float,
              rng: np.random.Generator) -> None:
        """Start a new run from ``start`` towards ``goal`` at nominal ``speed`` (m/s)."""

    def plan(self, obs: Observation) -> Command:
        """Return the velocity to hold until the next control cycle."""
