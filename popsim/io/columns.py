"""The cohort table's columns, declared once: name, unit, meaning, kind and, for a categorical
column, its categories in order.

The Parquet writer (popsim.virtual_cohort.rows) takes each field's unit and meaning from here
(as field metadata) and encodes the categorical columns as ordered dictionaries;
``popsim.read`` and the column dictionary ``docs/columns.md`` (``column_dictionary``, checked
by a test) derive from the same rows. The rows themselves come from the tables that own each
quantity: parameters (popsim.model.parameters), body size (popsim.model.body), states, beat
summaries and counters (popsim.model.tables), clinical columns (popsim.model.clinical).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

from popsim.cohorts.timing import EJECTION_SHARE
from popsim.model.body import BODY_SIZE_TABLE
from popsim.cohorts.grades import GRADE_SOURCE, GRADES
from popsim.model.clinical import (
    ECHO_CATEGORIES, ECHO_COLUMNS, PPM_LEVELS, PPM_SOURCE, PROSTHESIS_KINDS, TRIAL_PAIRED,
)
from popsim.model.parameters import PARAMETER_TABLE
from popsim.model.tables import COUNTERS, STATES, STATUSES, SUMMARIES
from popsim.model.valve_models import VALVE_MODEL_TABLE

# What a column is, in the order the table holds them.
KINDS = {
    "identity": "who the member is and how its run ended",
    "body size": "covariates drawn by the cohort definition; no model parameter depends on them",
    "timing law": "what the cohort definition's activation timing law drew for the member "
                  "(cohorts/timing.py, docs/activation_timing.md)",
    "parameter": "the member's model inputs, by the names --set and a cohort definition take",
    "initial state": "the state the member's integration started from (its fitted or "
                     "rescaled start; NaN for the paper's start)",
    "beat summary": "the last beat at steady state, as the model computes it",
    "clinical measure": "echo-style measures and guideline grades derived from the summary "
                        "and body size (docs/clinical_measures.md)",
    "solver counter": "work the integrator did over all beats run",
    "calibration": "added by popsim calibrate population to the cohort's table "
                   "(docs/calibration.md); not in a cohort or sweep as run",
    "trial": "a valve-replacement trial's own columns (popsim implant, "
             "docs/valve_replacement.md): the prosthesis and its mismatch, before the "
             "post-implant member's cohort columns, whose status adds not_sized (no size's "
             "range holds the annulus) and not_run (the cohort's member did not end ok, or "
             "the drawn area does not fit inside the model's annulus)",
    "before and after": "a trial's columns after the post-implant member's: the measures "
                        "before the implant (pre_NAME, the cohort's row) and their change "
                        "(change_NAME = NAME - pre_NAME)",
}
INITIAL_STATE_PREFIX = "initial_state_"
# The unit as a name suffix: initial states carry the integrator's units (radians for angles,
# where parameters give degrees), so the unit is in their names.
UNIT_SUFFIXES = {"mL": "ml", "mmHg": "mmhg", "mL/s": "ml_s", "rad": "rad", "rad/s": "rad_s"}
STATUS_CATEGORIES = tuple(dict.fromkeys(status.outcome for status in STATUSES))
SEX_CATEGORIES = ("female", "male")
VALVE_CATEGORIES = tuple(model.name for model in VALVE_MODEL_TABLE)
GRADE_CATEGORIES = tuple(GRADES)  # clinical order: none < mild < ... < critical
assert all(tuple(g for g in GRADE_CATEGORIES if g in levels) == levels
           for name, levels in ECHO_CATEGORIES.items() if name.startswith("grade_by_")), \
    "the echo grades in another order than the cohort's"
EJECTION_TIME_REGRESSION = "ejection_time_regression_s"
EJECTION_SHARE_COLUMN = EJECTION_SHARE.name


@dataclass(frozen=True)
class Column:
    name: str
    unit: str        # "" for text and categories, "1" for a dimensionless number
    meaning: str
    kind: str        # a key of KINDS
    categories: tuple[str, ...] | None = None  # an ordered categorical column's values
    nullable: bool = False  # a categorical column a row may have no value of (NaN in pandas)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"column {self.name}: kind {self.kind!r} is not one of {KINDS}")


def initial_state_column(state: str, unit: str) -> str:
    """The column of a state's start value, e.g. initial_state_theta_ao_rad."""
    return f"{INITIAL_STATE_PREFIX}{state}_{UNIT_SUFFIXES[unit]}"


