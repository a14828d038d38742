"""Population statistics of cohort and sweep results, per grade or per opening area."""

from __future__ import annotations


import numpy as np
import pandas as pd

from popsim.cohorts.grades import GRADES
from popsim.errors import InputError
from popsim.io.columns import WEIGHT as WEIGHT_COLUMN
from popsim.io.read import read
from popsim.analysis.statistics import member_weights, weighted_quantiles

WEIGHT = WEIGHT_COLUMN.name  # a calibrated cohort's member weights

QUANTITIES = ("ao_mean_gradient_mmhg", "doppler_mean_gradient_mmhg", "ao_peak_gradient_mmhg",
              "ao_peak_velocity_m_s", "stroke_volume_ml", "stroke_volume_index_ml_m2",
              "lv_ejection_fraction", "cardiac_output_l_min", "lv_systolic_pressure_mmhg",
              "ejection_time_s", "ejection_time_regression_s")
# Shares reported per group besides the quantities: (column, label); a column of strings gives
# one share per value among the members with a non-empty one.
SHARES = (("grades_disagree", "grades disagree"), ("flow_gradient_class", "class"))


def read_results(path, columns: list[str] | None = None,
                 field: str = "results") -> pd.DataFrame:
    """A popsim results table, given as a path (popsim.io.read.read: ordered categories, units
    in attrs) or as a DataFrame; a clear error, naming the argument ``field``, for a missing,
    unreadable or empty table or a missing column."""
    given = isinstance(path, pd.DataFrame)
    frame = path if given else read(path, field)
    where = None if given else str(path)
    if frame.empty:
        raise InputError(field, "a table with at least one row", where)
    for column in columns or ():
        if column not in frame.columns:
            raise InputError(field, f"a popsim results table (column {column} is missing)",
                             where)
    return frame


def is_sweep(frame: pd.DataFrame) -> bool:
    """Whether a table is a sweep, the same patients at several opening areas: as its file's
    request says where the table carries it (popsim.read, popsim.sweep); else from its rows,
    each patient once at every area; a file of a popsim that labelled a sweep's grade 'area A'
    by those labels."""
    request = frame.attrs.get("popsim", {}).get("request")
    fingerprint = request.get("fingerprint") if isinstance(request, dict) else None
    if isinstance(fingerprint, dict) and "areas" in fingerprint:
        return fingerprint["areas"] is not None
    if "grade" in frame and len(frame) and \
            frame["grade"].astype(str).str.startswith("area ").all():
        return True
    if not {"patient_id", "area_cm2"} <= set(frame.columns) or \
            not frame["patient_id"].duplicated().any():
        return False
    pairs = frame[["patient_id", "area_cm2"]].round({"area_cm2": 6})
    return not pairs.duplicated().any() and \
        len(frame) == pairs.patient_id.nunique() * pairs.area_cm2.nunique()


def grouping(frame: pd.DataFrame) -> str:
    """Group by the opening area in a sweep, else by grade."""
    return "area_cm2" if is_sweep(frame) else "grade"


def describe(frame: pd.DataFrame, by: str | None = None,
             quantities: tuple[str, ...] = QUANTITIES) -> pd.DataFrame:
    """Per group: n, median, IQR (q25, q75) and 5-95% range (p05, p95) of each quantity over the
    members with status ok, and the share whose grades by area, mean gradient and peak velocity
    disagree (quantity 'grades_disagree', its share in 'median'), and among the members with a
    flow-gradient class (valves severe by area) the share of each class (quantity
    'class: NAME', n the members with a class). Long format, one row per group and quantity.
    A calibrated table's statistics are weighted by its ``weight`` column."""
    missing = [q for q in (*quantities, "status") if q not in frame.columns]
    if missing:
        raise InputError("results", f"a popsim results table (column {missing[0]} is missing)")
    by = by or grouping(frame)
    if by not in frame.columns:
        raise InputError("by", "a column of the table", by)
    ok = frame[frame["status"] == "ok"]
    if ok.empty:
        raise InputError("results", "a table with members of status ok")
    rows = []
    keys = ok[by].round(6) if by == "area_cm2" else with_empty_group(ok[by])
    groups = dict(list(ok.groupby(keys, sort=True, observed=True)))
    if by == "grade":  # clinical order, then anything else (paper cases, sweep areas)
        order = [g for g in GRADES if g in groups] + [g for g in groups if g not in GRADES]
        groups = {g: groups[g] for g in order}
    for group, members in groups.items():
        weights = member_weights(members[WEIGHT]) if WEIGHT in members else \
            np.ones(len(members))
        for quantity in quantities:
            values = members[quantity].to_numpy(float)
            finite = np.isfinite(values)
            values = values[finite]
            if values.size == 0:
                continue
            if WEIGHT in members:
                q = weighted_quantiles(values, weights[finite], [0.5, 0.25, 0.75, 0.05, 0.95])
            else:
                q = np.percentile(values, [50, 25, 75, 5, 95])
            rows.append({"group_by": by, "group": str(group), "quantity": quantity,
                         "n": values.size, "median": q[0], "q25": q[1], "q75": q[2],
                         "p05": q[3], "p95": q[4]})
        for column, label in SHARES:
            if column in members:
                rows.extend({"group_by": by, "group": str(group), "quantity": quantity,
                             "n": n, "median": share, "q25": np.nan, "q75": np.nan,
                             "p05": np.nan, "p95": np.nan}
                            for quantity, n, share in shares(members[column], column, label,
                                                             weights))
    return pd.DataFrame(rows)


