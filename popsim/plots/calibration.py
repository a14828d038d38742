"""Figures of a calibration: the cohort's, the weighted and the target distributions of each
observable (population_fit), and a corner plot of posterior samples (corner)."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

import popsim.plots.style  # noqa: F401  (the non-interactive backend, before any figure)


def population_fit(observables: list[dict], weights: np.ndarray, title: str) -> Figure:
    """One panel per observable of a calibration: the cohort's histogram, the weighted one and
    the target's normal density. observables: dicts of name, unit, values, mean, sd."""
    columns = min(4, len(observables))
    rows = math.ceil(len(observables) / columns)
    fig = Figure(figsize=(3.2 * columns, 2.6 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, columns)).ravel()
    for ax, o in zip(axes, observables):
        x = o["values"]
        low, high = np.percentile(x, [0.5, 99.5])
        low, high = min(low, o["mean"] - 3 * o["sd"]), max(high, o["mean"] + 3 * o["sd"])
        bins = np.linspace(low, high, 40)
        ax.hist(x, bins=bins, density=True, color="0.75", label="cohort")
        ax.hist(x, bins=bins, weights=weights, density=True, histtype="step", lw=1.5,
                color="C0", label="weighted")
        grid = np.linspace(low, high, 200)
        ax.plot(grid, np.exp(-0.5 * ((grid - o["mean"]) / o["sd"]) ** 2) /
                (o["sd"] * math.sqrt(2 * math.pi)), color="C3", lw=1.2, label="target")
        ax.set_xlabel(f"{o['name']} [{o['unit']}]", fontsize=8)
        ax.set_yticks([])
    for ax in axes[len(observables):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    return fig


def corner(samples: np.ndarray, names: list[str], identified: list[bool]) -> Figure:
    """A corner plot of posterior samples [sample, parameter]: histograms on the diagonal,
    pairs below it; the names of parameters the data do not identify in grey."""
    k = len(names)
    fig = Figure(figsize=(1.6 * k, 1.6 * k), layout="constrained")
    axes = fig.subplots(k, k, squeeze=False)
    for i in range(k):
        for j in range(k):
            ax = axes[i, j]
            if j > i:
                ax.set_visible(False)
                continue
            if i == j:
                ax.hist(samples[:, i], bins=30, color="C0" if identified[i] else "0.6")
                ax.set_yticks([])
            else:
                ax.plot(samples[:, j], samples[:, i], ",", alpha=0.3, color="C0")
            ax.tick_params(labelsize=5)
            if i == k - 1:
                ax.set_xlabel(names[j], fontsize=6, color="k" if identified[j] else "0.5")
            else:
                ax.set_xticklabels([])
            if j == 0 and i > 0:
                ax.set_ylabel(names[i], fontsize=6, color="k" if identified[i] else "0.5")
            elif j > 0:
                ax.set_yticklabels([])
    fig.suptitle("Posterior (grey: not identified by the data)", fontsize=9)
    return fig