IDENTITY: tuple[Column, ...] = (
    Column("member_id", "", "the member's row in the cohort, from 0", "identity"),
    Column("patient_id", "", "the patient (one draw of the parameters and body size): the same "
           "patient at every area of a sweep has the same patient_id; elsewhere = member_id",
           "identity"),
    Column("grade", "", "the member's group: a stenosis grade by aortic opening area ("
           + GRADE_SOURCE + "), or 'case N' for the paper's case N; in a sweep the grade of "
           "the area the member runs at (area_cm2 holds the area); ordered from healthy to "
           "critical",
           "identity", GRADE_CATEGORIES),
    Column("valve_model", "", "the valve model: " + "; ".join(
        f"{m.name}, {m.description}" for m in VALVE_MODEL_TABLE), "identity", VALVE_CATEGORIES),
    Column("sex", "", "the member's sex (decides the sex-specific distributions and the "
           "timing law)", "identity", SEX_CATEGORIES),
    Column("status", "", "how the run ended: ok (steady state reached), not_converged (still "
           "above the steady tolerance at the last beat; its summary is that beat's) or failed "
           "(no summary; status_detail says why)", "identity", STATUS_CATEGORIES),
    Column("status_detail", "", "the reason of a status other than ok: " + "; ".join(
        f"{s.name}: {s.reason}" for s in STATUSES if s.reason), "identity"),
    Column("n_beats", "beats", "beats simulated", "identity"),
    Column("converged", "", "status is ok", "identity"),
    Column("beat_to_beat_change", "1", "largest relative change of the summary between the "
           "last two beats", "identity"),
    Column("area_cm2", "cm2", "aortic opening area A_base Ar_max asked for (exactly the "
           "sweep's area in a sweep)", "identity"),
)


@functools.cache
def cohort_columns() -> tuple[Column, ...]:
    """Every column of a cohort or sweep table, in the table's order."""
    columns = [
        *IDENTITY,
        *(Column(p.name, p.unit, f"{p.description} (allowed {p.range_text})", "body size")
          for p in BODY_SIZE_TABLE),
        Column(EJECTION_SHARE_COLUMN, EJECTION_SHARE.unit, f"{EJECTION_SHARE.description}: "
               "the member's, drawn where the definition's [timing.ejection_share] has a "
               "distribution, the law's own otherwise; NaN without a timing law",
               "timing law"),
        *(Column(p.name, p.unit, f"{p.description} (allowed {p.range_text}; {p.source})",
                 "parameter") for p in PARAMETER_TABLE),
        *(Column(initial_state_column(s.name, s.unit), s.unit, s.meaning, "initial state")
          for s in STATES),
        *(Column(s.name, s.unit, s.meaning, "beat summary") for s in SUMMARIES),
        *(Column(c.name, c.unit, c.meaning, "solver counter") for c in COUNTERS),
        *(Column(name, unit, meaning, "clinical measure", ECHO_CATEGORIES.get(name),
                 nullable=name in ECHO_CATEGORIES)
          for name, (unit, meaning) in ECHO_COLUMNS.items()),
        Column(EJECTION_TIME_REGRESSION, "s", "ejection time that the timing law's regression "
               "(the definition's [timing], else the default definition's: Weissler 1968, "
               "normal adults) predicts for the member's heart rate and sex, without its "
               "spread", "clinical measure"),
    ]
    names = [c.name for c in columns]
    duplicated = {n for n in names if names.count(n) > 1}
    assert not duplicated, f"columns declared twice: {sorted(duplicated)}"
    return tuple(columns)


WEIGHT = Column("weight", "1", "the member's maximum-entropy weight in the calibrated "
                "population (mean 1 over the members of status ok, 0 for the others): popsim "
                "analyze and the plots weight their statistics by it", "calibration")
CALIBRATION_COLUMNS = (WEIGHT,)

