"""What every figure shares: the non-interactive backend, the formats and resolution of a
saved figure (``save``), labels, colours, and the population helpers (the members of status
ok, the caption with n, the valve model and the seed).

Figures are made with ``Figure()``, not pyplot, so a figure that is never saved holds no global
state.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from popsim.analysis.summaries import WEIGHT, grouping, is_sweep  # noqa: E402
from popsim.cohorts.grades import GRADES  # noqa: E402
from popsim.errors import InputError  # noqa: E402
from popsim.io.outputs import FIGURE_FORMATS  # noqa: E402
from popsim.model.clinical import FLOW_GRADIENT_CLASSES  # noqa: E402

FORMATS = FIGURE_FORMATS
DPI = 200
# Readable names of outputs, with units (axis labels, Sobol panel titles).
OUTPUT_LABELS = {
    "area_cm2": "aortic valve area [cm²]",
    "ao_mean_gradient_mmhg": "catheter mean gradient [mmHg]",
    "doppler_mean_gradient_mmhg": "Doppler mean gradient [mmHg]",
    "ao_peak_velocity_m_s": "Doppler peak jet velocity [m/s]",
    "stroke_volume_ml": "stroke volume [mL]",
    "cardiac_output_l_min": "cardiac output [L/min]",
}
# Values with a meaningful order, shown in it (grades: clinical order, mildest first).
KNOWN_ORDER = (*GRADES, *FLOW_GRADIENT_CLASSES)
THRESHOLD_COLOR = "0.2"
# The grades' colours: one sequential palette from no stenosis (light) to critical (dark).
GRADE_COLORS = dict(zip(GRADES, matplotlib.colormaps["YlOrRd"](
    [0.2 + 0.75 * i / (len(GRADES) - 1) for i in range(len(GRADES))])))
MAX_CATEGORIES = 12   # a colour-by column with more values than this is drawn as a colour bar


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


def ok_members(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows with status ok; an error naming the results where there are none to draw."""
    ok = frame[frame.status == "ok"]
    if ok.empty:
        raise InputError("results", "a results table with at least one member of status ok "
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
    if is_sweep(frame) and "patient_id" in frame and "area_cm2" in frame:
        parts[0] = (f"n={frame.patient_id.nunique()} patients x {frame.area_cm2.nunique()} "
                    f"areas ({n_ok} of {len(frame)} runs ok)")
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


def _areas_repeat(frame: pd.DataFrame) -> bool:
    """Whether the members stand at a few opening areas each shared by many (a sweep, or a
    paper case's cohort), so that the band is drawn per area, not as a running window over
    areas drawn one per member; a sweep of one patient is known from its table
    (popsim.analysis.summaries.is_sweep)."""
    counts = frame["area_cm2"].dropna().round(6).value_counts()
    return (not counts.empty and counts.median() >= 2) or grouping(frame) == "area_cm2"
