"""Simulate one virtual patient: the paper's cases under valve models M1, M2, M3."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from popsim.kernels import layout
from popsim.kernels.waveform_observables import N_PER_VALVE, observe_rows
from popsim.solver import (
    SolverSettings, check_beats, run_cohort, run_member_with_waveform, status_detail,
    status_name,
)
from popsim.model.defaults import (
    COHORT_ATOL, COHORT_RTOL, DEFAULT_VALVE, METHOD_NAMES, MIN_BEATS, PAPER_ATOL, PAPER_RTOL,
    STEADY_MAX_BEATS, STEADY_TOL,
)
from popsim.patient.echo import member_echo
from popsim.errors import InputError
from popsim.io.files import popsim_metadata, with_metadata, write_table_atomically
from popsim.model.cases import patient_vector, valve_model_code
from popsim.model.clinical import ECHO_COLUMNS
from popsim.model.parameters import PARAMETER_INDEX, parameter_vector
from popsim.model.tables import (
    COUNTER_NAMES, OBSERVED_PER_VALVE, RADIANS, RHS_OUTPUT_NAMES, STATES, SUMMARY_NAMES,
    SUMMARY_UNITS, VALVES, WAVEFORM_NAMES, WAVEFORM_UNITS,
)

STATE_UNITS = {row.name: row.unit for row in STATES}
ECHO_UNITS = {name: unit for name, (unit, _) in ECHO_COLUMNS.items()}


def with_units(values: pd.Series | pd.DataFrame, units: Mapping[str, str]):
    """``values`` with ``attrs["units"]`` (name -> unit, of its index or its columns), as
    popsim.read gives a cohort table's."""
    names = values.columns if isinstance(values, pd.DataFrame) else values.index
    values.attrs["units"] = {name: units.get(name, "") for name in names}
    return values


def summary_series(values) -> pd.Series:
    """A beat summary (one value per SUMMARY_NAMES in order, or a mapping or Series of them by
    name) as a Series, its units in ``attrs["units"]``."""
    if isinstance(values, (Mapping, pd.Series)):
        values = [values[name] for name in SUMMARY_NAMES]
    return with_units(pd.Series(np.asarray(values, dtype=float), index=list(SUMMARY_NAMES)),
                      SUMMARY_UNITS)


@dataclass
class SimulationResult:
    """One simulated patient: ``summary`` (the last beat) and ``previous`` (the beat before)
    as Series by summary name, ``echo`` the clinical columns a cohort row holds, each with
    its units in ``attrs["units"]``; ``waveform`` the recorded last beat (a DataFrame, units
    in ``attrs["units"]``)."""
    valve: str
    summary: pd.Series                 # the last beat (values or a mapping given: a Series)
    previous: pd.Series                # the beat before it
    counters: dict[str, int]
    status: str
    status_detail: str
    beats: int
    beat_to_beat_change: float
    parameters: np.ndarray
    waveform: pd.DataFrame | None = field(default=None, repr=False)
    body: dict[str, float] = field(default_factory=dict)  # a cohort member's body size
    beats_asked: int = 0               # the beats asked for (more than ``beats`` if it failed)
    steady_tol: float = 0.0            # the run's steady tolerance; 0: a fixed number of beats

    def __post_init__(self):
        self.summary = summary_series(self.summary)
        self.previous = summary_series(self.previous)

    @property
    def at_steady_state(self) -> bool:
        """The last two beats' summaries differ by less than the cohort's steady tolerance."""
        return self.status == "ok" and self.beat_to_beat_change < (self.steady_tol or
                                                                   STEADY_TOL)

    @cached_property
    def echo(self) -> pd.Series:
        """The echo columns of a cohort row (popsim.model.clinical.ECHO_COLUMNS) for this
        simulation, as a Series of their Python values (a grade or class empty where there is
        none), units in ``attrs["units"]``; the indexed ones are NaN without a body size."""
        values = member_echo(self.summary.to_dict(),
                             float(self.parameters[PARAMETER_INDEX["d_sinus_ao"]]), self.body)
        return with_units(pd.Series(values, dtype=object), ECHO_UNITS)

    @classmethod
    def from_run(cls, out: dict, valve: str, vector: np.ndarray, code: int, beats_asked: int,
                 steady_tol: float, waveform: bool, body: dict[str, float] | None = None
                 ) -> "SimulationResult":
        """The result of one member's kernel run ``out`` (popsim.solver), with its recorded
        beat as a table if ``waveform`` (the run recorded it)."""
        return cls(
            valve=valve.upper(),
            summary=out["summaries"][0],
            previous=out["previous"][0],
            counters=dict(zip(COUNTER_NAMES, map(int, out["counters"][0]))),
            status=status_name(out["status"][0]),
            status_detail=status_detail(out["status"][0]),
            beats=int(out["beats"][0]),
            beat_to_beat_change=float(out["change"][0]),
            parameters=vector,
            waveform=waveform_frame(out["wave"], vector, code) if waveform else None,
            body=body or {},
            beats_asked=beats_asked,
            steady_tol=steady_tol,
        )

    def as_dict(self) -> dict:
        out = {"valve": self.valve, "status": self.status, "status_detail": self.status_detail,
               "beats": self.beats, "beat_to_beat_change": self.beat_to_beat_change,
               "at_steady_state": self.at_steady_state}
        out.update(self.body)
        out.update(self.summary.to_dict())
        out.update(self.echo.to_dict())
        out.update(self.counters)
        return out


