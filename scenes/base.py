"""The small common interface every dataset module produces and every stage consumes.

A dataset module (``scenes.ucy``, ``scenes.eth``) turns raw annotations into a
:class:`Scene`; the extraction stage writes it under ``build/`` and :func:`scenes.load_scene`
reads it back.  Planners, metrics and the renderer only ever see these types.

Conventions shared by all consumers
-----------------------------------
* World positions are metres in the dataset's own world frame, exactly as its homography
  gives them (so they compare with the dataset's ``obsmat.txt``).
* ``world_to_pixel`` is a 3×3 matrix mapping homogeneous ``[x, y, 1]`` to ``[col, row, w]``
  in the scene's reference image (top-left origin, ``row`` down), whatever input order the
  dataset's own H file uses.  The renderer needs nothing else to place agents.
* The obstacle grid is axis-aligned in the world frame: cell ``grid[i, j]`` has its centre at
  ``(origin[0] + j * resolution, origin[1] + i * resolution)``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

TRACK_COLUMNS = ("frame", "time_s", "agent_id", "x_m", "y_m")


@dataclass(frozen=True)
class ObstacleMap:
    """Static obstacles as a world-aligned occupancy grid with a distance field.

    Parameters
    ----------
    grid : (rows, cols) bool array, True where a cell is an obstacle.
    origin : world (x, y) of the centre of cell ``[0, 0]``.
    resolution : cell size in metres.
    distance : (rows, cols) float array, metres from each cell centre to the closest
        obstacle cell centre (0 inside obstacles; +inf everywhere when there are none).
    nearest : (rows, cols, 2) int array, the ``(i, j)`` index of that closest obstacle cell.
    """

    grid: np.ndarray
    origin: tuple[float, float]
    resolution: float
    distance: np.ndarray
    nearest: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape  # type: ignore[return-value]

    def _cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xy = np.asarray(xy, dtype=float)
        j = np.rint((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        i = np.rint((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (i >= 0) & (i < self.grid.shape[0]) & (j >= 0) & (j < self.grid.shape[1])
        return np.clip(i, 0, self.grid.shape[0] - 1), np.clip(j, 0, self.grid.shape[1] - 1), inside

    def occupied(self, xy: np.ndarray) -> np.ndarray:
        """True where a world point falls in an obstacle cell (points off the map are free)."""
        i, j, inside = self._cells(xy)
        return self.grid[i, j] & inside

    def distance_to(self, xy: np.ndarray) -> np.ndarray:
        """Metres from each world point to the closest obstacle (exact to half a cell;
        ``inf`` when the map has no obstacle)."""
        if not self.grid.any():
            return np.full(np.shape(xy)[:-1], np.inf)
        p = self.closest_point(xy)
        return np.linalg.norm(np.asarray(xy, dtype=float) - p, axis=-1)

    def closest_point(self, xy: np.ndarray) -> np.ndarray:
        """World position of the obstacle cell closest to each point (``nan`` if none)."""
        i, j, _ = self._cells(xy)
        if not self.grid.any():
            return np.full(np.shape(xy), np.nan)
        ni = self.nearest[i, j, 0]
        nj = self.nearest[i, j, 1]
        return np.stack([self.origin[0] + nj * self.resolution,
                         self.origin[1] + ni * self.resolution], axis=-1)

    def world_of_cells(self) -> np.ndarray:
        """World (x, y) of every obstacle cell, shape (K, 2)."""
        ii, jj = np.nonzero(self.grid)
        return np.stack([self.origin[0] + jj * self.resolution,
                         self.origin[1] + ii * self.resolution], axis=-1)


@dataclass
class Scene:
    """One recorded scene, in metres.

    ``tracks`` has the columns of :data:`TRACK_COLUMNS`, one row per agent per video frame
    while the agent is annotated; ``time_s`` is ``frame / fps`` on the scene's own timeline.
    """

    scene_id: str
    fps: float
    tracks: pd.DataFrame
    world_to_pixel: np.ndarray
    image_size: tuple[int, int]  # (width, height) in pixels
    obstacles: ObstacleMap | None = None
    groups: list[list[int]] = field(default_factory=list)
    reference_image: str | None = None  # path of the reference photo, where one exists
    meta: dict = field(default_factory=dict)

    def pixel_of(self, xy: np.ndarray) -> np.ndarray:
        """World (x, y) → image (col, row) through :attr:`world_to_pixel`."""
        xy = np.asarray(xy, dtype=float)
        h = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1) @ self.world_to_pixel.T
        return h[..., :2] / h[..., 2:3]
