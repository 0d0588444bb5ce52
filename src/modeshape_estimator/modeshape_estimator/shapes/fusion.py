"""
Fusion of passages: the signed shapes of one mode from several passages, averaged.

Passages at different speeds put different roughness wavelengths into a pass band, so
their errors differ; :func:`fuse_shapes` averages the shapes on the common chainage grid
after aligning their signs and scales, and reports the spread as an uncertainty band.
Measured (ISO class A, 2 m/s, one sensor, passages at 2, 2.5, 3 m/s): fusing only firms
up mode 3 (worst of 10 roads 0.9978 -> 0.9999); the road's bands of modes 1-2 stay.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..envelope import normalise_shape
from ..errors import ConfigError

__all__ = ['FusedShape', 'fuse_shapes']


class FusedShape(NamedTuple):
    """Chainage-domain average of several passages' shapes with its spread."""

    mean: np.ndarray        # (P,) max |value| = 1
    std: np.ndarray         # (P,) spread of the passages about the mean (same scale)
    stderr: np.ndarray      # (P,) std / sqrt(n): uncertainty of the mean
    n: int


def fuse_shapes(shapes: Sequence[ArrayLike], weights: Optional[ArrayLike] = None) -> FusedShape:
    """
    Fuse signed shapes of one mode from several passages (same positions).

    Each shape is scaled to ``max |value| = 1``, its sign aligned with the first, then a
    (weighted) mean is taken and rescaled; ``std`` is the spread of the aligned shapes
    about it, ``stderr`` the uncertainty band of the mean.
    """
    s = np.array([normalise_shape(np.asarray(v, dtype=np.float64))[0] for v in shapes])
    if s.ndim != 2 or s.shape[0] < 1:
        msg = f'fuse_shapes needs a non-empty list of equal-length shapes, got {s.shape}'
        raise ConfigError(msg)
    for i in range(1, s.shape[0]):
        if s[i] @ s[0] < 0:
            s[i] = -s[i]
    w = np.ones(s.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    mean = (w[:, None] * s).sum(0) / w.sum()
    peak = float(np.max(np.abs(mean))) or 1.0
    mean = mean / peak
    s = s / peak
    std = s.std(axis=0, ddof=1) if s.shape[0] > 1 else np.zeros(s.shape[1])
    return FusedShape(mean, std, std / math.sqrt(s.shape[0]), int(s.shape[0]))