def simulate(  # noqa: PLR0913 (the options of popsim simulate, by name)
        valve: str = DEFAULT_VALVE, case: int = 1, area_cm2: float | None = None,
        beats: int = 10, method: str = METHOD_NAMES[0], dt: float | None = None,
        rtol: float | None = None, atol: float | None = None, parameter_set: str = "default",
        sets: dict[str, float] | None = None, waveform: bool = False,
        parameters: np.ndarray | None = None, steady: bool = False,
        steady_tol: float = STEADY_TOL, max_beats: int = STEADY_MAX_BEATS,
) -> SimulationResult:
    """Simulate one patient from the paper's start and summarise the last beat.

    By default this is the paper's protocol: exactly ``beats`` beats at rtol 1e-4, atol 1e-6.
    With ``steady`` the patient runs as a cohort row does: at the cohort's tolerances (rtol
    1e-5, atol 1e-7) from 2 beats on until the beat-to-beat change of the summary is below
    ``steady_tol``, at most ``max_beats`` (status not_converged if it is still above).
    ``parameters`` (a full parameter vector) replaces case, area, parameter_set and sets.
    With ``waveform`` the result carries the last beat's pressures, flows, volumes, angles,
    area ratios, Reynolds numbers and loss coefficients at every accepted step."""
    code = valve_model_code(valve)
    if steady:
        if not 0 < steady_tol < 1:
            raise InputError("steady_tol", "in (0, 1)", steady_tol)
        beats_min, beats_max, tol = MIN_BEATS, check_beats(max_beats, "max_beats"), steady_tol
        rtol, atol = (COHORT_RTOL if rtol is None else rtol), (COHORT_ATOL if atol is None
                                                               else atol)
    else:
        beats_min = beats_max = check_beats(beats)
        tol = 0.0
        rtol, atol = (PAPER_RTOL if rtol is None else rtol), (PAPER_ATOL if atol is None
                                                              else atol)
    settings = SolverSettings(method=method, rtol=rtol, atol=atol, dt=dt)
    if parameters is None:
        vector = patient_vector(case, area_cm2, parameter_set, sets)
    else:
        vector = parameter_vector(parameters)
    if waveform:
        out = run_member_with_waveform(vector, code, settings, beats_max, steady_tol=tol,
                                       beats_min=beats_min)
    else:
        out = run_cohort(vector[:, None], code, settings, beats_min, beats_max, tol)
    return SimulationResult.from_run(out, valve, vector, code, beats_max, tol, waveform)


def waveform_columns() -> list[str]:
    """The observables' columns: the right-hand-side outputs (popsim.model.tables.RHS_OUTPUTS), then
    per valve the nozzle law's loss terms and the jet velocity (kernels/waveform_observables.py)."""
    assert len(OBSERVED_PER_VALVE) == N_PER_VALVE
    return [*RHS_OUTPUT_NAMES, *(f"{row.name}_{v}" for v in VALVES for row in OBSERVED_PER_VALVE)]


def waveform_frame(wave: np.ndarray, vector: np.ndarray, code: int) -> pd.DataFrame:
    """The recorded beat as a table: one row per accepted point, every observable a column
    (popsim.model.tables.WAVEFORM: angles in degrees), units in ``attrs["units"]``."""
    n = wave.shape[0]
    obs = np.empty((n, len(waveform_columns())))
    observe_rows(wave, n, np.ascontiguousarray(vector), code, obs)
    frame = {"time_s": wave[:, 0]}
    for j, name in enumerate(layout.STATE_NAMES):
        column = wave[:, 1 + j]
        if STATE_UNITS[name] == RADIANS:
            column = np.degrees(column)
        frame[name] = column
    for j, name in enumerate(waveform_columns()):
        if name.startswith("forward"):
            continue
        frame[name] = obs[:, j]
    for v, name in enumerate(VALVES):
        frame[f"held_{name}"] = wave[:, 1 + layout.N_STATES + v].astype(np.int8)
    assert list(frame) == list(WAVEFORM_NAMES), "waveform columns differ from the table's"
    return with_units(pd.DataFrame(frame), WAVEFORM_UNITS)


def write_waveform(result, path: Path) -> None:
    """The last beat of a simulation as Parquet: one row per accepted point."""
    frame = result.waveform
    table = pa.Table.from_pandas(frame, preserve_index=False)
    units = {name: WAVEFORM_UNITS.get(name, "") for name in frame.columns}
    meta = popsim_metadata({"units": units, "valve": result.valve,
                            "summary": result.summary.to_dict()})
    write_table_atomically(with_metadata(table, meta), path)
