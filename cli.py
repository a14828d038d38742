"""popsim's command line (typer). Parses and validates, calls popsim, reports."""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import traceback
import warnings
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from popsim.valve_models import VALVE_MODEL_TABLE

try:  # typer >= 0.20 carries its own copy of click
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - older typer on the public click
    from click import exceptions as click_exceptions

NO_ARGS_IS_HELP = getattr(click_exceptions, "NoArgsIsHelpError",
                          getattr(click_exceptions, "NoArgsIsHelp", None))

VALVE_NAMES = ", ".join(model.name for model in VALVE_MODEL_TABLE)
VALVE_HELP = "Valve model: " + "; ".join(f"{model.name}, {model.description}"
                                         for model in VALVE_MODEL_TABLE) + "."

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="popsim: population simulator of aortic stenosis (Laubscher, Liebenberg & Herbst "
         f"2022 closed-loop model, valve models {VALVE_NAMES}).",
)

OPTION_FIELDS = {"valve", "case", "area", "beats", "method", "dt", "rtol", "atol",
                 "parameter-set", "set", "waveform", "member", "n", "grade", "seed", "spec",
                 "out", "resume", "threads", "steady-tol", "max-beats", "start", "chunk-size",
                 "areas", "by", "samples", "parameters", "scheduler", "address", "workers",
                 "color-by", "json"}
ARGUMENT_FIELDS = {"RESULTS": "RESULTS", "kind": "KIND"}  # positional: named without dashes
DEBUG_VARIABLE = "POPSIM_DEBUG"  # set (to anything but 0) to see tracebacks
TABLE_SUFFIXES = (".parquet", ".csv")
_debug = os.environ.get(DEBUG_VARIABLE, "0") not in ("", "0")


def _parse_sets(pairs: list[str]) -> dict[str, float]:
    from popsim.errors import InputError
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep:
            raise InputError("set", "NAME=VALUE", pair)
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise InputError("set", f"NAME=VALUE with a number for {name.strip()}", pair)
    return out


def _write_table(frame, out: Path) -> None:
    """A small result table as Parquet or CSV, by the suffix of ``out`` (TABLE_SUFFIXES)."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv
    from popsim.io import atomic_path, write_table_atomically
    table = pa.Table.from_pandas(frame, preserve_index=False)
    if out.suffix.lower() == ".csv":
        with atomic_path(out) as tmp:
            pa_csv.write_csv(table, tmp)
    else:
        write_table_atomically(table, out)


def _check_table_target(out: Path) -> None:
    """A summary table's path: .parquet or .csv, writable, not someone else's file."""
    from popsim.outputs import check_output_path, check_parquet_target
    check_output_path(out, "out", TABLE_SUFFIXES)
    if out.suffix.lower() == ".parquet":
        check_parquet_target(out)


def _finite_or_none(value):
    """JSON has no NaN or infinity: such a number is null."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _format_value(value: float) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "-"
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.0f}"


@app.callback()
def _popsim(debug: bool = typer.Option(False, "--debug", help="Show the traceback of an "
                                       f"error (or set {DEBUG_VARIABLE}=1).")) -> None:
    """popsim: population simulator of aortic stenosis."""
    global _debug
    _debug = _debug or debug


