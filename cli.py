"""popsim's command line (typer). Parses and validates, calls popsim, reports."""

from __future__ import annotations

import enum
import inspect
import json
import math
import sys
from pathlib import Path
from typing import Optional

import typer

from popsim import console
from popsim._version import __version__
from popsim.console import DEBUG_VARIABLE, run_app, say_interrupted
from popsim.options import (
    ADDRESS_HELP, AREA_HELP, ATOL_HELP, CASE_HELP, COHORT, COHORT_ATOL_TEXT, COHORT_CASE_HELP,
    COHORT_OUT_HELP, COHORT_RTOL_HELP, COHORT_RTOL_TEXT, COHORT_THREADS_HELP, Device,
    GRADE_HELP, Grade, MAX_BEATS_HELP, MEMBER_HELP, MODEL, Method, OUTPUT, PAPER_ATOL_TEXT,
    PAPER_RTOL_TEXT, PARAMETER_SET_HELP, POSTERIOR_MEMBERS_HELP, POSTERIOR_OUT_HELP,
    ParameterSet, PlotKind, RTOL_HELP, SCALE_OUT, SEED_HELP, SOLVER, SPEC_HELP, START_HELP,
    STEADY_HELP, STEPS_HELP, Scheduler, Start, VALVE_NAMES, Valve, WALKERS_HELP, WAVEFORM_HELP,
    WORKERS_HELP, chunk_option, device_option, examples_text, flag, help_text, option,
    overwrite_option, parse_areas, parse_range, parse_sets, set_option, valve_option,
)
from popsim.model import defaults


app = typer.Typer(
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
    context_settings={"help_option_names": ["-h", "--help"]},
    help="popsim: population simulator of aortic stenosis (Laubscher, Liebenberg & Herbst "
         f"2022 closed-loop model, valve models {VALVE_NAMES}). `popsim COMMAND -h` explains "
         "a command.",
)

def command(summary: str, *examples: str, group=None, name: str | None = None):
    """Register a command (on ``group``, default the app): ``summary`` is its line in
    popsim -h, its help its docstring as one paragraph (rich keeps the docstring's line breaks
    otherwise), its epilog the examples."""
    def register(function):
        text = " ".join(inspect.cleandoc(function.__doc__).split())
        return (group or app).command(name, help=help_text(text), short_help=help_text(summary),
                                      epilog=examples_text(*examples))(function)
    return register


def _version(value: bool) -> None:
    if value:
        print(f"popsim {__version__}")
        raise typer.Exit()


