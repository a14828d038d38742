"""Analyses from Python, as the commands of the same names compute them: a results table's
summary (analyze), Sobol indices (sensitivity), a table as CSV (export), the parameter table
(parameters), the figures (plot) and popsim against scipy (bench).

    import popsim
    severe = popsim.cohort(n=300, grade="severe")
    popsim.analyze(severe)                            # medians, IQRs and shares per grade
    popsim.sensitivity(grade="severe", samples=8)     # S1 and ST of gradient and velocity
    popsim.plot("gradient-area", severe, out="g.png")  # a matplotlib Figure, saved

Each returns its result and writes a file only where ``out`` is given; ``report`` (print, for
example) receives the text the command line prints.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import pandas as pd

from popsim.analysis.summaries import read_results
from popsim.api.schedule import say
from popsim.errors import InputError
from popsim.model.defaults import DEFAULT_VALVE, PLOT_KINDS

Report = Callable[[str], None] | None
# the columns each figure of a results table needs
PLOT_COLUMNS = {
    "gradient-area": ["status", "area_cm2", "ao_mean_gradient_mmhg", "ao_peak_velocity_m_s"],
    "distributions": ["status", "grade", "ao_mean_gradient_mmhg", "ao_peak_velocity_m_s",
                      "stroke_volume_ml", "cardiac_output_l_min"],
    "trial": ["status"], "before-after": ["status"],
    "sobol": ["output", "parameter", "S1", "ST"],
}


def input_paths(*inputs) -> tuple[Path, ...]:
    """The inputs given as paths (an output must not be one of them)."""
    return tuple(Path(i) for i in inputs if isinstance(i, (str, Path)))


def analyze(results, by: str | None = None, *, out: str | Path | None = None,
            overwrite: bool = False, report: Report = None) -> pd.DataFrame:
    """Per grade or area (or ``by`` a column): median, IQR and 5-95% of the gradients,
    velocities, flows and pressures, the share whose grades disagree and the flow-gradient
    classes (popsim analyze); a trial (popsim implant) per prosthesis and size. ``results``:
    a path or a DataFrame; ``out``: a .parquet or .csv file for the summary."""
    from popsim.analysis.summaries import describe, format_table, unweighted_groups
    from popsim.io.columns import is_trial_table
    from popsim.io.outputs import check_table_target, write_result_table

    if out is not None:
        out = check_table_target(out, input_paths(results), overwrite)
    frame = read_results(results, ["status"])
    if is_trial_table(frame):
        from popsim.prosthesis.report import describe_trial, format_trial
        if by is not None:
            raise InputError("by", "left out for a trial, which is reported per prosthesis "
                             "and size", by)
        summary = describe_trial(frame)
        say(report, format_trial(summary))
    else:
        summary = describe(frame, by)
        say(report, format_table(summary))
        for group in unweighted_groups(frame, by):
            say(report, f"{group}: no weight (the calibration gave every member weight 0), "
                 "so no weighted statistic")
    if out is not None:
        write_result_table(summary, out)
    return summary


def sensitivity(area: float | None = None, grade: str | None = None, case: int | None = None,
                *, valve: str = DEFAULT_VALVE, spec=None, sets: dict | None = None,
                samples: int = 64, parameters=None, seed: int = 0,
                out: str | Path | None = None, overwrite: bool = False,
                threads: int | None = None, device: str = "cpu", progress: bool = False,
                announce: Report = None, report: Report = None) -> pd.DataFrame:
    """Sobol first-order and total indices (SALib) of mean gradient and peak velocity to each
    parameter the definition varies (or those of ``parameters``), at an opening ``area``
    [cm2], a stenosed ``grade``'s middle area or the paper's ``case`` (exactly one), from
    ``samples`` base samples N (a power of two; N (D + 2) runs); with 95% intervals."""
    from popsim.analysis.sobol import (
        check_base_samples, cohort_evaluator, describe_indices, problem_from_spec, run_count,
        sobol_indices,
    )
    from popsim.io.outputs import check_table_target, write_result_table
    from popsim.progress import Progress
    from popsim.virtual_cohort.batches import set_threads

    request, where = sensitivity_request(area, grade, case, valve, spec, sets, seed, device)
    if out is not None:
        out = check_table_target(out, overwrite=overwrite)
    set_threads(threads)
    if isinstance(parameters, str):
        parameters = parameters.split(",")
    problem = problem_from_spec(request.spec, list(parameters) if parameters else None,
                                tuple(request.sets))
    check_base_samples(samples)
    runs = run_count(problem, samples)
    say(announce, f"popsim sensitivity: {where}, valve {request.valve.upper()}, N = {samples} "
         f"base samples x (D = {problem['num_vars']} parameters + 2) = {runs} runs, seed {seed}")
    shown = Progress(runs, quiet=not progress)
    try:
        indices = sobol_indices(problem, cohort_evaluator(request, problem, progress=shown),
                                samples, seed)
    finally:
        shown.close()
    table = describe_indices(indices, problem, request, samples, seed)
    columns = ["output", "parameter", "S1", "S1_conf", "ST", "ST_conf", "low", "high"]
    say(report, table[columns].to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    if out is not None:
        write_result_table(table, out)
    return table


def sensitivity_request(area, grade, case, valve, spec, sets, seed, device):
    """The one-group request of a sensitivity analysis (its opening: an area, a grade's
    middle area or a paper case) and the words that say where it is."""
    from popsim.cohorts.grades import band_midpoint
    from popsim.cohorts.spec import load_spec
    from popsim.model.cases import check_opening_area
    from popsim.virtual_cohort.request import CohortRequest, cohort_settings
    if sum(x is not None for x in (area, grade, case)) != 1:
        raise InputError("area", "given, or a grade or a case instead (exactly one)")
    if area is not None:
        check_opening_area(area, "area", "")
    where = f"case {case}"
    if grade is not None:
        if grade == "all" or band_midpoint(grade) is None:
            raise InputError("grade", "one stenosed grade (mild, moderate, severe, critical)",
                             grade)
        area = band_midpoint(grade)
        where = f"area {area:g} cm2 (the middle of the {grade} band)"
    elif area is not None:
        where = f"area {area:g} cm2"
    if sets is not None and not isinstance(sets, dict):
        raise InputError("sets", "a dict of parameter names and values", type(sets).__name__)
    groups = dict(grade=None, areas=(area,)) if area is not None else dict(case=case, grade=None)
    request = CohortRequest(n=1, valve=valve, seed=seed, spec=load_spec(spec),
                            sets=dict(sets or {}), settings=cohort_settings(device), **groups)
    return request, where


def export(results, out: str | Path | None = None, *, overwrite: bool = False,
           report: Report = None) -> Path:
    """A popsim table (a file, a Dask run's dataset directory) as CSV: one header line,
    categories as their names, NaN as an empty field. ``out``: default ``results`` with .csv.
    Returns the CSV's path."""
    from popsim.io.files import write_csv_atomically
    from popsim.io.guard import check_not_an_input, check_output_path
    from popsim.io.outputs import default_output, writing
    from popsim.io.read import read_table

    out = Path(out) if out is not None else default_output(results, ".csv", "results")
    check_not_an_input(out, input_paths(results))
    check_output_path(out, "out", (".csv",), overwrite=overwrite)
    table = read_table(results, "results")
    with writing(out):
        write_csv_atomically(table, out)
    say(report, f"wrote {out} ({table.num_rows} rows, {table.num_columns} columns)")
    return out


def parameters() -> pd.DataFrame:
    """Every model parameter: name, nominal value, unit, allowed range (low, high, whether low
    is allowed, as text), meaning and source: the names ``sets`` and definitions take."""
    from popsim.model.parameters import PARAMETER_TABLE
    return pd.DataFrame([{"name": p.name, "value": p.value, "unit": p.unit, "low": p.low,
                          "high": p.high, "low_inclusive": p.low_inclusive,
                          "range": p.range_text, "description": p.description,
                          "source": p.source} for p in PARAMETER_TABLE])


def plot(kind: str, results=None, *, out: str | Path | None = None, overwrite: bool = False,
         color_by: str | None = None, by: str | None = None, valve: str = DEFAULT_VALVE,
         case: int = 1, member: str | None = None, xlim: tuple[float, float] | None = None):
    """A figure (matplotlib Figure) of ``kind``: gradient-area, distributions or sobol of a
    results table (a path or a DataFrame), a trial's (trial, before-after), or waveforms of
    the paper's ``case`` or of a cohort ``member`` (FILE.parquet:ROW); saved where ``out`` is
    given (.png, .svg, .pdf). ``xlim``: gradient-area's x axis (low, high) in cm² (default: a
    graded cohort's stenotic range, a sweep's areas)."""
    from popsim.io.outputs import check_figure_target, writing
    from popsim.plots import figures as plots

    if kind not in PLOT_KINDS:
        raise InputError("kind", "one of " + ", ".join(PLOT_KINDS), kind)
    if out is not None:
        out = check_figure_target(out, input_paths(results), overwrite, "out")
    if kind == "waveforms":
        figure = waveform_figure(valve, case, member)
    elif results is None:
        raise InputError("results", f"a results table for {kind}")
    else:
        figure = results_figure(kind, read_results(results, PLOT_COLUMNS[kind]), color_by, by,
                                xlim)
    if out is not None:
        with writing(out):
            plots.save(figure, out)
    return figure


def results_figure(kind: str, frame: pd.DataFrame, color_by: str | None, by: str | None,
                   xlim: tuple[float, float] | None = None):
    """The figure of a results table: gradient-area, distributions, Sobol bars or a trial's."""
    from popsim.plots import figures as plots
    if kind == "gradient-area":
        if color_by is not None and color_by not in frame.columns:
            raise InputError("color_by", "a column of the results table", color_by)
        return plots.gradient_vs_area(frame, color_by=color_by, xlim=xlim)
    if kind == "distributions":
        if by is not None and by not in frame.columns:
            raise InputError("by", "a column of the results table", by)
        return plots.distributions(frame, by=by)
    if kind in ("trial", "before-after"):
        from popsim.plots import trial as trial_plots
        if kind == "trial":
            return trial_plots.residual_gradient(frame, by or "d_base_ao")
        return trial_plots.before_after(frame)
    return plots.sobol_bars(frame)


def waveform_figure(valve: str, case: int, member: str | None):
    """The last beat's PV loop and waveforms of the paper's case, or of a cohort member."""
    from popsim.plots import figures as plots
    if member is not None:
        from popsim.virtual_cohort.saved_member import read_member, simulate_member_row
        row, _ = read_member(member)
        result = simulate_member_row(member, waveform=True)
        title = (f"member {row['member_id']}, {row['grade']}, {row['valve_model']}, aortic "
                 f"valve area {row['area_cm2']:.2f} cm²")
    else:
        from popsim.patient.simulate import simulate as run
        result = run(valve=valve, case=case, waveform=True)
        title = f"{valve}, case {case}"
    return plots.waveforms(result.waveform, f"popsim {title}: last beat")


def bench(quick: bool = False, *, out: str | Path | None = None, overwrite: bool = False,
          report: Report = None) -> dict:
    """popsim against scipy's solve_ivp (RK45, LSODA) and, where installed, numbalsoda, on the
    same model and members at matched accuracy (popsim bench); ``out``: the report as JSON."""
    import importlib.util
    import json

    from popsim.baselines.comparison import matched_text, run_benchmark
    from popsim.errors import RunFailed
    if importlib.util.find_spec("scipy") is None:
        raise RunFailed("popsim bench compares popsim with scipy's solve_ivp, and scipy is not "
                        'installed: pip install scipy (or pip install ".[test]")')
    if out is not None:
        from popsim.io.guard import check_output_path
        out = Path(out)
        check_output_path(out, "out", (".json",), overwrite=overwrite)
    say(report, "popsim bench" + (" --quick" if quick else "") + ": 10 beats per member, "
         "compile time excluded (every method runs once first)")
    result = run_benchmark(quick=quick, log=report or (lambda text: None))
    say(report, matched_text(result["matched"]))
    if out is not None:
        from popsim.io.files import atomic_path
        with atomic_path(out) as tmp:
            tmp.write_text(json.dumps(result, indent=1))
        say(report, f"wrote {out}")
    return result