@app.command()
def simulate(
    valve: str = typer.Option("M3", help=VALVE_HELP),
    case: int = typer.Option(1, help="Stenosis case of the paper's Table cases: 1 none, "
                             "2 moderate, 3 severe, 4 very severe, 5 critical."),
    area: Optional[float] = typer.Option(None, help="Aortic opening area A_base*Ar_max in cm2, "
                                         "in (0, A_base] (4.79 cm2 for the 24.7 mm valve); "
                                         "replaces the case's stenosis."),
    beats: int = typer.Option(10, help="Beats to simulate from the paper's start (2 to "
                              "10,000); the last one is summarised."),
    method: str = typer.Option("tsit5", help="tsit5 (adaptive Tsitouras 5/4) or rk4 "
                               "(fixed-step classic Runge-Kutta)."),
    dt: Optional[float] = typer.Option(None, help="Fixed step of rk4 in s, in (0, 0.1] "
                                       "(default 1e-4 s); ignored by tsit5."),
    rtol: float = typer.Option(1e-4, help="Relative tolerance of tsit5, in [1e-12, 0.1]."),
    atol: float = typer.Option(1e-6, help="Absolute tolerance of tsit5, in [1e-14, 1], in "
                               "the units "
                               "of each state (mL, mmHg, mL/s, rad, rad/s)."),
    parameter_set: str = typer.Option("default", help="default (atrial elastances 0.25/0.15 "
                                      "mmHg/mL, MODEL.md) or as_printed (Table heart_table_a "
                                      "as printed)."),
    set_: list[str] = typer.Option([], "--set", help="NAME=VALUE: fix one model parameter "
                                   "(names and units: popsim.parameters); repeatable."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of a "
                                 "table."),
    waveform: Optional[Path] = typer.Option(None, help="Write the last beat's pressures [mmHg], "
                                            "flows [mL/s], volumes [mL], angles [deg], area "
                                            "ratios, Reynolds numbers and M3 loss coefficients "
                                            "against time [s] to this Parquet file."),
    member: Optional[str] = typer.Option(None, help="FILE.parquet:ROW: re-simulate one member "
                                         "of a cohort file or Dask dataset directory (row "
                                         "number from 0) with its "
                                         "parameters, start and solver settings; the other "
                                         "model options are then ignored."),
):
    """Simulate the paper's patient (or one cohort member) and print its last beat."""
    from popsim.simulation import simulate as run
    from popsim.results import column_units
    from popsim.tables import COUNTER_DEFINITIONS, SUMMARY_UNITS
    units = column_units()

    if waveform is not None:
        from popsim.outputs import check_parquet_target
        check_parquet_target(waveform, "waveform")
    if member is not None:
        from popsim.member import simulate_member_row
        result = simulate_member_row(member, waveform=waveform is not None)
        case, area, beats = None, None, result.beats_asked
    else:
        result = run(valve=valve, case=case, area_cm2=area, beats=beats, method=method, dt=dt,
                     rtol=rtol, atol=atol, parameter_set=parameter_set,
                     overrides=_parse_sets(set_), waveform=waveform is not None)
    if waveform is not None:
        from popsim.io import write_waveform
        write_waveform(result, waveform)
    record = result.as_dict()
    record["case"] = case if area is None else None
    record["area_cm2"] = area
    if member is not None:
        record["member"] = member
    if as_json:
        print(json.dumps({k: _finite_or_none(v) for k, v in record.items()}, allow_nan=False))
        return
    if member is not None:
        title = f"popsim {result.valve}, cohort member {member}"
    else:
        title = f"popsim {result.valve}, " + (f"case {case}" if area is None
                                             else f"aortic opening {area:g} cm2")
    print(f"{title}: beat {result.beats} of {beats}, status {result.status}"
          + (f" ({result.status_detail})" if result.status_detail else ""))
    echo = result.echo
    width = max(map(len, [*result.summary, *echo])) + 2
    for name, value in result.summary.items():
        print(f"  {name:<{width}}{_format_value(value):>12}  {SUMMARY_UNITS[name]}")
    print("  clinical measures (popsim/echo.py; indexed ones need a cohort member's body size):")
    for name, value in {**result.body, **echo}.items():
        text = _format_value(value) if isinstance(value, float) else str(value)
        print(f"  {name:<{width}}{text:>12}  {units[name]}")
    for name, value in result.counters.items():
        print(f"  {name:<{width}}{value:>12}  ({COUNTER_DEFINITIONS[name]})")
    print(f"  {'beat_to_beat_change':<{width}}{_format_value(result.beat_to_beat_change):>12}"
          "  (largest relative change of the summary from the beat before)")
    if waveform is not None:
        print(f"waveform of the last beat: {waveform}")