def _finite_or_none(value):
    """JSON has no NaN or infinity: such a number is null."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


@app.callback()
def _popsim(
    debug: bool = typer.Option(False, "--debug", metavar="", help="Show the traceback of an "
                               f"error (or set {DEBUG_VARIABLE}=1)."),
    version: bool = typer.Option(False, "--version", metavar="", callback=_version,
                                 is_eager=True, help="Print popsim's version and exit."),
) -> None:
    """popsim: population simulator of aortic stenosis."""
    console.debug = console.debug or debug


@command("One patient (a paper case or a cohort member): its last beat.",
         "popsim simulate --valve M3 --case 4",
         "popsim simulate --area 0.8 --steady",
         "popsim simulate --member severe.parquet:12 --waveform member12.parquet --json")
def simulate(
    valve: Valve = valve_option(),
    case: int = option(1, help=CASE_HELP, panel=MODEL, metavar="1..5"),
    area: Optional[float] = option(None, help=AREA_HELP, panel=MODEL, metavar="CM2"),
    parameter_set: ParameterSet = option("default", help=PARAMETER_SET_HELP, panel=MODEL),
    set_: list[str] = set_option("Fix one model parameter (popsim parameters lists names, "
                                  "units and ranges); repeatable."),
    member: Optional[str] = option(None, help=MEMBER_HELP, panel=MODEL, metavar="FILE:ROW"),
    steady: bool = flag(False, "--steady", STEADY_HELP, SOLVER),
    beats: int = option(10, help="The paper's protocol: beats from the paper's start (2 to "
                         "10,000); the last one is summarised.", panel=SOLVER),
    steady_tol: float = option(defaults.STEADY_TOL, help="With --steady: largest "
                                "beat-to-beat relative change of the summary, in (0, 1).",
                                panel=SOLVER),
    max_beats: int = option(defaults.STEADY_MAX_BEATS, help="With --steady: beats at most (2 "
                            "to 10,000).", panel=SOLVER),
    method: Method = option(defaults.METHOD_NAMES[0], help="tsit5 (adaptive Tsitouras 5/4) "
                             "or rk4 (fixed-step classic Runge-Kutta).", panel=SOLVER),
    dt: Optional[float] = option(None, help="Fixed step of rk4 in s, in (0, 0.1] (default "
                                  "1e-4 s); ignored by tsit5.", panel=SOLVER),
    rtol: Optional[float] = option(None, help=RTOL_HELP + f" Default {PAPER_RTOL_TEXT} "
                                    f"(the paper's), {COHORT_RTOL_TEXT} with --steady.",
                                    panel=SOLVER),
    atol: Optional[float] = option(None, help=ATOL_HELP + f" Default {PAPER_ATOL_TEXT}, "
                                    f"{COHORT_ATOL_TEXT} with --steady.", panel=SOLVER),
    as_json: bool = flag(False, "--json", "Print one JSON object instead of a table.", OUTPUT),
    waveform: Optional[Path] = option(None, help=WAVEFORM_HELP, panel=OUTPUT),
    overwrite: bool = overwrite_option(),
):
    """Simulate the paper's patient (or one cohort member) and print its last beat: the
    beat summary, the clinical measures, the solver's work and the beat-to-beat change."""
    _check_waveform_target(waveform, member, overwrite)
    if member is not None:
        from popsim.virtual_cohort.saved_member import simulate_member_row
        result = simulate_member_row(member, waveform=waveform is not None)
        case, area = None, None
    else:
        from popsim.patient.simulate import simulate as run
        result = run(valve=valve.value, case=case, area_cm2=area, beats=beats,
                     method=method.value, dt=dt, rtol=rtol, atol=atol,
                     parameter_set=parameter_set.value, sets=parse_sets(set_),
                     waveform=waveform is not None, steady=steady, steady_tol=steady_tol,
                     max_beats=max_beats)
    if waveform is not None:
        from popsim.patient.simulate import write_waveform
        write_waveform(result, waveform)
    record = {**result.as_dict(), "case": case if area is None else None, "area_cm2": area,
              **({} if member is None else {"member": member})}
    if as_json:
        print(json.dumps({k: _finite_or_none(v) for k, v in record.items()}, allow_nan=False))
        return
    what = f"cohort member {member}" if member is not None else (
        f"case {case}" if area is None else f"aortic opening {area:g} cm2")
    from popsim.patient.report import simulation_text
    print(simulation_text(result, f"popsim {result.valve}, {what}", steady or member is not None))
    if waveform is not None:
        print(f"waveform of the last beat: {waveform}")


def _check_waveform_target(waveform: Path | None, member: str | None,
                           overwrite: bool = False) -> None:
    """--waveform: a Parquet path that may be written, and not the member's own file."""
    if waveform is None:
        return
    from popsim.io.guard import check_not_an_input, check_parquet_target
    from popsim.virtual_cohort.saved_member import member_file
    if member is not None:
        check_not_an_input(waveform, (member_file(member),), "waveform")
    check_parquet_target(waveform, "waveform", overwrite=overwrite)


@command("A virtual cohort to steady state: one Parquet row per member.",
         "popsim cohort --n 10000 --grade severe",
         "popsim cohort --n 500 --grade all --seed 1 --out all.parquet",
         "popsim cohort --n 2000 --grade moderate --set heart_period=0.75 --valve M2",
         "popsim cohort --n 100000 --grade severe --resume   (continues an interrupted run)")
