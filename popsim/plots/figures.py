"""Figures for papers (matplotlib): gradient and jet velocity against the aortic opening area
with the population's median and 5-95% band, per-group distributions, one beat's waveforms with
the pressure-volume loop, Sobol indices.

Every figure function returns a matplotlib Figure and writes nothing; ``save`` writes one as
PNG, SVG or PDF by the file's suffix. Population figures carry a caption with n, the valve model
and the seed (``population_caption``). Figures are made with ``Figure()``, not pyplot, so a
figure that is never saved holds no global state.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from popsim.analysis.summaries import WEIGHT, grouping  # noqa: E402
from popsim.cohorts.grades import GRADES  # noqa: E402
from popsim.patient.echo import FLOW_GRADIENT_CLASSES, THRESHOLDS  # noqa: E402
from popsim.errors import InputError  # noqa: E402
from popsim.model.parameters import PARAMETERS  # noqa: E402
from popsim.model.tables import VALVE_TITLES  # noqa: E402
from popsim.analysis.statistics import member_weights, weighted_quantiles  # noqa: E402

FORMATS = (".png", ".svg", ".pdf")
DPI = 200
AREA_LABEL = "aortic opening area A_base Ar_max [cm²]"
# Readable names of outputs, with units (axis labels, Sobol panel titles).
OUTPUT_LABELS = {
    "ao_mean_gradient_mmhg": "mean gradient [mmHg]",
    "doppler_mean_gradient_mmhg": "Doppler mean gradient [mmHg]",
    "ao_peak_velocity_m_s": "Doppler peak jet velocity [m/s]",
    "stroke_volume_ml": "stroke volume [mL]",
    "cardiac_output_l_min": "cardiac output [L/min]",
}
DISTRIBUTION_COLUMNS = ("ao_mean_gradient_mmhg", "ao_peak_velocity_m_s", "stroke_volume_ml",
                        "cardiac_output_l_min")
# Values with a meaningful order, shown in it (grades: clinical order, mildest first).
KNOWN_ORDER = (*GRADES, *FLOW_GRADIENT_CLASSES)
# Colours of the member classes (color_by): not C0 (the band) nor C1 (the Doppler median).
CLASS_COLORS = ("C3", "C2", "C4", "C5", "C6", "C8", "C9", "C7")
THRESHOLD_COLOR = "0.2"
# One colour per place in every waveform panel: a colour never means two things.
WAVE_COLORS = {
    "lv": "#1f77b4",                 # LV pressure and the PV loop
    "la": "#9467bd",
    "aortic_sinus": "#ff7f0e",
    "systemic_arteries": "#8c564b",
    "ao": "#d62728",                 # aortic valve: flow, area ratio, opening and closing
    "mi": "#2ca02c",                 # mitral valve: likewise
    "po": "#7f7f7f",
    "ti": "#bcbd22",
}
EVENT_STYLES = {"opens": ("--", "o"), "closes": (":", "s")}  # line style, PV-loop marker
OPEN_FRACTION = 0.01  # a valve counts as open above 1% of its area-ratio range over the beat
# Running band of a continuous cohort: members per window, and vertices per drawn line.
MIN_WINDOW, MAX_WINDOW, MAX_POINTS = 10, 400, 300


# --- files -------------------------------------------------------------------------------------

def save(fig: Figure, out) -> Path:
    """Write ``fig`` as PNG, SVG or PDF by the suffix of ``out`` (its folder made) through a
    temporary file renamed into place (a figure there before is replaced whole or not at
    all), close it, and return the path."""
    from popsim.io.files import atomic_path

    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise InputError("out", "a path ending in .png, .svg or .pdf", str(out))
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format=out.suffix.lower()[1:], dpi=DPI, bbox_inches="tight")
    plt.close(fig)  # a no-op for our figures; frees one a caller made with pyplot
    return out


# --- population helpers ------------------------------------------------------------------------

def ok_members(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows with status ok; an error naming the results where there are none to draw."""
    ok = frame[frame.status == "ok"]
    if ok.empty:
        raise InputError("RESULTS", "a results table with at least one member of status ok "
                         f"({len(frame)} rows, none ok)")
    return ok