@app.command()
def cohort(
    n: int = typer.Option(10_000, help="Members per grade (>= 1)."),
    grade: Optional[str] = typer.Option(None, help="Stenosis grade by aortic opening area "
                                        "A_base*Ar_max: none (Ar_max = 1), mild [1.5, 2.0), "
                                        "moderate [1.0, 1.5), severe [0.6, 1.0), critical "
                                        "[0.3, 0.6) cm2, or all (every grade, one table). "
                                        "Default severe."),
    case: Optional[int] = typer.Option(None, help="Instead of --grade: the paper's stenosis "
                                       "case 1..5 for every member."),
    valve: str = typer.Option("M3", help=VALVE_HELP),
    seed: int = typer.Option(0, help="Seed of numpy.random.default_rng: the same seed and n "
                             "give the same rows, whatever the threads or chunks."),
    spec: Optional[Path] = typer.Option(None, help="Cohort definition (TOML); default: the "
                                        "adult aortic-stenosis cohort of "
                                        "cohorts/adult_aortic_stenosis.toml."),
    set_: list[str] = typer.Option([], "--set", help="NAME=VALUE: fix one parameter for every "
                                   "member (popsim parameters lists them; not the aortic "
                                   "opening, which the grade sets); repeatable."),
    out: Optional[Path] = typer.Option(None, help="Output Parquet file (default GRADE.parquet, "
                                       "case-N.parquet or all.parquet); with --scheduler dask "
                                       "a Parquet dataset directory of that name."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted run of the "
                                "same request: only the missing chunks are computed."),
    threads: Optional[int] = typer.Option(None, help="Threads (default: all cores); with "
                                          "--scheduler dask, Numba threads per partition on "
                                          "each worker (default: the worker's threads)."),
    steady_tol: float = typer.Option(1e-3, help="Steady state: largest beat-to-beat relative "
                                     "change of the summary, in (0, 1)."),
    max_beats: int = typer.Option(30, help="Beats at most (up to 10,000); a member still "
                                  "above --steady-tol then is written with status "
                                  "not_converged."),
    rtol: float = typer.Option(1e-5, help="Relative tolerance of tsit5, in [1e-12, 0.1]. The "
                               "cohort default is below the paper's 1e-4, where the beat summaries "
                               "carry up to 0.5% of noise from beat to beat: more than the "
                               "steady-state tolerance."),
    atol: float = typer.Option(1e-7, help="Absolute tolerance of tsit5, in [1e-14, 1]."),
    start: str = typer.Option("fitted", help="fitted (each member's limit cycle predicted from "
                              "256 pilot members of its group), limit-cycle (the nominal "
                              "patient's periodic state, rescaled to each member's blood "
                              "volume) or paper (the paper's start)."),
    chunk_size: int = typer.Option(250, help="Members per kernel call and per row group; with "
                                   "--scheduler dask, per partition (one task, one file)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress output."),
    scheduler: str = typer.Option("local", help="local (this process) or dask (partitions on "
                                  "a Dask cluster; docs/distributed.md)."),
    address: Optional[str] = typer.Option(None, help="With --scheduler dask: the scheduler of "
                                          "an existing cluster, tcp://HOST:PORT (default: a "
                                          "local cluster of --workers processes)."),
    workers: Optional[int] = typer.Option(None, help="With --scheduler dask and no --address: "
                                          "worker processes of the local cluster (default: "
                                          "one per core)."),
):
    """Simulate a virtual cohort to steady state: one Parquet row per member."""
    if grade is None and case is None:
        grade = "severe"
    if out is None:
        out = Path(f"{grade}.parquet" if grade is not None else f"case-{case}.parquet")
    _run_request(dict(n=n, grade=grade, case=case), valve, seed, spec, set_, out, resume,
                 threads, steady_tol, max_beats, rtol, atol, start, chunk_size, quiet,
                 scheduler, address, workers)