def cohort(
    ctx: typer.Context,
    n: int = option(defaults.COHORT_SIZE, help="Members per grade (>= 1).", panel=COHORT),
    grade: Optional[Grade] = option(None, help=GRADE_HELP, panel=COHORT, metavar="GRADE"),
    case: Optional[int] = option(None, help=COHORT_CASE_HELP, panel=COHORT, metavar="1..5"),
    seed: int = option(0, help=SEED_HELP, panel=COHORT),
    spec: Optional[Path] = option(None, help=SPEC_HELP, panel=COHORT),
    valve: Valve = valve_option(),
    set_: list[str] = set_option("Fix one parameter for every member (popsim parameters "
                                  "lists them; not the aortic opening, which the grade sets); "
                                  "repeatable."),
    steady_tol: float = option(defaults.STEADY_TOL, help="Steady state: largest beat-to-beat "
                                "relative change of the summary, in (0, 1).", panel=SOLVER),
    max_beats: int = option(defaults.MAX_BEATS, help=MAX_BEATS_HELP, panel=SOLVER),
    rtol: float = option(defaults.COHORT_RTOL, help=COHORT_RTOL_HELP, panel=SOLVER),
    atol: float = option(defaults.COHORT_ATOL, help=ATOL_HELP, panel=SOLVER),
    start: Start = option(defaults.DEFAULT_START, help=START_HELP, panel=SOLVER),
    out: Optional[Path] = option(None, help=COHORT_OUT_HELP, panel=OUTPUT),
    resume: bool = flag(False, "--resume", "Continue an interrupted run of the same request: "
                         "only the missing chunks are computed.", OUTPUT),
    overwrite: bool = overwrite_option(),
    chunk_size: Optional[int] = chunk_option("; with --scheduler dask, per partition (one "
                                              "task, one file)"),
    quiet: bool = flag(False, "--quiet", "No progress output.", OUTPUT),
    threads: Optional[int] = option(None, help=COHORT_THREADS_HELP, panel=SCALE_OUT),
    device: Device = device_option(),
    scheduler: Scheduler = option("local", help="local (this process) or dask "
                                   "(partitions on a Dask cluster; docs/distributed.md).",
                                   panel=SCALE_OUT),
    address: Optional[str] = option(None, help=ADDRESS_HELP, panel=SCALE_OUT),
    workers: Optional[int] = option(None, help=WORKERS_HELP, panel=SCALE_OUT),
):
    """Simulate a virtual cohort to steady state: one Parquet row per member (columns:
    docs/columns.md)."""
    grade_name = None if grade is None else grade.value
    if grade_name is None and case is None:
        grade_name = defaults.DEFAULT_GRADE
    if out is None:
        out = Path(f"{grade_name}.parquet" if grade_name is not None else f"case-{case}.parquet")
    _run_cohort(ctx, out, n=n, grade=grade_name, case=case)


def _run_cohort(ctx: typer.Context, out: Path, **members) -> None:
    """Run a cohort or sweep (popsim.CohortRun, from the command's options by name) here or on
    a Dask cluster, with its progress and the one-line report of what it runs."""
    from popsim.api.schedule import CohortRun, run_option_names

    options = {**ctx.params, "sets": parse_sets(ctx.params["set_"]), "out": out}
    run = CohortRun(**members, **{name: _plain(options[name]) for name in run_option_names()
                                  if name in options})
    quiet = ctx.params["quiet"]
    dask = run.on_dask
    try:
        run.run(quiet=quiet, command=_command_line(), announce=None if quiet else _to_stderr)
    except KeyboardInterrupt:
        say_interrupted(out, "partitions" if dask else "chunks", dask)
    if not quiet:
        print(f"wrote {out}" + ("/ (a Parquet dataset)" if dask else ""), file=sys.stderr)


def _command_line() -> str:
    """The command as typed: what popsim's locks and files record as having made them."""
    return " ".join(["popsim", *sys.argv[1:]])


def _to_stderr(line: str) -> None:
    print(line, file=sys.stderr)


def _plain(value):
    """An option's value as the library takes it: a choice's text, not its enumeration."""
    return value.value if isinstance(value, enum.Enum) else value


@command("The same patients at a grid of aortic valve areas.",
         "popsim sweep --areas 0.4:2.0:17 --n 200",
         "popsim sweep --areas 0.6,0.8,1.0 --n 1000 --valve M2 --out m2-sweep.parquet")
def sweep(
    ctx: typer.Context,
    areas: str = option("0.4:2.0:17", help="Aortic opening areas in cm2: LOW:HIGH:COUNT "
                         "(evenly spaced) or a comma list.", panel=COHORT),
    n: int = option(200, help="Patients (the same patients at every area; patient_id "
                     "names them).", panel=COHORT),
    seed: int = option(0, help=SEED_HELP, panel=COHORT),
    spec: Optional[Path] = option(None, help=SPEC_HELP, panel=COHORT),
    valve: Valve = valve_option(),
    set_: list[str] = set_option("Fix one parameter for every member; repeatable."),
    steady_tol: float = option(defaults.STEADY_TOL, help="Steady-state tolerance, in (0, 1).",
                                panel=SOLVER),
    max_beats: int = option(defaults.MAX_BEATS, help="Beats at most.", panel=SOLVER),
    rtol: float = option(defaults.COHORT_RTOL, help=RTOL_HELP, panel=SOLVER),
    atol: float = option(defaults.COHORT_ATOL, help=ATOL_HELP, panel=SOLVER),
    start: Start = option(defaults.DEFAULT_START, help="fitted, limit-cycle or paper "
                           "(see popsim cohort -h).", panel=SOLVER),
    out: Path = option(Path("sweep.parquet"), help="Output Parquet file.", panel=OUTPUT),
    resume: bool = flag(False, "--resume", "Continue an interrupted sweep.", OUTPUT),
    overwrite: bool = overwrite_option(),
    chunk_size: Optional[int] = chunk_option("; with --scheduler dask, per partition"),
    quiet: bool = flag(False, "--quiet", "No progress output.", OUTPUT),
    threads: Optional[int] = option(None, help="Threads (default: all cores).",
                                     panel=SCALE_OUT),
    device: Device = device_option(),
    scheduler: Scheduler = option("local", help="local or dask "
                                   "(docs/distributed.md).", panel=SCALE_OUT),
    address: Optional[str] = option(None, help="With --scheduler dask: an existing cluster's "
                                     "scheduler, tcp://HOST:PORT.", panel=SCALE_OUT),
    workers: Optional[int] = option(None, help="With --scheduler dask and no --address: local "
                                     "worker processes (default: one per core).",
                                     panel=SCALE_OUT),
):
    """One cohort at a grid of aortic opening areas: one table, the area a column
    (area_cm2 exactly as asked), the same patient_id for the same patient at every area."""
    _run_cohort(ctx, out, n=n, grade=None, areas=parse_areas(areas))


