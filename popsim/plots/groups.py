"""Distributions per group of members: box plots (quartiles, 5-95% whiskers, weighted for a
calibrated table) of catheter mean gradient, Doppler peak velocity, stroke volume and cardiac
output, each box's n under it, grades in their ordered colours with their area bands, and the
guideline thresholds of gradient and velocity."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from popsim.analysis.statistics import member_weights, weighted_quantiles
from popsim.analysis.summaries import WEIGHT, as_text, grouping
from popsim.errors import InputError
from popsim.cohorts.grades import GRADES
from popsim.patient.echo import THRESHOLDS
from popsim.plots.style import (
    GRADE_COLORS, KNOWN_ORDER, OUTPUT_LABELS, THRESHOLD_COLOR, _caption, ok_members,
    population_caption,
)

DISTRIBUTION_COLUMNS = ("ao_mean_gradient_mmhg", "ao_peak_velocity_m_s", "stroke_volume_ml",
                        "cardiac_output_l_min")
# the guideline thresholds drawn on a panel: its column's measure (popsim.patient.echo)
PANEL_THRESHOLDS = {"ao_mean_gradient_mmhg": "mean_gradient",
                    "ao_peak_velocity_m_s": "peak_velocity"}
BOX_COLOR = "#9ecae1"   # a group that is no grade
MAX_COUNTED_TICKS = 8   # with more boxes than this, n goes to the title (it would not fit)


def _ordered(values) -> list:
    """Group values in their meaning's order: grades clinically, numbers ascending, the rest
    alphabetically."""
    present = set(values)
    known = [v for v in KNOWN_ORDER if v in present]
    return known + sorted(present - set(known))


def _group_keys(ok: pd.DataFrame, by: str) -> pd.Series:
    """One group key per member: the area (rounded off float noise), else the value as text."""
    if by == "area_cm2":
        if "area_cm2" in ok:
            return ok.area_cm2.round(6)
        return ok.grade.astype(str).str.split().str[1].astype(float)  # 'area A' labels
    return as_text(ok[by])  # a categorical's NaN (no class) empty, as in a text column


def _group_axis(by: str) -> str:
    return OUTPUT_LABELS["area_cm2"] if by == "area_cm2" else by.replace("_", " ")


def _grade_text(value) -> str:
    """A grade with its area band ('severe\n0.6-1.0 cm²'); other values as they are."""
    band = GRADES.get(value) if isinstance(value, str) else None
    if isinstance(value, str) and value in GRADES:
        return f"{value}\n{band[0]:g}-{band[1]:g} cm²" if band else f"{value}\nno stenosis"
    return f"{value:.3g}" if isinstance(value, (float, np.floating)) else str(value)


def _tick_labels(order: list, counts: list[int]) -> tuple[list[str], int]:
    """Short labels (areas with 3 significant digits, grades with their area bands) with each
    box's n, every one while they fit (24), else every k-th; and the rotation (none for
    numbers, which stay short)."""
    labels = [_grade_text(v) + (f"\nn={n}" if len(order) <= MAX_COUNTED_TICKS else "")
              for v, n in zip(order, counts)]
    step = math.ceil(len(labels) / 24)
    labels = [text if i % step == 0 else "" for i, text in enumerate(labels)]
    numeric = all(isinstance(v, (float, np.floating)) for v in order)
    longest = max(len(line) for text in labels for line in text.split("\n"))
    rotation = 0 if numeric or (len(order) <= 6 and longest <= 14) else 30
    return labels, rotation


def _box_colors(order: list) -> list:
    return [GRADE_COLORS.get(v, BOX_COLOR) if isinstance(v, str) else BOX_COLOR for v in order]


def _panel_thresholds(ax, column: str) -> None:
    if column not in PANEL_THRESHOLDS:
        return
    moderate, severe, _ = THRESHOLDS[PANEL_THRESHOLDS[column]]
    for value, name in ((moderate, "moderate"), (severe, "severe")):
        ax.axhline(value, color=THRESHOLD_COLOR, ls="--", lw=0.8, gid="threshold")
        ax.text(1.0, value, f" {name}", transform=ax.get_yaxis_transform(),
                color=THRESHOLD_COLOR, va="center", ha="left", fontsize=7)


def distributions(frame: pd.DataFrame, by: str | None = None) -> Figure:
    """Box plots (box: quartiles, whiskers: 5-95%) of mean gradient, Doppler peak velocity,
    stroke volume and cardiac output per group of members: ``by`` a column; None means
    per grade for a graded cohort, per opening area for a sweep."""
    ok = ok_members(frame)
    if by is None:
        by = grouping(frame) if "grade" in frame else "area_cm2"
    if by not in frame and not (by == "area_cm2" and grouping(frame) == "area_cm2"):
        raise InputError("by", "a column of the results table", by)
    keys = _group_keys(ok, by)
    order = _ordered(keys)
    labels, rotation = _tick_labels(order, [int((keys == g).sum()) for g in order])
    colors = _box_colors(order)
    fig = Figure(figsize=(10, 7), layout="constrained")
    for ax, column in zip(fig.subplots(2, 2).flat, DISTRIBUTION_COLUMNS):
        boxes = ax.bxp([box_statistics(ok.loc[keys == g], column) for g in order],
                       showfliers=False, patch_artist=True,
                       medianprops={"color": "0.1"})
        for patch, color in zip(boxes["boxes"], colors):
            patch.set_facecolor(color)
            patch.set_gid("box")
        _panel_thresholds(ax, column)
        ax.set_xticks(range(1, len(order) + 1), labels, rotation=rotation,
                      ha="right" if rotation == 30 else "center", fontsize=8)
        ax.set_xlabel(_group_axis(by))
        ax.set_ylabel(OUTPUT_LABELS[column])
        ax.grid(alpha=0.3, axis="y")
    counts = sorted({int((keys == g).sum()) for g in order})
    each = "" if len(order) <= MAX_COUNTED_TICKS else (
        f", n={counts[0]} each" if len(counts) == 1 else f", n={counts[0]}-{counts[-1]} each")
    fig.suptitle(f"Distributions by {_group_axis(by)} (box: quartiles, whiskers: 5-95% of "
                 f"members{each})", fontsize=10)
    _caption(fig, population_caption(frame))
    return fig


def box_statistics(members: pd.DataFrame, column: str) -> dict:
    """A box of ``column``: quartiles, median and 5-95% whiskers, weighted by a calibrated
    table's weight column."""
    values = members[column].to_numpy(float)
    weights = member_weights(members[WEIGHT]) if WEIGHT in members else np.ones(values.size)
    finite = np.isfinite(values)
    if not finite.any():
        return {"med": np.nan, "q1": np.nan, "q3": np.nan, "whislo": np.nan, "whishi": np.nan}
    q = weighted_quantiles(values[finite], weights[finite], [0.05, 0.25, 0.5, 0.75, 0.95])
    return {"whislo": q[0], "q1": q[1], "med": q[2], "q3": q[3], "whishi": q[4]}