def _seed(frame: pd.DataFrame):
    """The seed from the file's metadata (popsim.read puts it in attrs), or None."""
    meta = frame.attrs.get("popsim") or {}
    seed = meta.get("seed") if isinstance(meta, dict) else None
    return seed if seed is not None else frame.attrs.get("seed")


def population_caption(frame: pd.DataFrame) -> str:
    """'n=OK members ok of ROWS rows; valve model M3; seed S': what a population figure shows
    (valve model and seed only where the table records them)."""
    n_ok = int((frame["status"] == "ok").sum()) if "status" in frame else len(frame)
    parts = [f"n={n_ok} members ok of {len(frame)} rows"]
    if "valve_model" in frame:
        models = sorted(set(frame["valve_model"].dropna().astype(str)) - {""})
        if models:
            parts.append("valve model " + ", ".join(models))
    seed = _seed(frame)
    if seed is not None:
        parts.append(f"seed {seed}")
    if WEIGHT in frame:
        w = frame[WEIGHT].to_numpy(float)
        parts.append(f"weighted (calibrated; effective n={w.sum() ** 2 / (w ** 2).sum():.0f})")
    return "; ".join(parts)


def _caption(fig: Figure, text: str) -> None:
    """A caption line under the figure (bbox_inches='tight' takes it into the file)."""
    fig.text(0.5, 0.0, text, ha="center", va="top", fontsize=8, color="0.25", gid="caption")


def _is_sweep(frame: pd.DataFrame) -> bool:
    """A sweep gives each opening area to all its members, so areas repeat; a graded cohort
    draws one area per member. The 'area A' group labels of a sweep decide a sweep of n=1."""
    counts = frame["area_cm2"].dropna().round(6).value_counts()
    return (not counts.empty and counts.median() >= 2) or grouping(frame) == "area_cm2"


# --- gradient against area ---------------------------------------------------------------------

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
    labels = ok[color_by].astype(str).replace({"nan": "", "<NA>": ""})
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
    band = _sweep_band if _is_sweep(frame) else _continuous_band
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


# --- distributions -----------------------------------------------------------------------------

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
    return ok[by].astype(str)


def _group_axis(by: str) -> str:
    return {"area_cm2": "aortic opening area [cm²]"}.get(by, by.replace("_", " "))


def _tick_labels(order: list) -> tuple[list[str], int]:
    """Short labels (areas with 3 significant digits), every one while they fit (24), else
    every k-th; and the rotation."""
    labels = [f"{v:.3g}" if isinstance(v, (float, np.floating)) else str(v) for v in order]
    step = math.ceil(len(labels) / 24)
    labels = [text if i % step == 0 else "" for i, text in enumerate(labels)]
    numeric = all(isinstance(v, (float, np.floating)) for v in order)
    rotation = 0 if len(order) <= 6 and max(map(len, labels)) <= 8 else (90 if numeric else 30)
    return labels, rotation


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
    labels, rotation = _tick_labels(order)
    fig = Figure(figsize=(10, 7), layout="constrained")
    for ax, column in zip(fig.subplots(2, 2).flat, DISTRIBUTION_COLUMNS):
        ax.bxp([box_statistics(ok.loc[keys == g], column) for g in order], showfliers=False)
        ax.set_xticks(range(1, len(order) + 1), labels, rotation=rotation,
                      ha="right" if rotation == 30 else "center", fontsize=8)
        ax.set_xlabel(_group_axis(by))
        ax.set_ylabel(OUTPUT_LABELS[column])
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(f"Distributions by {_group_axis(by)} (box: quartiles, whiskers: 5-95% of "
                 "members)", fontsize=10)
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


# --- waveforms ---------------------------------------------------------------------------------