@command("Medians, IQRs and 5-95% per grade or area; guideline agreement.",
         "popsim analyze all.parquet",
         "popsim analyze sweep.parquet --out sweep-summary.csv",
         "popsim analyze all.parquet --by sex")
def analyze(
    results: Path = typer.Argument(..., help="A cohort or sweep Parquet file.",
                                   metavar="RESULTS"),
    by: Optional[str] = option(None, help="Group by this column (default: grade, or area_cm2 "
                                "for a sweep).", panel=OUTPUT),
    out: Optional[Path] = option(None, help="Summary table, .parquet or .csv (default "
                                  "RESULTS-summary.parquet).", panel=OUTPUT),
    overwrite: bool = overwrite_option(),
):
    """Per grade or area: median, IQR and 5-95% of the catheter and Doppler mean gradients, peak
    gradient, Doppler peak velocity, stroke volume and its index, LVEF, cardiac output and LV
    systolic pressure, the ejection time beside the one the timing law's regression predicts
    for the members' heart rates; the share whose grades by area, gradient and velocity
    disagree; and, for valves severe by area, the share of each flow-gradient class."""
    from popsim.api.analysis import analyze as summarise
    from popsim.io.outputs import default_output

    out = out or default_output(results, "-summary.parquet", "results")
    summarise(results, by, out=out, overwrite=overwrite, report=print)
    print(f"wrote {out}")


@command("Sobol indices of mean gradient and jet velocity.",
         "popsim sensitivity --grade severe --samples 64",
         "popsim sensitivity --area 0.8 --parameters lv_es,heart_period,d_base_ao --out s.csv")
def sensitivity(
    area: Optional[float] = option(None, help="Aortic opening area in cm2.", panel=MODEL,
                                    metavar="CM2"),
    grade: Optional[Grade] = option(None, help="Or a stenosed grade: its band's middle area.",
                                     panel=MODEL),
    case: Optional[int] = option(None, help="Or the paper's case.", panel=MODEL,
                                  metavar="1..5"),
    valve: Valve = valve_option(),
    spec: Optional[Path] = option(None, help="Cohort definition (TOML): the parameters and "
                                   "their ranges.", panel=MODEL),
    set_: list[str] = set_option("Fix one parameter for every run; repeatable."),
    samples: int = option(64, help="Saltelli base samples N, a power of two; the model runs "
                           "N (D + 2) times for D parameters.", panel=COHORT),
    parameters: Optional[str] = option(None, help="Comma list of the definition's parameters "
                                        "to study (default: all it varies).", panel=COHORT),
    seed: int = option(0, help="Seed of the Sobol sequence's scrambling and bootstrap.",
                        panel=COHORT),
    out: Path = option(Path("sobol.parquet"), help="Indices, .parquet or .csv.",
                        panel=OUTPUT),
    overwrite: bool = overwrite_option(),
    quiet: bool = flag(False, "--quiet", "No progress output.", OUTPUT),
    threads: Optional[int] = option(None, help="Threads (default: all cores).",
                                     panel=SCALE_OUT),
    device: Device = device_option(),
):
    """Sobol first-order and total indices (SALib) of mean gradient and peak velocity to each
    varied parameter, with 95% intervals; each row also records the area, N, runs, seed and
    the parameter's bounds."""
    from popsim.api.analysis import sensitivity as indices

    indices(area, None if grade is None else grade.value, case, valve=valve.value, spec=spec,
            sets=parse_sets(set_), samples=samples, parameters=parameters, seed=seed, out=out,
            overwrite=overwrite, threads=threads, device=device.value, progress=not quiet,
            announce=None if quiet else _to_stderr, report=print)
    print(f"wrote {out}")


