"""What a replay measurement runs with: a trained predictor table (pickled by a fit worker)
tiled to 3-D, and a ring of N agents under dynamic cooperation, with the paper's links or
gpdmp's defaults (``MODELS``)."""

from __future__ import annotations

import pickle
from dataclasses import replace
from pathlib import Path

import numpy as np

#: The two models a replay can run: the paper's (distance links, eq. (7); no hand-over; eq. (16)
#: as printed) and gpdmp's defaults (displacement links, velocity hand-over, certainty floor).
MODELS = ("paper", "gpdmp")

#: The per-dimension arrays of a predictor table (last axis: dimension).
_TABLE_ARRAYS = ("mean", "dmean", "std", "dstd", "tail_lo_mean", "tail_lo_std", "tail_hi_mean",
                 "tail_hi_std", "noise_std", "signal_std")  # fmt: skip


def tile_table(table, n: int):
    """A 1-D table (G, 1) repeated over n dimensions (each dimension the same forcing term)."""
    if table.n_dims == n:
        return table
    return replace(table, **{k: np.repeat(getattr(table, k), n, axis=-1) for k in _TABLE_ARRAYS})


def load_table(path: str | Path, n: int = 3):
    """The predictor table a fit worker pickled at path, tiled to n dimensions."""
    with open(path, "rb") as fh:
        return tile_table(pickle.load(fh), n)


def ring(N: int, d: float | np.ndarray, model: str = "paper"):
    """Dynamic cooperation of N agents on a ring (one link for N = 2), link distances d [unit]
    (one or one a link), kappa_max = 5 N; model: one of MODELS."""
    from gpdmp_cli.config import CERTAINTY_FLOOR, HANDOVER_RATE
    from gpdmp_cli.core.team.cooperation import Cooperation

    links = np.array([(i, (i + 1) % N) for i in range(N)] if N > 2 else [(0, 1)])
    dist = np.broadcast_to(np.asarray(d, dtype=float), (len(links),)).copy()
    extra = {}
    if model == "gpdmp":  # offsets of length d, in the xy-plane around the ring
        ang = 2 * np.pi * np.arange(len(links)) / len(links)
        offset = dist[:, None] * np.stack([np.cos(ang), np.sin(ang), 0 * ang], axis=1)
        extra = {
            "formation": ("displacement",) * len(links),
            "offset": offset,
            "handover_rate": HANDOVER_RATE,
            "certainty_floor": CERTAINTY_FLOOR,
        }
    return Cooperation(
        n_agents=N,
        links=links,
        distance=dist,
        weight=np.ones(len(links)),
        scheme="dynamic",
        kappa_max=5.0 * N,
        **extra,
    )