def _crossings(t: np.ndarray, signal: np.ndarray, level: float) -> tuple[list, list]:
    """Times ``signal`` rises above and falls to or below ``level``, linearly interpolated."""
    above = signal > level
    ups, downs = [], []
    for i in np.flatnonzero(above[1:] != above[:-1]):
        s0, s1 = signal[i], signal[i + 1]
        at = t[i] + (level - s0) / (s1 - s0) * (t[i + 1] - t[i]) if s1 != s0 else t[i + 1]
        (ups if above[i + 1] else downs).append(float(at))
    return ups, downs


def _valve_events(wave: pd.DataFrame, valve: str) -> dict[str, list[float]]:
    """When the valve opens and closes in the beat. Where the model holds leaflets closed
    (held_* = -1), opening is leaving that state and closing is reaching it: the instant the
    cusps move. Otherwise its area ratio crossing 1% of its range over the beat."""
    t = wave.time_s.to_numpy(float)
    held = wave.get(f"held_{valve}")
    if held is not None and (held.to_numpy() == -1).any():
        free = (held.to_numpy() != -1).astype(float)
        opens, closes = _crossings(t, free, 0.5)
    else:
        ratio = wave[f"ar_{valve}"].to_numpy(float)
        low, high = np.nanmin(ratio), np.nanmax(ratio)
        if not high - low > 1e-9:
            return {"opens": [], "closes": []}  # never moves: nothing to mark
        opens, closes = _crossings(t, ratio, low + OPEN_FRACTION * (high - low))
    return {"opens": opens, "closes": closes}


def _mark_events(ax, events: dict[str, dict[str, list[float]]]) -> None:
    """Vertical lines at the valves' opening and closing instants, in the valves' colours."""
    for valve, kinds in events.items():
        for kind, times in kinds.items():
            for at in times:
                ax.axvline(at, color=WAVE_COLORS[valve], ls=EVENT_STYLES[kind][0], lw=0.9,
                           alpha=0.8, gid=f"{valve}-{kind}",
                           label=f"{VALVE_TITLES[valve]} valve {kind}")


def _pv_loop(ax, wave: pd.DataFrame, events) -> None:
    """LV pressure against volume, with the valve events as markers on the loop."""
    ax.plot(wave.v_lv, wave.p_lv, color=WAVE_COLORS["lv"], gid="lv", label="LV")
    t = wave.time_s.to_numpy(float)
    for valve, kinds in events.items():
        for kind, times in kinds.items():
            if not times:
                continue
            _, marker = EVENT_STYLES[kind]
            ax.plot(np.interp(times, t, wave.v_lv), np.interp(times, t, wave.p_lv), ls="none",
                    marker=marker, ms=6, color=WAVE_COLORS[valve], mfc="white", mew=1.5,
                    gid=f"{valve}-{kind}", label=f"{VALVE_TITLES[valve]} valve {kind}")
    ax.set_xlabel("LV volume [mL]")
    ax.set_ylabel("LV pressure [mmHg]")
    ax.set_title("LV pressure-volume loop", fontsize=10)
    ax.legend(fontsize=7)


def _time_panel(ax, wave, lines, ylabel: str, events) -> None:
    """Quantities over the beat (each (column, colour key, label)) with the valve events."""
    handles = [ax.plot(wave.time_s, wave[column], color=WAVE_COLORS[key], gid=key,
                       label=label)[0] for column, key, label in lines]
    _mark_events(ax, events)
    ax.set_xlabel("time in beat [s]")
    ax.set_ylabel(ylabel)
    ax.legend(handles=handles, fontsize=7)  # the events are in the figure's legend