@command("Figures: gradient-area, distributions, waveforms, Sobol.",
         "popsim plot gradient-area sweep.parquet --out gradient-area.pdf",
         "popsim plot distributions all.parquet",
         "popsim plot waveforms --valve M3 --case 4 --out waveforms.svg",
         "popsim plot sobol sobol.parquet")
def plot(
    kind: PlotKind = typer.Argument(..., help="What to draw: gradient-area, distributions, "
                                    "waveforms, sobol, or of a trial (popsim implant): trial "
                                    "(the gradient left against the annulus, by mismatch) or "
                                    "before-after.", metavar="KIND"),
    results: Optional[Path] = typer.Argument(None, help="Results file: a cohort or sweep "
                                             "(gradient-area, distributions) or the output of "
                                             "popsim sensitivity (sobol).", metavar="RESULTS"),
    out: Optional[Path] = option(None, help="Image file, .png, .svg or .pdf (default "
                                  "KIND.png).", panel=OUTPUT),
    overwrite: bool = overwrite_option(),
    color_by: Optional[str] = option(None, help="gradient-area: colour the members by this "
                                      "column, e.g. flow_gradient_class.", panel=OUTPUT),
    by: Optional[str] = option(None, help="distributions: group by this column (default "
                                "grade, or area_cm2 for a sweep); trial: d_base_ao (default) or "
                                "bsa_m2 on the x axis.", panel=OUTPUT),
    valve: Valve = valve_option("Waveforms"),
    case: int = option(1, help="waveforms: the paper's case.", panel="Waveforms",
                        metavar="1..5"),
    member: Optional[str] = option(None, help="waveforms: FILE.parquet:ROW of a cohort instead "
                                    "of the paper's case.", panel="Waveforms",
                                    metavar="FILE:ROW"),
    xlim: Optional[str] = option(None, help="gradient-area: the x axis, LOW:HIGH in cm2 "
                                 "(default: a graded cohort's stenotic range 0-2.5, a sweep's "
                                 "areas).", panel=OUTPUT, metavar="LOW:HIGH")):
    """Figures for papers, with units, n, valve model and seed: gradient and jet velocity
    against area with the population band and guideline thresholds, distributions per
    group, PV loop and waveforms with valve opening and closing marked, Sobol indices."""
    from popsim.api.analysis import plot as figure

    out = out or Path(f"{kind.value}.png")
    figure(kind.value, results, out=out, overwrite=overwrite, color_by=color_by, by=by,
           valve=valve.value, case=case, member=member,
           xlim=None if xlim is None else parse_range(xlim, "xlim"))
    print(f"wrote {out}")


calibrate_app = typer.Typer(no_args_is_help=True, rich_markup_mode="rich",
                            context_settings={"help_option_names": ["-h", "--help"]},
                            help="Condition virtual patients on real data: a population's "
                            "published statistics, or one patient's measurements "
                            "(docs/calibration.md).")
app.add_typer(calibrate_app, name="calibrate",
              short_help="Weight a cohort to a population, or fit one patient.")


@command("Weight a wide cohort to a population's published statistics.",
         "popsim cohort --n 20000 --spec wide_adult_aortic_stenosis.toml --out wide.parquet",
         "popsim calibrate population wide.parquet",
         "popsim calibrate population wide.parquet --targets my-targets.toml --figure fit.pdf",
         group=calibrate_app, name="population")
def calibrate_population(
    results: Path = typer.Argument(..., help="A cohort Parquet file (wide: see docs/"
                                   "calibration.md).", metavar="RESULTS"),
    targets: Optional[list[str]] = option(None, help="Targets TOML file, or the name of a "
                                           "shipped one (default seas_low_gradient_severe); "
                                           "repeatable, each file on the members it describes.",
                                           panel=MODEL),
    out: Optional[Path] = option(None, help="The weighted table (default "
                                  "RESULTS-calibrated.parquet).", panel=OUTPUT),
    figure: Optional[Path] = option(None, help="The fit per observable, PNG, SVG or PDF "
                                     "(default RESULTS-calibrated.png).", panel=OUTPUT),
    overwrite: bool = overwrite_option(),
):
    """Maximum-entropy weights for the members of a cohort so that the weighted cohort has a
    real population's published means and standard deviations (and correlations), each
    allowed to miss by its standard error; writes the table with a weight column (which
    popsim analyze and popsim plot honour) and prints the fit per observable with the effective
    sample size."""
    from popsim.api.calibration import calibrate_population as calibrate
    from popsim.io.outputs import default_output

    out = out or default_output(results, "-calibrated.parquet", "results")
    print(calibrate(results, targets or None, out=out, figure=figure or out.with_suffix(".png"),
                    overwrite=overwrite, command=_command_line()).report)


