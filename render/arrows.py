"""Drawing one survey frame from arrays: identical blue arrows, an optional red circle.

Everything here is pure (numpy arrays in, a uint8 RGB image out) and knows nothing about
agents, robots or conditions: an arrow is a position and a heading, so the robot cannot be
drawn differently from a pedestrian even by mistake.

Coordinates are image pixels, ``x`` = column, ``y`` = row (row down); a heading is
``atan2(d row, d col)``, so heading 0 points right and +pi/2 points down the image.
"""
from __future__ import annotations

import cv2
import numpy as np

#: Plain grey background of the test set-up (paper Fig. 3c: no imagery, no labels).
BACKGROUND_RGB = (128, 128, 128)
#: The one arrow colour, for pedestrians and the robot alike.
ARROW_RGB = (30, 70, 230)
#: Colour of the circle around the part-three target.
CIRCLE_RGB = (235, 25, 25)

#: Arrow size in pixels (constant, whatever the scene's scale).  About a pedestrian's
#: shoulder width on the UCY images (0.022 m/px → 22 px ≈ 0.5 m).
ARROW_LENGTH_PX = 22.0
ARROW_WIDTH_PX = 13.0
#: Shaft width and head length as fractions of the arrow's width / length.
SHAFT_WIDTH_FRAC = 0.42
HEAD_LENGTH_FRAC = 0.45
#: Circle radius and line thickness; the radius clears the arrow's half-length so the
#: circle never touches the arrow it marks.
CIRCLE_RADIUS_PX = 19.0
CIRCLE_THICKNESS_PX = 2

#: Sub-pixel precision of OpenCV's anti-aliased drawing (coordinates × 2**SHIFT).
SHIFT = 4
_SCALE = float(1 << SHIFT)


def arrow_outline(length: float = ARROW_LENGTH_PX, width: float = ARROW_WIDTH_PX) -> np.ndarray:
    """The arrow polygon pointing along +x, centred on its centre of length, shape (7, 2)."""
    half_l, half_w = length / 2.0, width / 2.0
    shaft = width * SHAFT_WIDTH_FRAC / 2.0
    neck = half_l - length * HEAD_LENGTH_FRAC
    return np.array([
        [half_l, 0.0],          # tip
        [neck, half_w],
        [neck, shaft],
        [-half_l, shaft],
        [-half_l, -shaft],
        [neck, -shaft],
        [neck, -half_w],
    ])


_OUTLINE = arrow_outline()


def arrow_polygons(xy: np.ndarray, heading: np.ndarray, outline: np.ndarray = _OUTLINE) -> np.ndarray:
    """Rotate and place the arrow outline at every point.

    Parameters
    ----------
    xy : (N, 2) pixel positions (col, row).
    heading : (N,) radians, ``atan2(d row, d col)``.
    outline : (P, 2) polygon pointing along +x.

    Returns
    -------
    (N, P, 2) float array of polygon vertices in pixels.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    heading = np.asarray(heading, dtype=float).reshape(-1)
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    ox, oy = outline[None, :, 0], outline[None, :, 1]
    # Image coordinates are a rotation like any other: (col, row) = R(heading) · (u, v).
    cols = xy[:, :1] + c * ox - s * oy
    rows = xy[:, 1:] + s * ox + c * oy
    return np.stack([cols, rows], axis=-1)


def _fixed(points: np.ndarray) -> np.ndarray:
    # OpenCV samples pixel centres at integer coordinates; positions are already in that
    # convention (pixel (c, r) covers c-0.5 … c+0.5).
    return np.rint(points * _SCALE).astype(np.int32)


def draw_frame(background: np.ndarray, xy: np.ndarray, heading: np.ndarray, *,
               circle_xy: np.ndarray | None = None) -> np.ndarray:
    """Draw one frame: identical anti-aliased arrows, optionally one red circle.

    Parameters
    ----------
    background : (H, W, 3) uint8 RGB image; not modified.
    xy : (N, 2) pixel positions of the visible arrows.
    heading : (N,) headings in radians (image coordinates).
    circle_xy : optional (2,) pixel centre of the red circle.

    Returns
    -------
    (H, W, 3) uint8 RGB frame.
    """
    frame = np.array(background, dtype=np.uint8, copy=True, order="C")
    if len(xy):
        polys = _fixed(arrow_polygons(xy, heading))
        cv2.fillPoly(frame, list(polys), ARROW_RGB, lineType=cv2.LINE_AA, shift=SHIFT)
    if circle_xy is not None and np.all(np.isfinite(circle_xy)):
        centre = tuple(int(v) for v in _fixed(np.asarray(circle_xy, dtype=float)))
        cv2.circle(frame, centre, int(round(CIRCLE_RADIUS_PX * _SCALE)), CIRCLE_RGB,
                   thickness=CIRCLE_THICKNESS_PX, lineType=cv2.LINE_AA, shift=SHIFT)
    return frame


def grey_background(width: int, height: int) -> np.ndarray:
    """The plain grey test background, (H, W, 3) uint8."""
    return np.full((height, width, 3), BACKGROUND_RGB, dtype=np.uint8)


def faded(image: np.ndarray, *, keep: float) -> np.ndarray:
    """Blend an RGB image towards the grey background, keeping ``keep`` of its contrast."""
    grey = np.asarray(BACKGROUND_RGB, dtype=float)
    out = grey + keep * (np.asarray(image, dtype=float) - grey)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def blue_mask(frame: np.ndarray, *, margin: int = 60) -> np.ndarray:
    """Pixels that are clearly arrow-blue (blue exceeds red and green by ``margin``)."""
    f = frame.astype(np.int16)
    return (f[..., 2] - np.maximum(f[..., 0], f[..., 1])) > margin


def red_mask(frame: np.ndarray, *, margin: int = 80) -> np.ndarray:
    """Pixels that are clearly circle-red (red exceeds green and blue by ``margin``)."""
    f = frame.astype(np.int16)
    return (f[..., 0] - np.maximum(f[..., 1], f[..., 2])) > margin