# A trial's statuses: a cohort's, and two for the pairs that do not run: no size fits the
# annulus, or the pair cannot run (its cohort member did not end ok, or its drawn area does
# not fit inside the model's annulus)
NOT_SIZED, NOT_RUN = "not_sized", "not_run"
TRIAL_STATUS_CATEGORIES = (*STATUS_CATEGORIES, NOT_SIZED, NOT_RUN)
TRIAL_COLUMNS = (
    Column("prosthesis", "", "the prosthesis family (its catalogue's name), in the order the "
           "trial was asked for", "trial"),
    Column("prosthesis_kind", "", "the family's kind", "trial", PROSTHESIS_KINDS),
    Column("size_mm", "mm", "the size the member's annulus calls for on the family's chart "
           "(NaN where none does: status not_sized)", "trial"),
    Column("sizing_annulus", "", "the member's annulus in the chart's measure (sizing_measure): "
           "the area, perimeter or diameter of the circle of diameter d_base_ao", "trial"),
    Column("sizing_measure", "", "the chart's measure and unit: area (mm2), perimeter (mm) or "
           "diameter (mm)", "trial"),
    Column("eoa_cm2", "cm2", "the prosthesis' effective orifice area, drawn from its size's "
           "distribution (the catalogue's mean and SD, truncated at 3 SD): the implanted "
           "valve's opening", "trial"),
    Column("eoa_reference_cm2", "cm2", "the size's reference effective area (the catalogue's "
           "mean)", "trial"),
    Column("eoa_index_cm2_m2", "cm2/m2", "eoa_cm2 / bsa_m2: the indexed area as measured",
           "trial"),
    Column("eoa_index_predicted_cm2_m2", "cm2/m2", "eoa_reference_cm2 / bsa_m2: the indexed "
           "area as predicted from the size's reference value", "trial"),
    Column("ppm", "", "patient-prosthesis mismatch of eoa_index_cm2_m2 and bmi_kg_m2, "
           + PPM_SOURCE + "; empty where the member is not sized", "trial", PPM_LEVELS,
           nullable=True),
    Column("ppm_predicted", "", "the same of eoa_index_predicted_cm2_m2 (the predicted "
           "convention)", "trial", PPM_LEVELS, nullable=True),
)
TRIAL_PAIRED_COLUMNS = (
    Column("doppler_velocity_index", "1", "after the implant: "
           + TRIAL_PAIRED["doppler_velocity_index"][1], "before and after"),
    Column("pre_status", "", "the cohort row's status", "before and after", STATUS_CATEGORIES),
    *(Column(f"pre_{name}", unit, f"{meaning}, before the implant (the cohort's row)",
             "before and after") for name, (unit, meaning) in TRIAL_PAIRED.items()),
    *(Column(f"change_{name}", unit, f"{meaning}: after minus before", "before and after")
      for name, (unit, meaning) in TRIAL_PAIRED.items()),
)


def is_trial_table(frame) -> bool:
    """Whether a table (a DataFrame or its columns) is a trial's (popsim implant)."""
    return all(c.name in frame for c in TRIAL_COLUMNS[:1] + TRIAL_PAIRED_COLUMNS[:1])


@functools.cache
def column_index() -> dict[str, Column]:
    return {column.name: column for column in (*cohort_columns(), *CALIBRATION_COLUMNS,
                                               *TRIAL_COLUMNS, *TRIAL_PAIRED_COLUMNS)}


def column_units() -> dict[str, str]:
    """Column name -> unit of every cohort column."""
    return {column.name: column.unit for column in cohort_columns()}


def categorical_columns(nullable: bool = False) -> dict[str, tuple[str, ...]]:
    """Column name -> the categories, in order, of every categorical column whose every row
    has one of them (the Parquet writer stores these as ordered dictionaries); with
    ``nullable`` also of those a row may have none of (the clinical grades and classes,
    popsim.model.clinical.ECHO_CATEGORIES: empty text as computed, NaN in pandas)."""
    return {c.name: c.categories for c in cohort_columns()
            if c.categories is not None and (nullable or not c.nullable)}


def column_dictionary() -> str:
    """The column dictionary as Markdown: docs/columns.md is this text."""
    lines = ["# Columns of a cohort or sweep table", "",
             "One row per virtual patient. Generated from popsim's tables "
             "(`python -m popsim.io.columns > docs/columns.md`); a test checks that this file is "
             "current. Each Parquet field also carries its unit and meaning as field metadata "
             "(`unit`, `meaning`); `popsim.read` returns them in `frame.attrs[\"units\"]`. "
             "Categorical columns: `popsim.read` returns each as an ordered pandas categorical "
             "with the categories listed here, in that order (NaN where a row has none); the "
             "file stores it as an ordered dictionary (which `pandas.read_parquet` reads as "
             "one too) or as text.", ""]
    for kind, about in KINDS.items():
        rows = [c for c in (*cohort_columns(), *CALIBRATION_COLUMNS, *TRIAL_COLUMNS,
                            *TRIAL_PAIRED_COLUMNS) if c.kind == kind]
        lines += [f"## {kind.capitalize()}", "", about[0].upper() + about[1:] + ".", "",
                  "| column | unit | meaning |", "|---|---|---|"]
        for c in rows:
            meaning = c.meaning.replace("|", "/")
            if c.categories:
                meaning = meaning.rstrip(".") + ". Categories, in order: " + ", ".join(
                    c.categories) + ("; NaN where the row has none." if c.nullable else ".")
            lines.append(f"| `{c.name}` | {c.unit or '-'} | {meaning} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(column_dictionary(), end="")