@command("Fit a cohort definition whose unweighted draws match a real population.",
         "popsim calibrate definition wide.parquet --targets seas_low_gradient_severe "
         "--out fitted.toml",
         "popsim calibrate definition wide-severe.parquet wide-moderate.parquet --targets "
         "a.toml --targets b.toml --iterations 4 --members 3000 --out fitted.toml",
         group=calibrate_app, name="definition")
def calibrate_definition(
    results: list[Path] = typer.Argument(..., help="Wide cohort Parquet files, drawn from one "
                                         "definition (docs/population.md).", metavar="WIDE"),
    targets: list[str] = option(..., help="Targets TOML file, or the name of a shipped one; "
                                 "repeatable, each file on the members it describes (its "
                                 "[population] sex and grades).", panel=MODEL),
    out: Path = option(..., help="The fitted definition (TOML).", panel=OUTPUT),
    fit: Optional[str] = option(None, help="Parameters to fit, comma-separated (default: "
                                 "those the wide definition draws uniformly over a range).",
                                 panel=MODEL, metavar="NAMES"),
    iterations: int = option(defaults.DEFINITION_ITERATIONS, help="Fits at most (each draws "
                             "and runs a cohort).", panel=SOLVER),
    accept: float = option(defaults.ACCEPT_SHARE, help="Stop where an iteration's cohort "
                            "needs weights of an effective size of at least this share of its "
                            "members (in (0, 1]; 1: run every iteration).", panel=SOLVER,
                            metavar="SHARE"),
    members: Optional[int] = option(None, help="Members of each iteration's cohort, shared "
                                     "among the wide files in proportion to their sizes "
                                     "(default: as many as the wide files).", panel=COHORT),
    seed: int = option(defaults.DEFINITION_SEED, help="Seed of the iterations' cohorts "
                       "(iteration k: seed + k).", panel=COHORT),
    resume: bool = flag(False, "--resume", "Continue an interrupted calibration: finished "
                         "iterations are read from OUT.iterations/.", OUTPUT),
    threads: Optional[int] = option(None, help="Threads (default: all cores).",
                                     panel=SCALE_OUT),
    couple_body: bool = flag(False, "--couple-body", "Couple body size to the fitted "
                              "parameters in the copula (its marginals kept): a bigger body "
                              "with a bigger stroke volume, where the targets say so "
                              "(docs/population.md).", MODEL),
    quiet: bool = flag(False, "--quiet", "No progress output.", OUTPUT),
    overwrite: bool = overwrite_option(),
):
    """Fit the wide definition's parameters so that an unweighted cohort drawn from the new
    definition has the targets' means and SDs: maximum-entropy weights, each parameter's
    weighted draws fitted by maximum likelihood (normal or lognormal, truncated to the wide
    range), their dependence as a Gaussian copula; then a cohort is drawn from the fit and
    weighted again, until the weights are near equal or --iterations are done. Writes the last
    iteration's definition; each fitted number's source says how it was obtained."""
    from popsim.api.calibration import calibrate_definition as calibrate

    print(calibrate(results, targets, out, fit=fit, iterations=iterations, accept=accept,
                    members=members, seed=seed, resume=resume, couple_body=couple_body,
                    threads=threads, progress=not quiet, overwrite=overwrite,
                    command=" ".join(["popsim", *(a for a in sys.argv[1:] if a != "--resume")])
                    ).report)


@command("The posterior of one patient's parameters from their measurements.",
         "popsim calibrate patient patient.toml --out posterior.parquet",
         "popsim calibrate patient patient.toml --valve M1 --steps 200 --walkers 32",
         group=calibrate_app, name="patient")
