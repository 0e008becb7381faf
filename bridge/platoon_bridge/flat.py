"""The common path's arithmetic over every member at once (:class:`~.scene.Scene` for one run,
:class:`~.batch.Batch` for every copy of a batch): elementwise in IEEE doubles, as the
per-member Python was, so the same bits, with no Python work per member."""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence

import numpy as np


def all_nonnegative(values: Sequence[float]) -> bool:
    """Every value a number >= 0 (NaN is not)."""
    return bool((np.asarray(values, dtype=float) >= 0.0).all())


def route_positions(distances: array, offsets: np.ndarray) -> array:
    """``distances`` (SUMO's odometers, an ``array("d")``) plus the start offsets, in place:
    the route positions."""
    p = np.frombuffer(distances)
    p += offsets
    return distances


def gaps_ahead(position: array, lengths: np.ndarray, n: int) -> array:
    """The bumper-to-bumper gap of each member to the one ahead, ``(position[i-1] -
    position[i]) - lengths[i-1]``, over consecutive platoons of ``n`` members each: NaN for
    every platoon's leader."""
    p = np.frombuffer(position)
    g = np.empty(len(p))
    g[1:] = p[:-1] - p[1:]
    g[1:] -= lengths[: len(p) - 1]
    g[::n] = math.nan
    out = array("d")
    out.frombytes(g.tobytes())
    return out
