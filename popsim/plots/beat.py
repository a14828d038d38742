"""One beat's waveforms: the LV pressure-volume loop, pressures, aortic and mitral flows and
the valves' area ratios, with the valves' opening and closing instants marked."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

import popsim.plots.style  # noqa: F401  (the non-interactive backend, before any figure)
from popsim.model.tables import VALVE_TITLES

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