def calibrate_patient(
    patient: Path = typer.Argument(..., help="The patient's TOML: sex, height, weight and "
                                   "measurements with their sd (docs/calibration.md).",
                                   metavar="PATIENT"),
    valve: Valve = valve_option(),
    spec: Optional[Path] = option(None, help=SPEC_HELP + " Its distributions are the prior.",
                                   panel=MODEL),
    walkers: int = option(defaults.POSTERIOR_WALKERS, help=WALKERS_HELP, panel=SOLVER),
    steps: int = option(defaults.POSTERIOR_STEPS, help=STEPS_HELP, panel=SOLVER),
    members: int = option(defaults.POSTERIOR_MEMBERS, help=POSTERIOR_MEMBERS_HELP, panel=OUTPUT),
    seed: int = option(0, help="Seed of the walkers' start and moves.", panel=COHORT),
    out: Optional[Path] = option(None, help=POSTERIOR_OUT_HELP, panel=OUTPUT),
    figure: Optional[Path] = option(None, help="Corner plot, PNG, SVG or PDF (default "
                                     "PATIENT-posterior.png).", panel=OUTPUT),
    quiet: bool = flag(False, "--quiet", "No progress output.", OUTPUT),
    overwrite: bool = overwrite_option(),
):
    """A posterior over the cohort definition's uncertain parameters and the aortic opening
    area given one patient's measurements (Gaussian errors), by emcee's ensemble sampler with
    each move one cohort-kernel call; writes posterior draws as a cohort table (every popsim
    command reads it), a corner plot, and which parameters the data identify."""
    from popsim.api.calibration import calibrate_patient as calibrate
    from popsim.io.outputs import default_output

    out = out or Path(default_output(patient, "-posterior.parquet", "patient").name)
    print(calibrate(patient, valve=valve.value, spec=spec, walkers=walkers, steps=steps,
                    members=members, seed=seed, out=out, figure=figure or out.with_suffix(".png"),
                    progress=not quiet, overwrite=overwrite, command=_command_line()).report)


@command("Predict a posterior's patients with a new valve, heart rate or contractility.",
         "popsim whatif patient-posterior.parquet --area 1.6",
         "popsim whatif patient-posterior.parquet --area 1.2,1.6,2.0 --out predictions.csv",
         "popsim whatif patient-posterior.parquet --heart-rate 100 --contractility 1.3")
def whatif(
    posterior: Path = typer.Argument(..., help="A posterior (popsim calibrate patient) or any "
                                     "cohort table.", metavar="POSTERIOR"),
    area: Optional[str] = option(None, help="Aortic opening areas in cm2, a comma list (a "
                                  "prosthesis' effective area).", panel=MODEL, metavar="CM2"),
    heart_rate: Optional[float] = option(None, help="Heart rate for everyone, 1/min (a "
                                          "stress test).", panel=MODEL),
    contractility: Optional[float] = option(None, help="Factor on the LV end-systolic "
                                             "elastance.", panel=MODEL),
    out: Optional[Path] = option(None, help="Predictions, .parquet or .csv (default "
                                  "POSTERIOR-whatif.csv).", panel=OUTPUT),
    overwrite: bool = overwrite_option(),
):
    """Re-simulate every member of the table as calibrated and under each change asked (each
    area of --area on its own; --heart-rate and --contractility together), and report the
    predicted Doppler mean gradient, peak velocity, stroke volume, systolic and LV systolic
    pressure and cardiac output: median and 90% interval over the members."""
    from popsim.api.calibration import whatif as predict
    from popsim.calibration.whatif import format_predictions
    from popsim.io.outputs import default_output

    out = out or default_output(posterior, "-whatif.csv", "posterior")
    predictions = predict(posterior, areas=None if area is None else parse_areas(area),
                          heart_rate=heart_rate, contractility=contractility, out=out,
                          overwrite=overwrite, command=_command_line())
    print(format_predictions(predictions))
    print(f"wrote {out}")


def _shipped_families() -> list[str]:
    from popsim.prosthesis.catalogue import shipped_catalogues
    return list(shipped_catalogues())


@command("A valve-replacement trial: each member sized a prosthesis, run after implant.",
         "popsim implant severe.parquet --prosthesis sapien3 --prosthesis evolut_pro",
         "popsim implant candidates.parquet --prosthesis perimount_magna --out savr.parquet",
         "popsim implant severe.parquet --prosthesis my_valve.toml --seed 2 --resume")
