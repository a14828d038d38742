"""One simulated patient as text: the table popsim simulate prints."""

from __future__ import annotations

import math

import numpy as np

from popsim.io.columns import column_units
from popsim.model.defaults import STEADY_TOL
from popsim.model.tables import COUNTER_DEFINITIONS, SUMMARY_UNITS


def format_value(value: float) -> str:
    """A number as the table prints it: 4 significant digits, '-' for NaN, yes/no."""
    if isinstance(value, float) and math.isnan(value):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.0f}"


def simulation_text(result, title: str, steady: bool) -> str:
    """One simulation as a table (what popsim simulate prints): its status, whether it is
    steady, the beat summary, the clinical measures, the solver's work and the beat-to-beat
    change, each with its unit."""
    units = column_units()
    lines = [f"{title}: beat {result.beats} of {result.beats_asked}, status {result.status}"
             + (f" ({result.status_detail})" if result.status_detail else ""),
             "  " + steadiness(result, steady)]
    echo = result.echo
    width = max(map(len, [*result.summary.keys(), *echo.keys()])) + 2
    for name, value in result.summary.items():
        lines.append(f"  {name:<{width}}{format_value(value):>12}  {SUMMARY_UNITS[name]}")
    lines.append("  clinical measures (docs/clinical_measures.md; indexed ones need a cohort "
                 "member's body size):")
    for name, value in {**result.body, **echo}.items():
        text = format_value(value) if isinstance(value, float) else str(value)
        lines.append(f"  {name:<{width}}{text:>12}  {units[name]}")
    for name, value in result.counters.items():
        lines.append(f"  {name:<{width}}{value:>12}  ({COUNTER_DEFINITIONS[name]})")
    lines.append(f"  {'beat_to_beat_change':<{width}}"
                 f"{format_value(result.beat_to_beat_change):>12}"
                 "  (largest relative change of the summary from the beat before)")
    return "\n".join(lines)


def steadiness(result, steady: bool) -> str:
    """One line on whether the last beat is the patient's steady state."""
    change = f"beat-to-beat change {result.beat_to_beat_change:.2%}"
    if steady:
        verdict = "steady state" if result.at_steady_state else "not at steady state"
        return f"{verdict}: {change} (tolerance {result.steady_tol:.2%})"
    if result.at_steady_state:
        return f"the paper's protocol ({result.beats} beats); {change}: at steady state"
    return (f"the paper's protocol ({result.beats} beats); {change}, above a cohort's "
            f"{STEADY_TOL:.2%}: not yet at steady state (--steady runs to it)")