def waveforms(wave: pd.DataFrame, title: str) -> Figure:
    """One beat: the LV pressure-volume loop, pressures, aortic and mitral flows and the valves'
    area ratios, with the aortic and mitral valves' opening (dashed) and closing (dotted)
    instants marked; every quantity in one colour in every panel."""
    events = {valve: _valve_events(wave, valve) for valve in ("ao", "mi")}
    fig = Figure(figsize=(11, 8), layout="constrained")
    axes = fig.subplots(2, 2)
    _pv_loop(axes[0, 0], wave, events)
    _time_panel(axes[0, 1], wave, (("p_lv", "lv", "LV"), ("p_as", "aortic_sinus", "aortic sinus"),
                                   ("p_sat", "systemic_arteries", "systemic arteries"),
                                   ("p_la", "la", "LA")), "pressure [mmHg]", events)
    _time_panel(axes[1, 0], wave, (("q_ao", "ao", "aortic valve"), ("q_mi", "mi", "mitral valve")),
                "flow [mL/s]", events)
    _time_panel(axes[1, 1], wave, [(f"ar_{v}", v, f"{VALVE_TITLES[v]} valve")
                                   for v in ("ao", "mi", "po", "ti")],
                "area ratio A_r [-]", events)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    # One legend for the event lines, the same in every time panel.
    marks = {line.get_label(): line for line in axes[1, 0].get_lines()
             if str(line.get_gid()).endswith(("-opens", "-closes"))}
    if marks:
        fig.legend(handles=list(marks.values()), loc="outside lower center", ncols=len(marks),
                   fontsize=8)
    fig.suptitle(title, fontsize=11)
    return fig


# --- Sobol indices -----------------------------------------------------------------------------

def _shorten(text: str, limit: int = 36) -> str:
    return text if len(text) <= limit else text[:limit - 1].rstrip(" ,") + "…"


def _parameter_label(name: str, label=None) -> str:
    """The table's readable label where it has one, else the parameter's description,
    shortened, with its code name in parentheses."""
    if isinstance(label, str) and label.strip():
        return label
    parameter = PARAMETERS.get(name)
    return f"{_shorten(parameter.description)} ({name})" if parameter else name


def _values(indices: pd.DataFrame, column: str) -> str | None:
    """The distinct values of a run-describing column, as text, or None where absent."""
    if column not in indices:
        return None
    values = list(dict.fromkeys(indices[column].dropna().astype(str)))
    return ", ".join(values) if values else None


def _sobol_caption(indices: pd.DataFrame) -> str:
    """N (base samples), runs, area, seed and valve model where the table records them."""
    parts = []
    for column, fmt in (("base_samples", "N={} base samples"), ("runs", "{} runs"),
                        ("area_cm2", "aortic opening area {} cm²"), ("seed", "seed {}"),
                        ("valve_model", "valve model {}")):
        value = _values(indices, column)
        if value is not None:
            parts.append(fmt.format(value))
    return "; ".join(parts + ["bars: 95% bootstrap intervals"])


def _errors(part: pd.DataFrame, column: str):
    return part[column].to_numpy(float) if column in part else None


def sobol_bars(indices: pd.DataFrame) -> Figure:
    """First-order (S1) and total (ST) Sobol indices with their 95% intervals, one panel per
    output, parameters by readable name, the most influential (largest ST) on top."""
    outputs = list(dict.fromkeys(indices.output.astype(str)))
    rows = indices.groupby(indices.output.astype(str)).size().max()
    fig = Figure(figsize=(6.5 * len(outputs), 1.5 + 0.32 * rows), layout="constrained")
    axes = fig.subplots(1, len(outputs), squeeze=False)[0]
    for ax, output in zip(axes, outputs):
        part = indices[indices.output.astype(str) == output].sort_values("ST", ascending=False)
        y = np.arange(len(part))
        ax.barh(y - 0.2, part.S1, 0.4, xerr=_errors(part, "S1_conf"), capsize=2, color="C0",
                label="first order S1")
        ax.barh(y + 0.2, part.ST, 0.4, xerr=_errors(part, "ST_conf"), capsize=2, color="C1",
                label="total ST")
        labels = part["label"] if "label" in part else [None] * len(part)
        ax.set_yticks(y, [_parameter_label(str(name), label)
                          for name, label in zip(part.parameter, labels)], fontsize=8)
        ax.invert_yaxis()  # largest ST on top
        ax.axvline(0, color="0.3", lw=0.8)
        ax.set_xlabel("Sobol index [-]")
        ax.set_title(OUTPUT_LABELS.get(output, output), fontsize=10)
        ax.grid(alpha=0.3, axis="x")
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle("Sobol sensitivity indices", fontsize=10)
    _caption(fig, _sobol_caption(indices))
    return fig