def implant(
    cohort: Path = typer.Argument(..., help="A cohort table (popsim cohort).",
                                  metavar="COHORT"),
    prosthesis: list[str] = option([], "--prosthesis", help="A shipped family ("
                                    + ", ".join(_shipped_families()) + ") or a catalogue "
                                    ".toml file (cohorts/prostheses/ shows the format); "
                                    "repeatable.", panel=MODEL),
    catalogue: list[Path] = option([], "--catalogue", help="A catalogue .toml file of your "
                                    "own (the same as --prosthesis FILE); repeatable.",
                                    panel=MODEL),
    seed: int = option(0, help="Seed of the effective areas drawn from each size's "
                        "distribution.", panel=COHORT),
    out: Optional[Path] = option(None, help="Trial table, .parquet (default "
                                  "COHORT-trial.parquet).", panel=OUTPUT),
    resume: bool = flag(False, "--resume", "Continue an interrupted trial of the same "
                         "request: only the missing chunks are computed.", OUTPUT),
    overwrite: bool = overwrite_option(),
    chunk_size: Optional[int] = option(None, help="Pairs of member and prosthesis per saved "
                                        f"chunk (default {defaults.CHUNK_SIZE}).", panel=OUTPUT),
    quiet: bool = flag(False, "--quiet", "No progress output.", OUTPUT),
    threads: Optional[int] = option(None, help="Threads (default: all cores).",
                                     panel=SCALE_OUT),
):
    """Size each member of the cohort a prosthesis of every family asked for (the size its
    annulus calls for on the family's chart), draw its effective orifice area from that
    size's distribution, and run its own heart, vessels and heart rate to steady state with
    it: one row per member and prosthesis, with the mismatch (VARC-3), the measures after and
    their change from before (docs/valve_replacement.md). Members no size fits are rows of
    status not_sized, with the reason."""
    from popsim.api.runs import TrialRun
    from popsim.io.outputs import default_output

    out = out or default_output(cohort, "-trial.parquet", "cohort")
    try:
        TrialRun(cohort=cohort, prostheses=tuple(prosthesis), catalogues=tuple(catalogue),
                 seed=seed, chunk_size=chunk_size, out=out, resume=resume, overwrite=overwrite,
                 threads=threads).run(quiet=quiet, command=_command_line(),
                                      announce=None if quiet else _to_stderr)
    except KeyboardInterrupt:
        say_interrupted(out, "chunks")
    if not quiet:
        print(f"wrote {out}", file=sys.stderr)


@command("Every model parameter: unit, default, allowed range, source.",
         "popsim parameters",
         "popsim parameters --json > parameters.json")
def parameters(
    as_json: bool = flag(False, "--json", "Print a JSON list of objects instead of a table.",
                          OUTPUT),
) -> None:
    """List the model's parameters: name, nominal value, unit, allowed range, meaning and
    source (the names --set and a cohort definition take)."""
    from popsim.api.analysis import parameters as table
    rows = table()
    if as_json:
        print(json.dumps([{k: _finite_or_none(v) for k, v in row.items()}
                          for row in rows.to_dict("records")], indent=1, allow_nan=False))
        return
    from rich.console import Console
    from rich.table import Table
    shown = Table(title="popsim parameters (--set NAME=VALUE; cohort definitions)",
                  title_justify="left", show_lines=False)
    for column in ("name", "value", "unit", "allowed range", "meaning", "source"):
        shown.add_column(column, overflow="fold")
    for p in rows.itertuples():
        shown.add_row(p.name, f"{p.value:g}", p.unit, p.range.removesuffix(p.unit).strip(),
                      p.description, p.source)
    Console(width=max(Console().width, 160), soft_wrap=False).print(shown)


@command("A popsim table as CSV.",
         "popsim export all.parquet --out all.csv",
         "popsim export dask-run.parquet/ --out run.csv")
def export(
    results: Path = typer.Argument(..., help="A popsim Parquet file (cohort, sweep, summary, "
                                   "Sobol indices) or a Dask run's dataset directory.",
                                   metavar="RESULTS"),
    out: Optional[Path] = option(None, help="CSV file (default RESULTS with .csv).",
                                  panel=OUTPUT),
    overwrite: bool = overwrite_option(),
):
    """Write a popsim table as CSV (one header line; categories as their names; NaN as an
    empty field), for tools that do not read Parquet. Units: docs/columns.md."""
    from popsim.api.analysis import export as to_csv
    to_csv(results, out, overwrite=overwrite, report=print)


@command("popsim against scipy (and numbalsoda) at matched accuracy.",
         "popsim bench --quick", "popsim bench --json bench.json")
def bench(
    quick: bool = flag(False, "--quick", "Two members and a short tolerance ladder (about a "
                        "minute).", OUTPUT),
    out: Optional[Path] = option(None, "--json", help="Also write the results as JSON to "
                                  "this file.", panel=OUTPUT),
    overwrite: bool = overwrite_option(),
):
    """popsim against scipy's solve_ivp (RK45, LSODA) and, where it is installed, numbalsoda
    (DOP853, LSODA; valve model 1 only, it has no events) on the same model and members, in
    one process: error against a tight reference, time per member, evaluations, steps, and the
    ratio at matched accuracy."""
    from popsim.api.analysis import bench as compare
    compare(quick, out=out, overwrite=overwrite, report=print)


def main(argv: list[str] | None = None) -> None:
    """Console entry point (popsim.console.run_app): bad input ends in one line and exit code
    2, a run that cannot give its result in one line and exit code 1, Ctrl-C in exit code
    130; --debug (or POPSIM_DEBUG=1) shows the traceback of anything unexpected."""
    run_app(app, argv)


if __name__ == "__main__":
    main()
