"""The colours and sizes of the Rerun scene, shared by its modules (numpy only).

Agent i is drawn in ``PALETTE[i]`` everywhere (arm, path, demonstrations, plot series: left
blue, right orange for a pair), link l in ``PALETTE[l + 3]``. Sizes in the 3-D scene are
fractions of the scene's bounding-box diagonal D [position unit], so that they scale with the
scene instead of being UI points that vanish when zoomed out.
"""

from __future__ import annotations

import numpy as np

#: The one timeline of the stream: a duration, seconds since the first sample.
TIMELINE = "time"
#: matplotlib's tab10, the colours of the report's figures.
PALETTE = np.array(
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
     [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]],
    dtype=np.uint8,
)  # fmt: skip
FILTERED_GREY = np.array([150, 150, 150], dtype=np.uint8)
#: Radii as fractions of D: with D ~ 2 m for two arms 1.5 m apart, the path is 6 mm thick, the
#: moving tool marker 2 cm, the held object's bar 1.2 cm, a tool frame's axes 4 mm; a
#: closed-loop replay's measured path half as thick as the commanded one (3 mm), its marker
#: 1.2 cm, a new goal 1.6 cm.
RADIUS_FRACTION = {
    "path": 0.003,
    "measured_path": 0.0015,
    "measured_marker": 0.006,
    "goal": 0.008,
    "demo": 0.0012,
    "train": 0.0025,
    "filtered": 0.0015,
    "marker": 0.01,
    "object": 0.006,
    "axis": 0.002,
}


def agent_color(i: int) -> np.ndarray:
    """(3,) uint8 colour of agent i."""
    return PALETTE[i % len(PALETTE)]


def link_color(link: int) -> np.ndarray:
    """(3,) uint8 colour of link ``link`` (after the first three agent colours)."""
    return PALETTE[(link + 3) % len(PALETTE)]


def pale(color: np.ndarray, amount: float = 0.5) -> np.ndarray:
    """``color`` mixed with white by ``amount`` in [0, 1]."""
    return ((1.0 - amount) * np.asarray(color, dtype=np.float64) + amount * 255.0).astype(np.uint8)


def muted(color: np.ndarray, amount: float = 0.5) -> np.ndarray:
    """``color`` mixed with mid grey (128) by ``amount`` in [0, 1]: a measured path beside
    the agent's commanded one (``pale``, mixed with white, is its demonstrations')."""
    return ((1.0 - amount) * np.asarray(color, dtype=np.float64) + amount * 128.0).astype(np.uint8)


def error_colors(error: np.ndarray, red_at: float) -> np.ndarray:
    """(K, 3) uint8 colours of errors (K,): green at 0, red from ``red_at`` on, grey for NaN."""
    s = np.clip(np.abs(error) / red_at, 0.0, 1.0)
    rgb = np.stack([255.0 * s, 200.0 * (1.0 - s), np.zeros_like(s)], axis=1)
    rgb[~np.isfinite(error)] = FILTERED_GREY
    return rgb.astype(np.uint8)
