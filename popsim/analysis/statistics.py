"""Weighted statistics of a cohort's members (a calibrated cohort's ``weight`` column)."""

from __future__ import annotations

import numpy as np

from popsim.errors import InputError


def member_weights(weights, field: str = "weight") -> np.ndarray:
    """A calibrated table's weights, refused in one line unless every one is finite and at
    least 0 (a negative, NaN or infinite weight gives no meaningful statistic)."""
    weights = np.asarray(weights, dtype=float)
    bad = ~np.isfinite(weights) | (weights < 0)
    if bad.any():
        raise InputError(field, "finite and at least 0 for every member", float(weights[bad][0]))
    return weights


def weighted_mean_sd(x: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Mean and standard deviation of x under weights w (any positive scale)."""
    w = np.asarray(w, dtype=float)
    mean = float(np.sum(w * x) / np.sum(w))
    return mean, float(np.sqrt(np.sum(w * (x - mean) ** 2) / np.sum(w)))


def weighted_quantiles(x: np.ndarray, w: np.ndarray, q) -> np.ndarray:
    """Quantiles q (in [0, 1]) of x under weights w: member i of the sorted values sits at
    (C_i - w_i) / (C_n - w_n), C the cumulative weight, and the quantile is interpolated
    between them; members of weight 0 take no part. Equal weights give numpy's default
    ('linear') quantiles. NaN where no member has weight (a group the calibration left out)."""
    x, w = np.asarray(x, dtype=float), np.asarray(w, dtype=float)
    keep = w > 0
    x, w = x[keep], w[keep]
    if x.size == 0:
        return np.full(np.shape(q), np.nan)
    order = np.argsort(x, kind="stable")
    x, w = x[order], w[order]
    cumulative = np.cumsum(w)
    if x.size == 1:
        return np.full(np.shape(q), x[0])
    position = (cumulative - w) / (cumulative[-1] - w[-1])
    return np.interp(q, position, x)
