"""Gradient and jet velocity against the aortic opening area: the members as dots (coloured by
a column: ordered grade colours, one colour per class, or a colour bar for a continuous one),
the population's median, interquartile and 5-95% bands (per area of a sweep, running over the
members of a graded cohort) and the guideline thresholds."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from popsim.analysis.summaries import WEIGHT, as_text
from popsim.patient.echo import THRESHOLDS
from popsim.errors import InputError
from popsim.plots.style import (
    GRADE_COLORS, KNOWN_ORDER, MAX_CATEGORIES, OUTPUT_LABELS, THRESHOLD_COLOR, _areas_repeat,
    _caption, ok_members, population_caption,
)

AREA_LABEL = OUTPUT_LABELS["area_cm2"]
NO_CLASS = "no class (not severe by area)"
# A graded cohort's x axis frames the stenotic range (the healthy valves' areas reach 7 cm²)
STENOTIC_XLIM = (0.0, 2.5)
# Colours of the member classes (color_by): not C0 (the band) nor C1 (the Doppler median).
CLASS_COLORS = ("C3", "C2", "C4", "C5", "C6", "C8", "C9", "C7")
# Running band of a continuous cohort: members per window, and vertices per drawn line.
MIN_WINDOW, MAX_WINDOW, MAX_POINTS = 10, 400, 300


QUANTILES = (0.05, 0.95, 0.25, 0.75)  # the outer band, then the interquartile one


def _sweep_band(ok: pd.DataFrame, column: str):
    """Median, 5-95% and interquartile range of ``column`` per distinct area of a sweep."""
    part = ok[np.isfinite(ok[column])]
    grouped = part[column].groupby(part.area_cm2.round(6))
    return (grouped.median().index.to_numpy(dtype=float), grouped.median().to_numpy(),
            *(grouped.quantile(q).to_numpy() for q in QUANTILES))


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
    columns = [smooth(area.median()), smooth(y.median()),
               *(smooth(y.quantile(q)) for q in QUANTILES)]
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
    width = 2 + len(QUANTILES)
    if not runs:
        return [np.array([])] * width
    gap = [np.array([np.nan])] * width  # breaks the line and the band
    pieces = [piece for run in runs for piece in (run, gap)][:-1]
    return [np.concatenate([piece[i] for piece in pieces]) for i in range(width)]


def _size(part: pd.DataFrame, base: float):
    """A dot's size: ``base``, times its weight in a calibrated table."""
    return base * part[WEIGHT].to_numpy(float) if WEIGHT in part else base


def is_continuous(values: pd.Series) -> bool:
    """A numeric column of more values than MAX_CATEGORIES: a colour bar, not a legend."""
    return (pd.api.types.is_numeric_dtype(values.dtype)
            and not isinstance(values.dtype, pd.CategoricalDtype)
            and values.nunique() > MAX_CATEGORIES)


def _continuous_members(ax, ok: pd.DataFrame, column: str, color_by: str):
    """The members coloured by a continuous column (viridis); returns the scatter, for the
    colour bar."""
    return ax.scatter(ok.area_cm2, ok[column], s=_size(ok, 5), c=ok[color_by].to_numpy(float),
                      cmap="viridis", alpha=0.6, gid="members")


def _members(ax, ok: pd.DataFrame, column: str, color_by: str | None):
    """The members as dots: grey, or one colour per value of color_by (grades in their
    sequential palette, others in turn; grey where a member has none), or a colour scale for a
    continuous column (returned for its colour bar); a calibrated table's dots sized by their
    weights."""
    size = _size
    if color_by is None:
        ax.scatter(ok.area_cm2, ok[column], s=size(ok, 4), alpha=0.25, color="0.5",
                   label="members", gid="members")
        return None
    if is_continuous(ok[color_by]):
        return _continuous_members(ax, ok, column, color_by)
    labels = as_text(ok[color_by]).replace({"nan": "", "<NA>": ""})
    values = [v for v in KNOWN_ORDER if v in set(labels)] + sorted(
        set(labels) - set(KNOWN_ORDER) - {""})
    if len(values) > MAX_CATEGORIES:
        raise InputError("color_by", f"a column of at most {MAX_CATEGORIES} values, or a "
                         f"numeric one (drawn as a colour bar)", f"{color_by}: {len(values)} "
                         "values")
    rest = ok[labels == ""]
    if not rest.empty:
        ax.scatter(rest.area_cm2, rest[column], s=size(rest, 4), alpha=0.25, color="0.6",
                   label=NO_CLASS, gid="members")
    for i, value in enumerate(values):
        part = ok[labels == value]
        color = GRADE_COLORS.get(value, CLASS_COLORS[i % len(CLASS_COLORS)])
        ax.scatter(part.area_cm2, part[column], s=size(part, 6), alpha=0.6, gid="members",
                   label=value, color=color)
    return None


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


