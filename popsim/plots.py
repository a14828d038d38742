"""Figures (matplotlib, PNG or SVG by the file's suffix): gradient against area with the
population band, per-grade distributions, waveforms and pressure-volume loops, Sobol indices."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from popsim.cohorts.grades import GRADES  # noqa: E402
from popsim.echo import FLOW_GRADIENT_CLASSES, THRESHOLDS  # noqa: E402
from popsim.errors import InputError  # noqa: E402

FORMATS = (".png", ".svg")


def _check_out(out: Path) -> Path:
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise InputError("out", "a path ending in .png or .svg", str(out))
    return out


def ok_members(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows with status ok; an error naming the results where there are none to draw."""
    ok = frame[frame.status == "ok"]
    if ok.empty:
        raise InputError("RESULTS", "a results table with at least one member of status ok "
                         f"({len(frame)} rows, none ok)")
    return ok


def _save(fig, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return out


def _band(frame: pd.DataFrame, column: str, bins: int = 12):
    """Median and 5-95% of ``column`` against the opening area: per distinct area in a sweep,
    else per area bin."""
    ok = frame[(frame.status == "ok") & np.isfinite(frame[column])]
    areas = ok.area_cm2.round(6)
    if areas.nunique() <= 40:
        keys = areas
    else:
        edges = np.linspace(areas.min(), areas.max(), bins + 1)
        keys = pd.Series(0.5 * (edges[:-1] + edges[1:])[np.clip(
            np.digitize(areas, edges) - 1, 0, bins - 1)], index=ok.index)
    grouped = ok[column].groupby(keys)
    return (np.array(grouped.median().index), grouped.median().to_numpy(),
            grouped.quantile(0.05).to_numpy(), grouped.quantile(0.95).to_numpy())


def _members(ax, ok: pd.DataFrame, column: str, color_by: str | None) -> None:
    """The members as dots: grey, or one colour per value of color_by (grey where empty)."""
    if color_by is None:
        ax.scatter(ok.area_cm2, ok[column], s=4, alpha=0.25, color="0.5", label="members")
        return
    labels = ok[color_by].astype(str)
    values = [v for v in FLOW_GRADIENT_CLASSES if v in set(labels)] + sorted(
        set(labels) - set(FLOW_GRADIENT_CLASSES) - {""})
    rest = ok[labels == ""]
    ax.scatter(rest.area_cm2, rest[column], s=4, alpha=0.25, color="0.6", label="no class")
    for i, value in enumerate(values):
        part = ok[labels == value]
        ax.scatter(part.area_cm2, part[column], s=6, alpha=0.6, color=f"C{(i + 3) % 10}",
                   label=value)


def gradient_vs_area(frame: pd.DataFrame, out: Path, title: str = "",
                     color_by: str | None = None) -> Path:
    """Catheter mean gradient (with the Doppler mean gradient's median beside it) and Doppler
    peak jet velocity against opening area: members (coloured by the values of ``color_by``,
    e.g. flow_gradient_class), median and 5-95% band, guideline thresholds."""
    out = _check_out(out)
    ok = ok_members(frame)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    panels = (("ao_mean_gradient_mmhg", "catheter mean gradient [mmHg]", "mean_gradient"),
              ("ao_peak_velocity_m_s", "Doppler peak jet velocity [m/s]", "peak_velocity"))
    if "doppler_mean_gradient_mmhg" in ok:
        x, median, _, _ = _band(frame, "doppler_mean_gradient_mmhg")
        axes[0].plot(x, median, color="C1", lw=1.5, ls="--", label="Doppler mean gradient, median")
    for ax, (column, label, measure) in zip(axes, panels):
        _members(ax, ok, column, color_by)
        x, median, low, high = _band(frame, column)
        ax.fill_between(x, low, high, alpha=0.3, color="C0", label="5-95% of members")
        ax.plot(x, median, color="C0", lw=2, label="median")
        moderate, severe, _ = THRESHOLDS[measure]
        for value, name in ((moderate, "moderate"), (severe, "severe")):
            ax.axhline(value, color="C3", ls="--", lw=1)
            ax.text(x.max(), value, f" {name} ", color="C3",
                    va="bottom", ha="right", fontsize=8)
        a_moderate, a_severe, _ = THRESHOLDS["area"]
        for value in (a_moderate, a_severe):
            ax.axvline(value, color="C2", ls=":", lw=1)
        ax.set_xlabel("aortic opening area A_base Ar_max [cm²]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(title or "Gradient and jet velocity against valve area "
                 "(dashed: guideline thresholds; dotted: area thresholds 1.0, 1.5 cm²)",
                 fontsize=10)
    return _save(fig, out)


def distributions(frame: pd.DataFrame, out: Path) -> Path:
    """Per-grade (or per-area) box plots of mean gradient, peak velocity, stroke volume and
    cardiac output."""
    out = _check_out(out)
    ok = ok_members(frame)
    order = [g for g in GRADES if g in set(ok.grade)] or sorted(set(ok.grade))
    panels = (("ao_mean_gradient_mmhg", "mean gradient [mmHg]"),
              ("ao_peak_velocity_m_s", "Doppler peak jet velocity [m/s]"),
              ("stroke_volume_ml", "stroke volume [mL]"),
              ("cardiac_output_l_min", "cardiac output [L/min]"))
    fig, axes = plt.subplots(1, 4, figsize=(15, 4.2))
    fig.subplots_adjust(wspace=0.4)
    for ax, (column, label) in zip(axes, panels):
        data = [ok.loc[ok.grade == g, column].dropna().to_numpy() for g in order]
        ax.boxplot(data, whis=(5, 95), showfliers=False)
        ax.set_xticks(range(1, len(order) + 1), order, rotation=30)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle("Distributions by grade (box: IQR, whiskers: 5-95%)", fontsize=10)
    return _save(fig, out)


def waveforms(wave: pd.DataFrame, out: Path, title: str) -> Path:
    """Pressure-volume loop, pressures, aortic flow and valve openings over one beat."""
    out = _check_out(out)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    t = wave.time_s
    ax = axes[0, 0]
    ax.plot(wave.v_lv, wave.p_lv, color="C0")
    ax.set_xlabel("LV volume [mL]")
    ax.set_ylabel("LV pressure [mmHg]")
    ax.set_title("LV pressure-volume loop", fontsize=10)
    ax = axes[0, 1]
    for column, label in (("p_lv", "LV"), ("p_as", "aortic sinus"), ("p_sat", "systemic arteries"),
                          ("p_la", "LA")):
        ax.plot(t, wave[column], label=label)
    ax.set_xlabel("time in beat [s]")
    ax.set_ylabel("pressure [mmHg]")
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    ax.plot(t, wave.q_ao, label="aortic", color="C3")
    ax.plot(t, wave.q_mi, label="mitral", color="C1")
    ax.set_xlabel("time in beat [s]")
    ax.set_ylabel("flow [mL/s]")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    for valve in ("ao", "mi", "po", "ti"):
        ax.plot(t, wave[f"ar_{valve}"], label=valve.upper())
    ax.set_xlabel("time in beat [s]")
    ax.set_ylabel("area ratio A_r [-]")
    ax.legend(fontsize=8)
    for a in axes.flat:
        a.grid(alpha=0.3)
    fig.suptitle(title, fontsize=11)
    return _save(fig, out)


def sobol_bars(indices: pd.DataFrame, out: Path) -> Path:
    """First-order and total Sobol indices with their 95% intervals, one panel per output."""
    out = _check_out(out)
    outputs = list(dict.fromkeys(indices.output))
    fig, axes = plt.subplots(1, len(outputs), figsize=(5.5 * len(outputs), 4.2), squeeze=False)
    for ax, output in zip(axes[0], outputs):
        part = indices[indices.output == output]
        x = np.arange(len(part))
        ax.bar(x - 0.2, part.S1, 0.4, yerr=part.S1_conf, label="first order S1", capsize=2)
        ax.bar(x + 0.2, part.ST, 0.4, yerr=part.ST_conf, label="total ST", capsize=2)
        ax.set_xticks(x, part.parameter, rotation=45, ha="right")
        ax.set_ylabel("Sobol index [-]")
        ax.set_title(output, fontsize=10)
        ax.axhline(0, color="0.3", lw=0.8)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Sobol indices (bars: 95% bootstrap intervals)", fontsize=10)
    return _save(fig, out)
