"""Gradient and jet velocity against the aortic opening area: the members as dots, the
population's median and 5-95% band (per area of a sweep, running over the members of a graded
cohort) and the guideline thresholds."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from popsim.analysis.summaries import WEIGHT, as_text
from popsim.patient.echo import THRESHOLDS
from popsim.plots.style import (
    KNOWN_ORDER, THRESHOLD_COLOR, _caption, _areas_repeat, ok_members, population_caption,
)

AREA_LABEL = "aortic opening area A_base Ar_max [cm²]"
# Colours of the member classes (color_by): not C0 (the band) nor C1 (the Doppler median).
CLASS_COLORS = ("C3", "C2", "C4", "C5", "C6", "C8", "C9", "C7")
# Running band of a continuous cohort: members per window, and vertices per drawn line.
MIN_WINDOW, MAX_WINDOW, MAX_POINTS = 10, 400, 300


def _sweep_band(ok: pd.DataFrame, column: str):
    """Median and 5-95% of ``column`` per distinct opening area of a sweep."""
    part = ok[np.isfinite(ok[column])]
    grouped = part[column].groupby(part.area_cm2.round(6))
    return (grouped.median().index.to_numpy(dtype=float), grouped.median().to_numpy(),
            grouped.quantile(0.05).to_numpy(), grouped.quantile(0.95).to_numpy())


def _runs_without_gaps(areas: np.ndarray) -> list[slice]:
    """Runs of sorted areas with no gap in them. A gap is a step wider than 5% of the area
    range and ten times the median step: there are no members there to take a median of."""
    steps = np.diff(areas)
    if steps.size == 0:
        return [slice(0, areas.size)]
    limit = max(0.05 * (areas[-1] - areas[0]), 10 * np.median(steps))
    bounds = [0, *(np.flatnonzero(steps > limit) + 1), areas.size]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def _running(areas: np.ndarray, values: np.ndarray, window: int):
    """Running median area, median and 5-95% of values in windows of ``window`` members
    (fewer at the ends), smoothed by a running mean over half a window (a quantile steps as
    members enter and leave), thinned to at most MAX_POINTS vertices."""
    def roll(series, size):
        return pd.Series(series).rolling(size, center=True, min_periods=size // 2 + 1)

    def smooth(series):
        return roll(series, max(1, window // 2)).mean().to_numpy()

    area, y = roll(areas, window), roll(values, window)
    columns = [smooth(area.median()), smooth(y.median()), smooth(y.quantile(0.05)),
               smooth(y.quantile(0.95))]
    keep = np.unique(np.r_[np.arange(0, areas.size, max(1, areas.size // MAX_POINTS)),
                           areas.size - 1])
    return [column[keep] for column in columns]


def _continuous_band(ok: pd.DataFrame, column: str):
    """Median and 5-95% of ``column`` over members sorted by area, in equal-count running
    windows; NaN between runs separated by a gap, so no line or band crosses where no members
    are (binning by area drew a false hump there)."""
    part = ok[np.isfinite(ok[column]) & np.isfinite(ok.area_cm2)].sort_values("area_cm2")
    areas, values = part.area_cm2.to_numpy(float), part[column].to_numpy(float)
    window = int(np.clip(areas.size // 10, MIN_WINDOW, MAX_WINDOW))
    # A run with too few members for a 5-95% gets none: its dots show it.
    runs = [_running(areas[run], values[run], min(window, run.stop - run.start))
            for run in _runs_without_gaps(areas) if run.stop - run.start >= MIN_WINDOW]
    if not runs:
        return [np.array([])] * 4
    gap = [np.array([np.nan])] * 4  # breaks the line and the band
    pieces = [piece for run in runs for piece in (run, gap)][:-1]
    return [np.concatenate([piece[i] for piece in pieces]) for i in range(4)]


def _members(ax, ok: pd.DataFrame, column: str, color_by: str | None) -> None:
    """The members as dots: grey, or one colour per value of color_by (grey where empty); a
    calibrated table's dots sized by their weights."""
    def size(part, base):
        return base * part[WEIGHT].to_numpy(float) if WEIGHT in part else base

    if color_by is None:
        ax.scatter(ok.area_cm2, ok[column], s=size(ok, 4), alpha=0.25, color="0.5",
                   label="members", gid="members")
        return
    labels = as_text(ok[color_by]).replace({"nan": "", "<NA>": ""})
    values = [v for v in KNOWN_ORDER if v in set(labels)] + sorted(
        set(labels) - set(KNOWN_ORDER) - {""})
    rest = ok[labels == ""]
    if not rest.empty:
        ax.scatter(rest.area_cm2, rest[column], s=size(rest, 4), alpha=0.25, color="0.6",
                   label="no class", gid="members")
    for i, value in enumerate(values):
        part = ok[labels == value]
        ax.scatter(part.area_cm2, part[column], s=size(part, 6), alpha=0.6, gid="members",
                   label=value, color=CLASS_COLORS[i % len(CLASS_COLORS)])