def default_xlim(frame: pd.DataFrame, repeat: bool) -> tuple[float, float] | None:
    """The stenotic range where a graded cohort has members beyond it; a sweep's own areas."""
    if repeat or not (frame["area_cm2"] > STENOTIC_XLIM[1]).any():
        return None
    return STENOTIC_XLIM


def gradient_vs_area(frame: pd.DataFrame, title: str = "",
                     color_by: str | None = None,
                     xlim: tuple[float, float] | None = None) -> Figure:
    """Catheter mean gradient (with the Doppler mean gradient's median beside it) and Doppler
    peak jet velocity against the aortic opening area: the members as dots (coloured by the
    values of ``color_by``, e.g. flow_gradient_class), the median and 5-95% of members, and the
    guideline thresholds. A sweep gets them per distinct area; a graded cohort (an area per
    member) as running values over members sorted by area, only where there are members.
    ``xlim`` (low, high) [cm²]: the x axis; by default a graded cohort's stenotic range
    (STENOTIC_XLIM, the members beyond it counted in the caption), a sweep's areas."""
    ok = ok_members(frame)
    repeat = _areas_repeat(frame)
    band = _sweep_band if repeat else _continuous_band
    if xlim is not None and not (len(xlim) == 2 and 0 <= xlim[0] < xlim[1]):
        raise InputError("xlim", "(low, high) areas in cm2 with 0 <= low < high", xlim)
    xlim = default_xlim(ok, repeat) if xlim is None else tuple(xlim)
    marker = "o" if band is _sweep_band else None
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    axes = fig.subplots(1, 2)
    panels = (("ao_mean_gradient_mmhg", "catheter mean gradient [mmHg]", "mean_gradient"),
              ("ao_peak_velocity_m_s", "Doppler peak jet velocity [m/s]", "peak_velocity"))
    scales = []
    for ax, (column, label, measure) in zip(axes, panels):
        scales.append(_members(ax, ok, column, color_by))
        x, median, low, high, q25, q75 = band(ok, column)
        ax.fill_between(x, low, high, alpha=0.2, color="C0", lw=0, label="5-95% of members",
                        gid="band")
        ax.fill_between(x, q25, q75, alpha=0.35, color="C0", lw=0, label="interquartile range",
                        gid="iqr band")
        ax.plot(x, median, color="C0", lw=2, marker=marker, ms=3, label="median", gid="median")
        _thresholds(ax, measure)
        ax.set_xlabel(AREA_LABEL)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if xlim is not None:
            ax.set_xlim(*xlim)
    if "doppler_mean_gradient_mmhg" in ok:
        x, median, *_ = band(ok, "doppler_mean_gradient_mmhg")
        axes[0].plot(x, median, color="C1", lw=1.5, ls="--", marker=marker, ms=3,
                     label="Doppler mean gradient, median", gid="doppler median")
    for ax in axes:
        ax.legend(loc="upper right", fontsize=7, markerscale=2)
    if scales[-1] is not None:
        bar = fig.colorbar(scales[-1], ax=list(axes), shrink=0.9, pad=0.01)
        bar.set_label(OUTPUT_LABELS.get(color_by, color_by.replace("_", " ")))
        bar.ax.set_gid("colorbar")
    fig.suptitle(title or "Gradient and jet velocity against valve area (dashed: guideline "
                 "thresholds; dotted: area thresholds 1.0, 1.5 cm²)", fontsize=10)
    caption = population_caption(frame)
    if xlim is not None:
        outside = int(((ok.area_cm2 < xlim[0]) | (ok.area_cm2 > xlim[1])).sum())
        if outside:
            caption += f"; {outside} members outside {xlim[0]:g}-{xlim[1]:g} cm² not shown"
    _caption(fig, caption)
    return fig