def _run_request(kind, valve, seed, spec, set_, out, resume, threads, steady_tol, max_beats,
                 rtol, atol, start, chunk_size, quiet, scheduler="local", address=None,
                 workers=None):
    from popsim.cohorts.spec import load_spec
    from popsim.cohort import CohortRequest, Progress, set_threads
    from popsim.distributed import check_options
    from popsim.engine import SolverSettings
    from popsim.errors import InputError
    from popsim.runner import run_to_parquet

    if out.suffix != ".parquet":
        raise InputError("out", "a path ending in .parquet", str(out))
    check_options(scheduler, address, workers, threads)
    request = CohortRequest(
        valve=valve, seed=seed, spec=load_spec(spec), sets=_parse_sets(set_),
        settings=SolverSettings(rtol=rtol, atol=atol), steady_tol=steady_tol,
        max_beats=max_beats, start=start, chunk_size=chunk_size, **kind)
    if scheduler == "dask":
        from popsim.distributed import prepare_dask_run
        members = prepare_dask_run(request, out, resume)
    else:
        from popsim.runner import prepare_run
        used = set_threads(threads)
        members = prepare_run(request, out, resume)
    progress = Progress(request.size, quiet=quiet, tty=sys.stderr.isatty(),
                        write=lambda text: (sys.stderr.write(text), sys.stderr.flush()))
    command = " ".join(["popsim", *sys.argv[1:]])
    about = f"popsim: {request.size} members ({', '.join(request.groups)}), valve " \
        f"{request.valve.upper()}, seed {seed}"
    try:
        if scheduler == "dask":
            from popsim.distributed import describe_cluster, open_client, run_on_dask
            with open_client(address, workers) as client:
                if not quiet:
                    print(f"{about}, {describe_cluster(client)} -> {out}/", file=sys.stderr)
                run_on_dask(request, out, client, resume=resume, progress=progress,
                            command=command, threads=threads, members=members)
        else:
            if not quiet:
                print(f"{about}, {used} threads -> {out}", file=sys.stderr)
            run_to_parquet(request, out, resume=resume, progress=progress, command=command,
                           members=members)
    except KeyboardInterrupt:
        what = "partitions" if scheduler == "dask" else "chunks"
        print(f"\ninterrupted: the finished {what} are kept in {out}.parts; rerun the same "
              "command with --resume to complete it", file=sys.stderr)
        sys.exit(130)
    if not quiet:
        print(f"wrote {out}" + ("/ (a Parquet dataset)" if scheduler == "dask" else ""),
              file=sys.stderr)


def _parse_areas(text: str) -> tuple[float, ...]:
    from popsim.cohort import AREAS_LIMIT
    from popsim.errors import InputError
    try:
        if ":" in text:
            low, high, count = text.split(":")
            if not 1 <= int(count) <= AREAS_LIMIT:
                raise InputError("areas", f"LOW:HIGH:COUNT with COUNT in [1, {AREAS_LIMIT}]",
                                 text)
            return tuple(float(a) for a in np.round(np.linspace(float(low), float(high),
                                                                int(count)), 6))
        areas = tuple(float(a) for a in text.split(","))
    except ValueError:
        raise InputError("areas", "LOW:HIGH:COUNT or a comma list of areas in cm2", text) \
            from None
    if len(areas) > AREAS_LIMIT:
        raise InputError("areas", f"at most {AREAS_LIMIT} areas", f"{len(areas)} areas")
    return areas