def as_text(values: pd.Series) -> pd.Series:
    """A column's values as text, empty where a categorical or text column has none (NaN: a
    member without a grade or class, as popsim.read gives it); numbers as str gives them."""
    if pd.api.types.is_numeric_dtype(values.dtype) and not isinstance(
            values.dtype, pd.CategoricalDtype):
        return values.astype(str)
    return values.astype(object).where(values.notna(), "").astype(str)


def with_empty_group(keys: pd.Series) -> pd.Series:
    """Group keys with the members of a categorical column that have no value (NaN) in a
    group of their own, '' (after the categories), as text columns keep them."""
    if isinstance(keys.dtype, pd.CategoricalDtype) and keys.isna().any():
        return keys.cat.add_categories([""]).fillna("")
    return keys


def shares(values: pd.Series, column: str, label: str, weights: np.ndarray | None = None):
    """(quantity, n, share) rows: the share of True for a boolean column, else the share of each
    non-empty value among the members that have one; weighted by ``weights`` if given."""
    weights = np.ones(len(values)) if weights is None else np.asarray(weights, dtype=float)
    if values.dtype == bool:
        total = np.sum(weights)
        yield column, len(values), (float(np.sum(weights * values) / total) if total > 0
                                    else np.nan)
        return
    text = as_text(values).to_numpy()
    present = text != ""
    total = np.sum(weights[present])
    for value in sorted(set(text[present])):
        yield (f"{label}: {value}", int(present.sum()),
               float(np.sum(weights[present & (text == value)]) / total) if total > 0
               else np.nan)


def unweighted_groups(frame: pd.DataFrame, by: str | None = None) -> list[str]:
    """The groups of a calibrated table whose ok members all have weight 0: the calibration
    left them out, so their weighted statistics are empty (NaN)."""
    if WEIGHT not in frame or "status" not in frame:
        return []
    ok = frame[frame["status"] == "ok"]
    by = by or grouping(frame)
    totals = ok.groupby(ok[by], observed=True)[WEIGHT].sum()
    return [str(group) for group, total in totals.items() if not total > 0]


def format_table(summary: pd.DataFrame) -> str:
    """The summary as a readable text table (shares as percentages)."""
    def label(quantity: str) -> str:
        if quantity == "grades_disagree":
            return "grades disagree (share)"
        return quantity + " (share)" if quantity.startswith("class: ") else quantity

    width = max([28, *(len(label(q)) for q in summary["quantity"])])
    lines = [f"{'group':>10} {'quantity':<{width}} {'n':>6} {'median':>9} {'IQR':>19} "
             f"{'5-95%':>19}"]
    for _, r in summary.iterrows():
        name = label(r["quantity"])
        if name.endswith("(share)"):
            lines.append(f"{r['group']:>10} {name:<{width}} {r['n']:>6} {r['median']:>9.1%}")
            continue
        lines.append(f"{r['group']:>10} {name:<{width}} {r['n']:>6} {r['median']:>9.3g} "
                     f"{r['q25']:>9.3g}-{r['q75']:<9.3g} {r['p05']:>9.3g}-{r['p95']:<9.3g}")
    return "\n".join(lines)
