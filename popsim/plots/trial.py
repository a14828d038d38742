"""Figures of a valve-replacement trial (popsim implant): the gradient each member is left
with against its annulus or body size, coloured by mismatch, one panel per prosthesis; and
each member before and after, paired."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from popsim.errors import InputError
from popsim.io.columns import is_trial_table
from popsim.model.clinical import HIGH_RESIDUAL_GRADIENT_MMHG, PPM_LEVELS
from popsim.plots.style import THRESHOLD_COLOR, _caption, population_caption

# mismatch colours: none, moderate, severe (a sequential warning order)
PPM_COLORS = dict(zip(PPM_LEVELS, ("#1a9850", "#fdae61", "#d73027")))
AGAINST = {"d_base_ao": "annulus diameter (CT) [mm]",
           "bsa_m2": "body surface area [m²]"}
PAIRED_PANELS = (("doppler_mean_gradient_mmhg", "Doppler mean\ngradient [mmHg]"),
                 ("lv_systolic_pressure_mmhg", "LV systolic\npressure [mmHg]"),
                 ("stroke_volume_index_ml_m2", "stroke volume\nindex [mL/m²]"))
MAX_PAIRED_LINES = 300  # members drawn as before-after lines per panel (all in the medians)


def _families(frame: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    if not is_trial_table(frame):
        raise InputError("results", "a trial table (popsim implant)")
    ok = frame[frame["status"].astype(str) == "ok"]
    if ok.empty:
        raise InputError("results", "a trial table with members of status ok")
    return [(str(name), rows) for name, rows in ok.groupby("prosthesis", observed=True,
                                                             sort=False)]


def residual_gradient(frame: pd.DataFrame, against: str = "d_base_ao") -> Figure:
    """Post-implant Doppler mean gradient against the annulus (or BSA), coloured by the
    measured mismatch, with each size's median and the 20 mmHg line, one panel per
    prosthesis."""
    if against not in AGAINST:
        raise InputError("by", "one of " + ", ".join(AGAINST), against)
    families = _families(frame)
    fig = Figure(figsize=(4.2 * len(families), 3.8))
    axes = fig.subplots(1, len(families), sharey=True, squeeze=False)[0]
    for ax, (name, rows) in zip(axes, families):
        for level in PPM_LEVELS:
            members = rows[rows["ppm"].astype(str) == level]
            ax.scatter(members[against], members["doppler_mean_gradient_mmhg"], s=6,
                       alpha=0.5, color=PPM_COLORS[level], linewidths=0,
                       label=f"PPM {level} ({len(members) / len(rows):.0%})")
        for size, members in rows.groupby("size_mm"):
            ax.plot(members[against].median(), members["doppler_mean_gradient_mmhg"].median(),
                    "D", color="k", ms=5)
            ax.annotate(f"{size:g}", (members[against].median(),
                                      members["doppler_mean_gradient_mmhg"].median()),
                        textcoords="offset points", xytext=(4, 4), fontsize=7)
        ax.axhline(HIGH_RESIDUAL_GRADIENT_MMHG, color=THRESHOLD_COLOR, lw=0.8, ls="--")
        ax.set_title(f"{name}: n={len(rows)}", fontsize=9)
        ax.set_xlabel(AGAINST[against])
        ax.legend(fontsize=7, loc="upper right", markerscale=2)
    axes[0].set_ylabel("post-implant Doppler mean gradient [mmHg]")
    _caption(fig, population_caption(frame) + "; diamonds: each size's median (label: size "
             f"in mm); dashed: {HIGH_RESIDUAL_GRADIENT_MMHG:g} mmHg")
    return fig


def before_after(frame: pd.DataFrame, seed: int = 0) -> Figure:
    """Each member's gradient, LV systolic pressure and SVi before and after the implant
    (a sample drawn as lines, the medians bold), one column per prosthesis."""
    families = _families(frame)
    fig = Figure(figsize=(3.2 * len(families), 2.6 * len(PAIRED_PANELS)),
                 layout="constrained")
    axes = fig.subplots(len(PAIRED_PANELS), len(families), squeeze=False, sharey="row")
    rng = np.random.default_rng(seed)
    for j, (name, rows) in enumerate(families):
        shown = rows if len(rows) <= MAX_PAIRED_LINES else rows.iloc[
            np.sort(rng.choice(len(rows), MAX_PAIRED_LINES, replace=False))]
        for i, (column, label) in enumerate(PAIRED_PANELS):
            ax = axes[i, j]
            before, after = shown[f"pre_{column}"], shown[column]
            ax.plot([0, 1], [before, after], color="0.6", lw=0.4, alpha=0.5)
            ax.plot([0, 1], [rows[f"pre_{column}"].median(), rows[column].median()],
                    color="k", lw=2, marker="o", label="median")
            ax.set_xticks([0, 1], ["before", "after"])
            ax.set_xlim(-0.2, 1.2)
            if j == 0:
                ax.set_ylabel(label)
            if i == 0:
                ax.set_title(f"{name}: n={len(rows)}", fontsize=9)
    _caption(fig, population_caption(frame) + f"; grey: up to {MAX_PAIRED_LINES} members "
             "per prosthesis; black: the median of all")
    return fig