@app.command()
def sweep(
    areas: str = typer.Option("0.4:2.0:17", help="Aortic opening areas in cm2: LOW:HIGH:COUNT "
                              "(evenly spaced) or a comma list."),
    n: int = typer.Option(200, help="Members (the same patients at every area)."),
    valve: str = typer.Option("M3", help=VALVE_HELP),
    seed: int = typer.Option(0, help="Seed of numpy.random.default_rng."),
    spec: Optional[Path] = typer.Option(None, help="Cohort definition (TOML)."),
    set_: list[str] = typer.Option([], "--set", help="NAME=VALUE for every member."),
    out: Path = typer.Option(Path("sweep.parquet"), help="Output Parquet file."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted sweep."),
    threads: Optional[int] = typer.Option(None, help="Threads (default: all cores)."),
    steady_tol: float = typer.Option(1e-3, help="Steady-state tolerance, in (0, 1)."),
    max_beats: int = typer.Option(30, help="Beats at most."),
    rtol: float = typer.Option(1e-5, help="Relative tolerance of tsit5."),
    atol: float = typer.Option(1e-7, help="Absolute tolerance of tsit5."),
    start: str = typer.Option("fitted", help="fitted, limit-cycle or paper (see cohort)."),
    chunk_size: int = typer.Option(250, help="Members per kernel call and row group; with "
                                   "--scheduler dask, per partition."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress output."),
    scheduler: str = typer.Option("local", help="local or dask (docs/distributed.md)."),
    address: Optional[str] = typer.Option(None, help="With --scheduler dask: an existing "
                                          "cluster's scheduler, tcp://HOST:PORT."),
    workers: Optional[int] = typer.Option(None, help="With --scheduler dask and no --address: "
                                          "local worker processes (default: one per core)."),
):
    """One cohort at a grid of aortic opening areas: one table, the area a column."""
    _run_request(dict(n=n, grade=None, areas=_parse_areas(areas)), valve, seed, spec, set_,
                 out, resume, threads, steady_tol, max_beats, rtol, atol, start, chunk_size,
                 quiet, scheduler, address, workers)


@app.command()
def analyze(
    results: Path = typer.Argument(..., help="A cohort or sweep Parquet file."),
    by: Optional[str] = typer.Option(None, help="Group by this column (default: grade, or "
                                     "area_cm2 for a sweep)."),
    out: Optional[Path] = typer.Option(None, help="Summary table, .parquet or .csv (default "
                                       "RESULTS-summary.parquet)."),
):
    """Per grade or area: median, IQR and 5-95% of the catheter and Doppler mean gradients, peak
    gradient, Doppler peak velocity, stroke volume and its index, LVEF, cardiac output and LV
    systolic pressure, the ejection time beside the one the timing law's regression predicts
    for the members' heart rates; the share whose grades by area, gradient and velocity
    disagree; and, for valves severe by area, the share of each flow-gradient class."""
    from popsim.analysis import describe, format_table, read_results

    out = out or results.with_name(results.stem + "-summary.parquet")
    _check_table_target(out)
    frame = read_results(results, ["status"])
    summary = describe(frame, by)
    print(format_table(summary))
    _write_table(summary, out)
    print(f"wrote {out}")


@app.command()
def sensitivity(
    area: Optional[float] = typer.Option(None, help="Aortic opening area in cm2."),
    grade: Optional[str] = typer.Option(None, help="Or a grade: its band's middle area."),
    case: Optional[int] = typer.Option(None, help="Or the paper's case 1..5."),
    samples: int = typer.Option(64, help="Saltelli base samples N, a power of two; the model "
                                "runs N (D + 2) members for D parameters."),
    parameters: Optional[str] = typer.Option(None, help="Comma list of the definition's "
                                             "parameters to study (default: all it varies)."),
    valve: str = typer.Option("M3", help=VALVE_HELP),
    seed: int = typer.Option(0, help="Seed of the Sobol sequence's scrambling and bootstrap."),
    spec: Optional[Path] = typer.Option(None, help="Cohort definition (TOML): the parameters "
                                        "and their ranges."),
    set_: list[str] = typer.Option([], "--set", help="NAME=VALUE for every member."),
    out: Path = typer.Option(Path("sobol.parquet"), help="Indices, .parquet or .csv."),
    threads: Optional[int] = typer.Option(None, help="Threads (default: all cores)."),
):
    """Sobol first-order and total indices (SALib) of mean gradient and peak velocity."""
    from popsim.cohorts.grades import band_midpoint, check_grade
    from popsim.cohorts.spec import load_spec
    from popsim.cohort import CohortRequest, set_threads
    from popsim.errors import InputError
    from popsim.sensitivity import cohort_evaluator, problem_from_spec, sobol_indices

    given = [x is not None for x in (area, grade, case)]
    if sum(given) != 1:
        raise InputError("area", "given, or --grade or --case instead (exactly one)")
    if area is not None and not 0 < area <= 5.0:
        raise InputError("area", "in (0, 5] cm2", area)
    _check_table_target(out)
    if grade is not None:
        check_grade(grade)
        if grade == "all" or band_midpoint(grade) is None:
            raise InputError("grade", "one stenosed grade (mild, moderate, severe, critical)",
                             grade)
        area = band_midpoint(grade)
    kind = dict(grade=None, areas=(area,)) if area is not None else dict(case=case, grade=None)
    request = CohortRequest(n=1, valve=valve, seed=seed, spec=load_spec(spec),
                            sets=_parse_sets(set_), **kind)
    set_threads(threads)
    names = parameters.split(",") if parameters else None
    problem = problem_from_spec(request.spec, names)
    indices = sobol_indices(problem, cohort_evaluator(request, problem), samples, seed)
    print(indices.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    _write_table(indices, out)
    print(f"wrote {out}")


@app.command()
def plot(
    kind: str = typer.Argument(..., help="gradient-area, distributions, waveforms or sobol."),
    results: Optional[Path] = typer.Argument(None, help="Results file: a cohort or sweep "
                                             "(gradient-area, distributions) or the output of "
                                             "popsim sensitivity (sobol)."),
    out: Optional[Path] = typer.Option(None, help="Image file, .png or .svg (default "
                                       "KIND.png)."),
    valve: str = typer.Option("M3", help="waveforms: valve model."),
    case: int = typer.Option(1, help="waveforms: the paper's case."),
    member: Optional[str] = typer.Option(None, help="waveforms: FILE.parquet:ROW of a cohort "
                                         "instead of the paper's case."),
    color_by: Optional[str] = typer.Option(None, help="gradient-area: colour the members by "
                                           "this column of strings, e.g. "
                                           "flow_gradient_class."),
):
    """Figures with units: gradient against area with the population band and guideline
    thresholds, per-grade distributions, PV loop and waveforms, Sobol indices."""
    from popsim import plots
    from popsim.analysis import read_results
    from popsim.errors import InputError
    from popsim.outputs import check_output_path

    kinds = ("gradient-area", "distributions", "waveforms", "sobol")
    if kind not in kinds:
        raise InputError("kind", "one of " + ", ".join(kinds), kind)
    out = out or Path(f"{kind}.png")
    check_output_path(out, "out", plots.FORMATS)
    if kind in ("gradient-area", "distributions", "sobol") and results is None:
        raise InputError("RESULTS", f"a results file for {kind}")
    if kind == "gradient-area":
        frame = read_results(results, ["status", "area_cm2", "ao_mean_gradient_mmhg",
                                       "ao_peak_velocity_m_s"])
        if color_by is not None and color_by not in frame.columns:
            raise InputError("color-by", "a column of the results table", color_by)
        plots.gradient_vs_area(frame, out, color_by=color_by)
    elif kind == "distributions":
        frame = read_results(results, ["status", "grade", "ao_mean_gradient_mmhg",
                                       "ao_peak_velocity_m_s", "stroke_volume_ml",
                                       "cardiac_output_l_min"])
        plots.distributions(frame, out)
    elif kind == "sobol":
        plots.sobol_bars(read_results(results, ["output", "parameter", "S1", "ST"]), out)
    elif kind == "waveforms":
        if member is not None:
            from popsim.member import simulate_member_row
            result, title = simulate_member_row(member, waveform=True), f"cohort member {member}"
        else:
            from popsim.simulation import simulate as run
            result = run(valve=valve, case=case, waveform=True)
            title = f"{valve.upper()}, case {case}"
        plots.waveforms(result.waveform, out, f"popsim {title}: last beat")
    print(f"wrote {out}")


@app.command()
def parameters() -> None:
    """List the model's parameters: name, nominal value, unit, allowed range and what each is
    (the names --set and a cohort definition take)."""
    from popsim.parameters import PARAMETER_TABLE
    width = max(len(p.name) for p in PARAMETER_TABLE) + 2
    for p in PARAMETER_TABLE:
        print(f"{p.name:<{width}}{p.value:>10g}  {p.range_text:<28}{p.description}")


@app.command()
def bench(
    quick: bool = typer.Option(False, "--quick", help="Two members and a short tolerance "
                               "ladder (about a minute)."),
    as_json: Optional[Path] = typer.Option(None, "--json", help="Also write the results as "
                                           "JSON to this file."),
):
    """popsim against scipy's solve_ivp (RK45, LSODA) and, where it is installed, numbalsoda
    (DOP853, LSODA; valve model 1 only, it has no events) on the same model and members, in
    one process: error against a tight reference, time per member, evaluations, steps, and the
    ratio at matched accuracy."""
    import json as json_module
    from popsim.bench.comparison import matched_text, run_benchmark

    import importlib.util

    from popsim.errors import RunFailed
    if importlib.util.find_spec("scipy") is None:
        raise RunFailed("popsim bench compares popsim with scipy's solve_ivp, and scipy is not "
                        'installed: pip install scipy (or pip install ".[test]")')
    if as_json is not None:
        from popsim.outputs import check_output_path
        check_output_path(as_json, "json", (".json",))
    print("popsim bench" + (" --quick" if quick else "") + ": 10 beats per member, compile "
          "time excluded (every method runs once first)")
    report = run_benchmark(quick=quick)
    print(matched_text(report["matched"]))
    if as_json is not None:
        from popsim.io import atomic_path
        with atomic_path(as_json) as tmp:
            tmp.write_text(json_module.dumps(report, indent=1))
        print(f"wrote {as_json}")


def _fail(message: str, code: int = 2) -> None:
    print(f"popsim: error: {message}", file=sys.stderr)
    sys.exit(code)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """popsim's own warnings as one line each; the rest of the libraries' stay quiet unless
    --debug is given."""
    from popsim.errors import PopsimWarning
    if issubclass(category, PopsimWarning):
        print(f"popsim: warning: {message}", file=sys.stderr)
    elif _debug:
        print(warnings.formatwarning(message, category, filename, lineno, line),
              file=sys.stderr, end="")


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _field_name(field: str) -> str:
    if field in ARGUMENT_FIELDS:
        return ARGUMENT_FIELDS[field]
    return f"--{field}" if field in OPTION_FIELDS else field


def main(argv: list[str] | None = None) -> None:
    """Console entry point: bad input ends in one line and exit code 2, a run that cannot give
    its result in one line and exit code 1, Ctrl-C in exit code 130; --debug (or POPSIM_DEBUG=1)
    shows the traceback of anything unexpected."""
    from popsim.errors import InputError, RunFailed

    global _debug
    _debug = os.environ.get(DEBUG_VARIABLE, "0") not in ("", "0")
    command = typer.main.get_command(app)
    previous = warnings.showwarning
    warnings.showwarning = _show_warning
    if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:  # a kill ends as Ctrl-C does:
        signal.signal(signal.SIGTERM, _interrupt)          # what is saved stays, locks go
    try:
        command.main(args=argv, prog_name="popsim", standalone_mode=False)
    except InputError as err:
        got = "" if err.got is None else f" (got {err.got!r})"
        _fail(f"{_field_name(err.field)} must be {err.allowed}{got}")
    except click_exceptions.UsageError as err:
        if NO_ARGS_IS_HELP is not None and isinstance(err, NO_ARGS_IS_HELP):
            command.main(args=["--help"], prog_name="popsim", standalone_mode=False)
            sys.exit(0)
        _fail(err.format_message().replace("\n", " "))
    except (typer.Abort, KeyboardInterrupt):
        _fail("interrupted", 130)
    except RunFailed as err:
        _fail(str(err), 1)
    except MemoryError:
        if _debug:
            raise
        _fail("out of memory (a smaller --n or --chunk-size needs less)", 1)
    except Exception as err:  # anything else is popsim's fault: one line, the traceback on ask
        if _debug:
            raise
        where = traceback.extract_tb(err.__traceback__)[-1]
        first = str(err).splitlines()[0] if str(err) else ""
        _fail(f"internal error, {type(err).__name__}: {first}"
              f" (at {Path(where.filename).name}:{where.lineno}; {DEBUG_VARIABLE}=1 shows the "
              "traceback)", 1)
    finally:
        warnings.showwarning = previous


if __name__ == "__main__":
    main()