def _thresholds(ax, measure: str) -> None:
    """Guideline thresholds: the measure's (dashed, named at the right) and the area's
    (dotted)."""
    moderate, severe, _ = THRESHOLDS[measure]
    for value, name in ((moderate, "moderate"), (severe, "severe")):
        ax.axhline(value, color=THRESHOLD_COLOR, ls="--", lw=0.8, gid="threshold")
        ax.text(0.99, value, f"{name} ", transform=ax.get_yaxis_transform(),
                color=THRESHOLD_COLOR, va="bottom", ha="right", fontsize=7)
    a_moderate, a_severe, _ = THRESHOLDS["area"]
    for value in (a_moderate, a_severe):
        ax.axvline(value, color=THRESHOLD_COLOR, ls=":", lw=0.8, gid="area threshold")


def gradient_vs_area(frame: pd.DataFrame, title: str = "",
                     color_by: str | None = None) -> Figure:
    """Catheter mean gradient (with the Doppler mean gradient's median beside it) and Doppler
    peak jet velocity against the aortic opening area: the members as dots (coloured by the
    values of ``color_by``, e.g. flow_gradient_class), the median and 5-95% of members, and the
    guideline thresholds. A sweep gets them per distinct area; a graded cohort (an area per
    member) as running values over members sorted by area, only where there are members."""
    ok = ok_members(frame)
    band = _sweep_band if _areas_repeat(frame) else _continuous_band
    marker = "o" if band is _sweep_band else None
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    axes = fig.subplots(1, 2)
    panels = (("ao_mean_gradient_mmhg", "catheter mean gradient [mmHg]", "mean_gradient"),
              ("ao_peak_velocity_m_s", "Doppler peak jet velocity [m/s]", "peak_velocity"))
    for ax, (column, label, measure) in zip(axes, panels):
        _members(ax, ok, column, color_by)
        x, median, low, high = band(ok, column)
        ax.fill_between(x, low, high, alpha=0.3, color="C0", lw=0, label="5-95% of members",
                        gid="band")
        ax.plot(x, median, color="C0", lw=2, marker=marker, ms=3, label="median", gid="median")
        _thresholds(ax, measure)
        ax.set_xlabel(AREA_LABEL)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if "doppler_mean_gradient_mmhg" in ok:
        x, median, _, _ = band(ok, "doppler_mean_gradient_mmhg")
        axes[0].plot(x, median, color="C1", lw=1.5, ls="--", marker=marker, ms=3,
                     label="Doppler mean gradient, median", gid="doppler median")
    axes[0].legend(loc="upper right", fontsize=7, markerscale=2)
    fig.suptitle(title or "Gradient and jet velocity against valve area (dashed: guideline "
                 "thresholds; dotted: area thresholds 1.0, 1.5 cm²)", fontsize=10)
    _caption(fig, population_caption(frame))
    return fig
