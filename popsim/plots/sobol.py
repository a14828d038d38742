"""Sobol sensitivity indices: first-order and total indices with their 95% intervals, one
panel per output, the parameters by readable name."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from popsim.model.parameters import PARAMETERS
from popsim.plots.style import OUTPUT_LABELS, _caption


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
        # the index is dimensionless: the output's name without its unit
        ax.set_title(OUTPUT_LABELS.get(output, output).split(" [")[0], fontsize=10)
        ax.grid(alpha=0.3, axis="x")
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle("Sobol sensitivity indices", fontsize=10)
    _caption(fig, _sobol_caption(indices))
    return fig
