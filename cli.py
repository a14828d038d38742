"""popsim's command line (typer). Parses and validates, calls popsim, reports."""

from __future__ import annotations

import contextlib
import enum
import inspect
import json
import math
import os
import re
import signal
import sys
import traceback
import warnings
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from popsim._version import __version__
from popsim.cohorts.grades import GRADES
from popsim.devices import DEVICES
from popsim.model import defaults
from popsim.model.parameters import PARAMETER_SETS
from popsim.model.valve_models import VALVE_MODEL_TABLE


def _click_exception(name: str) -> type[Exception]:
    """A click exception class, found through typer's public BadParameter (typer carries its
    own copy of click, so the public click package's classes are not the ones it raises)."""
    return next(cls for cls in typer.BadParameter.__mro__ if cls.__name__ == name)


USAGE_ERROR = _click_exception("UsageError")
NO_ARGS_IS_HELP = ("NoArgsIsHelpError", "NoArgsIsHelp")  # click's name for "show the help"

VALVE_NAMES = ", ".join(model.name for model in VALVE_MODEL_TABLE)
VALVE_HELP = "Valve model: " + "; ".join(f"{model.name}, {model.description}"
                                         for model in VALVE_MODEL_TABLE) + "."


def _tolerance(value: float) -> str:
    """A tolerance as the help writes it: 1e-5, not 1e-05 or 0.00001."""
    return f"{value:.0e}".replace("e-0", "e-")


COHORT_RTOL_TEXT, COHORT_ATOL_TEXT = (_tolerance(defaults.COHORT_RTOL),
                                      _tolerance(defaults.COHORT_ATOL))
PAPER_RTOL_TEXT, PAPER_ATOL_TEXT = _tolerance(defaults.PAPER_RTOL), _tolerance(defaults.PAPER_ATOL)


def _choices(name: str, values) -> type[enum.Enum]:
    """An option's choices as an enumeration (typer lists them in the help and completes
    them in the shell); each member's name and value are the text the user types."""
    return enum.Enum(name, {value: value for value in values}, type=str)


Valve = _choices("Valve", (model.name for model in VALVE_MODEL_TABLE))
Grade = _choices("Grade", [*GRADES, "all"])
Method = _choices("Method", defaults.METHOD_NAMES)
ParameterSet = _choices("ParameterSet", PARAMETER_SETS)
Start = _choices("Start", defaults.START_STRATEGIES)
Scheduler = _choices("Scheduler", defaults.SCHEDULERS)
Device = _choices("Device", DEVICES)
PlotKind = _choices("PlotKind", ("gradient-area", "distributions", "waveforms", "sobol",
                                  "trial", "before-after"))


# Help panels: options grouped by what they decide.
MODEL, COHORT, SOLVER, OUTPUT, SCALE_OUT = "Model", "Cohort", "Solver", "Output", "Scale-out"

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

OPTION_FIELDS = {"valve", "case", "area", "beats", "method", "dt", "rtol", "atol",
                 "parameter-set", "set", "waveform", "member", "n", "grade", "seed", "spec",
                 "out", "resume", "threads", "steady-tol", "max-beats", "start", "chunk-size",
                 "areas", "by", "samples", "parameters", "scheduler", "address", "workers",
                 "color-by", "json", "steady", "device", "targets", "figure", "walkers",
                 "steps", "members", "heart-rate", "contractility", "iterations", "fit",
                 "accept", "prosthesis", "catalogue", "overwrite"}
ARGUMENT_FIELDS = {"RESULTS": "RESULTS", "kind": "KIND", "KIND": "KIND",
                   "WIDE": "WIDE", "POSTERIOR": "POSTERIOR", "COHORT": "COHORT"}  # positional
DEBUG_VARIABLE = "POPSIM_DEBUG"  # set (to anything but 0) to see tracebacks
TABLE_SUFFIXES = (".parquet", ".csv")
_debug = os.environ.get(DEBUG_VARIABLE, "0") not in ("", "0")


def _help(text: str) -> str:
    """Help text as rich shows it: square brackets (units) escaped, not read as markup."""
    return text.replace("[", "\\[")


def _examples(*lines: str) -> str:
    """A command's example block (its help epilog)."""
    return "[bold]Examples[/bold]\n\n" + "\n\n".join(f"  {_help(line)}" for line in lines)


def _flag(default: bool, name: str, help: str, panel: str):
    """An on/off option shown without a value placeholder."""
    return typer.Option(default, name, help=_help(help), rich_help_panel=panel, metavar="")


def _option(default, *names, help: str, panel: str, **kwargs):
    return typer.Option(default, *names, help=_help(help), rich_help_panel=panel, **kwargs)


def command(summary: str, *examples: str, group=None, name: str | None = None):
    """Register a command (on ``group``, default the app): ``summary`` is its line in
    popsim -h, its help its docstring as one paragraph (rich keeps the docstring's line breaks
    otherwise), its epilog the examples."""
    def register(function):
        text = " ".join(inspect.cleandoc(function.__doc__).split())
        return (group or app).command(name, help=_help(text), short_help=_help(summary),
                                      epilog=_examples(*examples))(function)
    return register


def _version(value: bool) -> None:
    if value:
        print(f"popsim {__version__}")
        raise typer.Exit()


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


@contextlib.contextmanager
def _writing(*outs: Path):
    """Hold the output lock of every path in ``outs`` while the block writes them: a cohort
    or another command writing the same file meanwhile is refused (popsim.io.guard)."""
    from popsim.io.guard import OutputLock
    with contextlib.ExitStack() as stack:
        for out in outs:
            stack.enter_context(OutputLock(out, " ".join(["popsim", *sys.argv[1:]])))
        yield


def _write_table(frame, out: Path) -> None:
    """A small result table as Parquet or CSV, by the suffix of ``out`` (TABLE_SUFFIXES)."""
    import pyarrow as pa
    from popsim.io.files import write_csv_atomically, write_table_atomically
    table = pa.Table.from_pandas(frame, preserve_index=False)
    with _writing(out):
        if out.suffix.lower() == ".csv":
            write_csv_atomically(table, out)
        else:
            write_table_atomically(table, out)


def _default_output(source: Path, tail: str, field: str) -> Path:
    """The default output beside an input: its name's stem plus ``tail`` (a dataset directory
    given as "." or "run/" is named by its own name)."""
    from popsim.errors import InputError
    from popsim.io.guard import check_name_lengths
    source = check_name_lengths(Path(source), field)
    if not source.name:
        source = Path(os.path.abspath(source))
    if not source.name:
        raise InputError(field, "a file or a dataset directory with a name (give --out)",
                         str(source))
    return source.with_name(source.stem + tail)


def _check_table_target(out: Path, inputs: tuple[Path, ...] = (),
                        overwrite: bool = False) -> None:
    """A summary table's path: .parquet or .csv, writable, not someone else's file, not one of
    the command's ``inputs``, not an existing result unless ``overwrite``."""
    from popsim.io.guard import check_not_an_input, check_output_path, check_parquet_target
    check_not_an_input(out, inputs)
    check_output_path(out, "out", TABLE_SUFFIXES, overwrite=overwrite)
    if out.suffix.lower() == ".parquet":
        check_parquet_target(out, overwrite=overwrite)


def _check_table_and_figure(out: Path, figure: Path, inputs: tuple[Path, ...],
                            overwrite: bool) -> None:
    """A calibration's Parquet table and figure: neither an input, nor an existing result
    unless ``overwrite``."""
    from popsim.io.guard import check_not_an_input, check_output_path, check_parquet_target
    from popsim.plots.figures import FORMATS
    check_not_an_input(out, inputs)
    check_not_an_input(figure, inputs, "figure")
    check_parquet_target(out, overwrite=overwrite)
    check_output_path(figure, "figure", tuple(FORMATS), overwrite=overwrite)


def _finite_or_none(value):
    """JSON has no NaN or infinity: such a number is null."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _format_value(value: float) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.0f}"


@app.callback()
def _popsim(
    debug: bool = typer.Option(False, "--debug", metavar="", help="Show the traceback of an "
                               f"error (or set {DEBUG_VARIABLE}=1)."),
    version: bool = typer.Option(False, "--version", metavar="", callback=_version,
                                 is_eager=True, help="Print popsim's version and exit."),
) -> None:
    """popsim: population simulator of aortic stenosis."""
    global _debug
    _debug = _debug or debug


# ---------------------------------------------------------------- options shared by commands
def _valve_option(panel: str = MODEL):
    return _option("M3", help=VALVE_HELP, panel=panel)


OVERWRITE_HELP = "Replace an existing output (without it, popsim refuses to write over one)."


def _overwrite_option():
    return _flag(False, "--overwrite", OVERWRITE_HELP, OUTPUT)


def _device_option():
    return _option("cpu", help="cpu (all cores) or cuda (one NVIDIA GPU; pip install "
                   "'popsim[cuda]'; docs/performance.md).", panel=SCALE_OUT)


def _chunk_option(what: str):
    return _option(None, help=f"Members per saved chunk and row group (default "
                   f"{defaults.CHUNK_SIZE:,} on the CPU, {defaults.CUDA_CHUNK_SIZE:,} on a "
                   f"GPU){what}.", panel=OUTPUT, show_default=False)


def _set_option(help: str):
    return _option([], "--set", help=help, panel=MODEL, metavar="NAME=VALUE")


SEED_HELP = ("Seed of numpy.random.default_rng: the same seed and n give the same rows, "
             "whatever the threads or chunks.")
SPEC_HELP = ("Cohort definition (TOML), or a shipped one's name: which parameters vary and "
             "how; default: adults with aortic stenosis, fitted to published patient tables "
             "(adult_aortic_stenosis, docs/population.md); patients referred for valve "
             "replacement: valve_replacement_candidates; popsim 0.2.0's default: "
             "nominal_adult_aortic_stenosis.")
CASE_HELP = ("Stenosis case of the paper's Table cases: 1 none, 2 moderate, 3 severe, "
             "4 very severe, 5 critical.")
AREA_HELP = ("Aortic opening area A_base*Ar_max in cm2, in (0, A_base] (4.79 cm2 for the "
             "24.7 mm valve); replaces the case's stenosis.")
PARAMETER_SET_HELP = ("default (atrial elastances 0.25/0.15 mmHg/mL, docs/MODEL.md) or "
                      "as_printed (Table heart_table_a as printed).")
MEMBER_HELP = ("FILE.parquet:ROW: re-simulate one member of a cohort file or Dask dataset "
               "directory (row from 0) with its parameters, start and solver settings, to its "
               "steady state; the other model and solver options are then ignored.")
STEADY_HELP = (f"Run to steady state as a cohort row does (rtol {COHORT_RTOL_TEXT}, atol "
               f"{COHORT_ATOL_TEXT} unless given; until the beat-to-beat change is below "
               "--steady-tol, at most --max-beats) instead of the paper's protocol (--beats "
               f"beats at rtol {PAPER_RTOL_TEXT}).")
WAVEFORM_HELP = ("Write the last beat's pressures [mmHg], flows [mL/s], volumes [mL], angles "
                 "[deg], area ratios, Reynolds numbers and M3 loss coefficients against time "
                 "[s] to this Parquet file.")
GRADE_HELP = ("Stenosis grade by aortic opening area A_base*Ar_max: none (Ar_max = 1), mild "
              "[1.5, 2.0), moderate [1.0, 1.5), severe [0.6, 1.0), critical [0.3, 0.6) cm2, "
              "or all (every grade, one table). Default severe.")
COHORT_CASE_HELP = ("Instead of --grade: the paper's stenosis case for every member (drawn, "
                    "without --spec, from the nominal definition around the paper's patient).")
MAX_BEATS_HELP = ("Beats at most (up to 10,000); a member still above --steady-tol then is "
                  "written with status not_converged.")
START_HELP = ("fitted (each member's limit cycle predicted from 256 pilot members of its "
              "group), limit-cycle (the nominal patient's periodic state, rescaled to each "
              "member's blood volume) or paper (the paper's start).")
COHORT_OUT_HELP = ("Output Parquet file (default GRADE.parquet, case-N.parquet or "
                   "all.parquet); with --scheduler dask a Parquet dataset directory of that "
                   "name. For CSV: popsim export.")
COHORT_THREADS_HELP = ("Threads (default: all cores); with --scheduler dask, Numba threads "
                       "per partition on each worker (default: the worker's threads).")
ADDRESS_HELP = ("With --scheduler dask: the scheduler of an existing cluster, "
                "tcp://HOST:PORT (default: a local cluster of --workers processes).")
WORKERS_HELP = ("With --scheduler dask and no --address: worker processes of the local "
                "cluster (default: one per core).")
RTOL_HELP = "Relative tolerance of tsit5, in [1e-12, 0.1]."
ATOL_HELP = "Absolute tolerance of tsit5, in [1e-14, 1], in each state's unit."
COHORT_RTOL_HELP = (RTOL_HELP + f" Below the paper's {PAPER_RTOL_TEXT}, where beat summaries "
                    "carry up to 0.5% of noise from beat to beat: more than the steady "
                    "tolerance.")


@command("One patient (a paper case or a cohort member): its last beat.",
         "popsim simulate --valve M3 --case 4",
         "popsim simulate --area 0.8 --steady",
         "popsim simulate --member severe.parquet:12 --waveform member12.parquet --json")
def simulate(
    valve: Valve = _valve_option(),
    case: int = _option(1, help=CASE_HELP, panel=MODEL, metavar="1..5"),
    area: Optional[float] = _option(None, help=AREA_HELP, panel=MODEL, metavar="CM2"),
    parameter_set: ParameterSet = _option("default", help=PARAMETER_SET_HELP, panel=MODEL),
    set_: list[str] = _set_option("Fix one model parameter (popsim parameters lists names, "
                                  "units and ranges); repeatable."),
    member: Optional[str] = _option(None, help=MEMBER_HELP, panel=MODEL, metavar="FILE:ROW"),
    steady: bool = _flag(False, "--steady", STEADY_HELP, SOLVER),
    beats: int = _option(10, help="The paper's protocol: beats from the paper's start (2 to "
                         "10,000); the last one is summarised.", panel=SOLVER),
    steady_tol: float = _option(defaults.STEADY_TOL, help="With --steady: largest "
                                "beat-to-beat relative change of the summary, in (0, 1).",
                                panel=SOLVER),
    max_beats: int = _option(100, help="With --steady: beats at most (2 to 10,000).",
                             panel=SOLVER),
    method: Method = _option(defaults.METHOD_NAMES[0], help="tsit5 (adaptive Tsitouras 5/4) "
                             "or rk4 (fixed-step classic Runge-Kutta).", panel=SOLVER),
    dt: Optional[float] = _option(None, help="Fixed step of rk4 in s, in (0, 0.1] (default "
                                  "1e-4 s); ignored by tsit5.", panel=SOLVER),
    rtol: Optional[float] = _option(None, help=RTOL_HELP + f" Default {PAPER_RTOL_TEXT} "
                                    f"(the paper's), {COHORT_RTOL_TEXT} with --steady.",
                                    panel=SOLVER),
    atol: Optional[float] = _option(None, help=ATOL_HELP + f" Default {PAPER_ATOL_TEXT}, "
                                    f"{COHORT_ATOL_TEXT} with --steady.", panel=SOLVER),
    as_json: bool = _flag(False, "--json", "Print one JSON object instead of a table.", OUTPUT),
    waveform: Optional[Path] = _option(None, help=WAVEFORM_HELP, panel=OUTPUT),
    overwrite: bool = _overwrite_option(),
):
    """Simulate the paper's patient (or one cohort member) and print its last beat: the
    beat summary, the clinical measures, the solver's work and the beat-to-beat change."""
    _check_waveform_target(waveform, member, overwrite)
    if member is not None:
        from popsim.virtual_cohort.member import simulate_member_row
        result = simulate_member_row(member, waveform=waveform is not None)
        case, area = None, None
    else:
        from popsim.patient.simulate import simulate as run
        result = run(valve=valve.value, case=case, area_cm2=area, beats=beats,
                     method=method.value, dt=dt, rtol=rtol, atol=atol,
                     parameter_set=parameter_set.value, overrides=_parse_sets(set_),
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
    _print_simulation(result, f"popsim {result.valve}, {what}", steady or member is not None)
    if waveform is not None:
        print(f"waveform of the last beat: {waveform}")


def _check_waveform_target(waveform: Path | None, member: str | None,
                           overwrite: bool = False) -> None:
    """--waveform: a Parquet path that may be written, and not the member's own file."""
    if waveform is None:
        return
    from popsim.io.guard import check_not_an_input, check_parquet_target
    from popsim.virtual_cohort.member import member_file
    if member is not None:
        check_not_an_input(waveform, (member_file(member),), "waveform")
    check_parquet_target(waveform, "waveform", overwrite=overwrite)


def _print_simulation(result, title: str, steady: bool) -> None:
    """One simulation as a table: its status, whether it is steady, the beat summary, the
    clinical measures, the solver's work and the beat-to-beat change."""
    from popsim.io.columns import column_units
    from popsim.model.tables import COUNTER_DEFINITIONS, SUMMARY_UNITS
    units = column_units()
    print(f"{title}: beat {result.beats} of {result.beats_asked}, status {result.status}"
          + (f" ({result.status_detail})" if result.status_detail else ""))
    print("  " + _steadiness(result, steady))
    echo = result.echo
    width = max(map(len, [*result.summary, *echo])) + 2
    for name, value in result.summary.items():
        print(f"  {name:<{width}}{_format_value(value):>12}  {SUMMARY_UNITS[name]}")
    print("  clinical measures (docs/clinical_measures.md; indexed ones need a cohort "
          "member's body size):")
    for name, value in {**result.body, **echo}.items():
        text = _format_value(value) if isinstance(value, float) else str(value)
        print(f"  {name:<{width}}{text:>12}  {units[name]}")
    for name, value in result.counters.items():
        print(f"  {name:<{width}}{value:>12}  ({COUNTER_DEFINITIONS[name]})")
    print(f"  {'beat_to_beat_change':<{width}}{_format_value(result.beat_to_beat_change):>12}"
          "  (largest relative change of the summary from the beat before)")


def _sensitivity_request(area, grade, case, valve, spec, set_, seed, device, out, overwrite):
    """The one-group request of a sensitivity analysis (its opening: an area, a grade's
    middle area or a paper case) and the words that say where it is; ``out`` checked as the
    indices' table."""
    from popsim.cohorts.grades import band_midpoint
    from popsim.cohorts.spec import load_spec
    from popsim.errors import InputError
    from popsim.model.cases import check_opening_area
    from popsim.virtual_cohort.members import CohortRequest, cohort_settings
    if sum(x is not None for x in (area, grade, case)) != 1:
        raise InputError("area", "given, or --grade or --case instead (exactly one)")
    if area is not None:
        check_opening_area(area, "area", "")
    _check_table_target(out, overwrite=overwrite)
    where = f"case {case}"
    if grade is not None:
        if grade.value == "all" or band_midpoint(grade.value) is None:
            raise InputError("grade", "one stenosed grade (mild, moderate, severe, critical)",
                             grade.value)
        area = band_midpoint(grade.value)
        where = f"area {area:g} cm2 (the middle of the {grade.value} band)"
    elif area is not None:
        where = f"area {area:g} cm2"
    kind = dict(grade=None, areas=(area,)) if area is not None else dict(case=case, grade=None)
    request = CohortRequest(n=1, valve=valve.value, seed=seed, spec=load_spec(spec),
                            sets=_parse_sets(set_), settings=cohort_settings(device.value),
                            **kind)
    return request, where


def _steadiness(result, steady: bool) -> str:
    """One line on whether the last beat is the patient's steady state."""
    from popsim.virtual_cohort.members import STEADY_TOL
    change = f"beat-to-beat change {result.beat_to_beat_change:.2%}"
    if steady:
        verdict = "steady state" if result.at_steady_state else "not at steady state"
        return f"{verdict}: {change} (tolerance {result.steady_tol:.2%})"
    if result.at_steady_state:
        return f"the paper's protocol ({result.beats} beats); {change}: at steady state"
    return (f"the paper's protocol ({result.beats} beats); {change}, above a cohort's "
            f"{STEADY_TOL:.2%}: not yet at steady state (--steady runs to it)")


@command("A virtual cohort to steady state: one Parquet row per member.",
         "popsim cohort --n 10000 --grade severe",
         "popsim cohort --n 500 --grade all --seed 1 --out all.parquet",
         "popsim cohort --n 2000 --grade moderate --set heart_period=0.75 --valve M2",
         "popsim cohort --n 100000 --grade severe --resume   (continues an interrupted run)")
def cohort(
    n: int = _option(10_000, help="Members per grade (>= 1).", panel=COHORT),
    grade: Optional[Grade] = _option(None, help=GRADE_HELP, panel=COHORT, metavar="GRADE"),
    case: Optional[int] = _option(None, help=COHORT_CASE_HELP, panel=COHORT, metavar="1..5"),
    seed: int = _option(0, help=SEED_HELP, panel=COHORT),
    spec: Optional[Path] = _option(None, help=SPEC_HELP, panel=COHORT),
    valve: Valve = _valve_option(),
    set_: list[str] = _set_option("Fix one parameter for every member (popsim parameters "
                                  "lists them; not the aortic opening, which the grade sets); "
                                  "repeatable."),
    steady_tol: float = _option(defaults.STEADY_TOL, help="Steady state: largest beat-to-beat "
                                "relative change of the summary, in (0, 1).", panel=SOLVER),
    max_beats: int = _option(defaults.MAX_BEATS, help=MAX_BEATS_HELP, panel=SOLVER),
    rtol: float = _option(defaults.COHORT_RTOL, help=COHORT_RTOL_HELP, panel=SOLVER),
    atol: float = _option(defaults.COHORT_ATOL, help=ATOL_HELP, panel=SOLVER),
    start: Start = _option(defaults.START_STRATEGIES[0], help=START_HELP, panel=SOLVER),
    out: Optional[Path] = _option(None, help=COHORT_OUT_HELP, panel=OUTPUT),
    resume: bool = _flag(False, "--resume", "Continue an interrupted run of the same request: "
                         "only the missing chunks are computed.", OUTPUT),
    overwrite: bool = _overwrite_option(),
    chunk_size: Optional[int] = _chunk_option("; with --scheduler dask, per partition (one "
                                              "task, one file)"),
    quiet: bool = _flag(False, "--quiet", "No progress output.", OUTPUT),
    threads: Optional[int] = _option(None, help=COHORT_THREADS_HELP, panel=SCALE_OUT),
    device: Device = _device_option(),
    scheduler: Scheduler = _option("local", help="local (this process) or dask "
                                   "(partitions on a Dask cluster; docs/distributed.md).",
                                   panel=SCALE_OUT),
    address: Optional[str] = _option(None, help=ADDRESS_HELP, panel=SCALE_OUT),
    workers: Optional[int] = _option(None, help=WORKERS_HELP, panel=SCALE_OUT),
):
    """Simulate a virtual cohort to steady state: one Parquet row per member (columns:
    docs/columns.md)."""
    grade_name = None if grade is None else grade.value
    if grade_name is None and case is None:
        grade_name = "severe"
    if out is None:
        out = Path(f"{grade_name}.parquet" if grade_name is not None else f"case-{case}.parquet")
    _check_run(out, scheduler.value, address, workers, threads, device.value)
    _run_request(_run_options(dict(n=n, grade=grade_name, case=case), locals()), quiet,
                 scheduler.value, address, workers)


def _check_run(out: Path, scheduler: str, address, workers, threads, device: str) -> None:
    """Where and how a cohort or sweep runs: a .parquet output, the scheduler's options."""
    from popsim.cluster.client import check_options
    from popsim.errors import InputError
    if out.suffix != ".parquet":
        raise InputError("out", "a path ending in .parquet (for CSV, popsim export converts "
                         "the Parquet file)", str(out))
    check_options(scheduler, address, workers, threads)
    if scheduler == "dask" and device != "cpu":
        raise InputError("device", "cpu with --scheduler dask", device)


def _run_options(kind: dict, options: dict):
    """The RunRequest of the cohort and sweep commands from their options (by name)."""
    from popsim.api import RunRequest
    return RunRequest(kind, valve=options["valve"].value, seed=options["seed"],
                      spec=options["spec"], sets=_parse_sets(options["set_"]),
                      steady_tol=options["steady_tol"], max_beats=options["max_beats"],
                      rtol=options["rtol"], atol=options["atol"], start=options["start"].value,
                      chunk_size=options["chunk_size"], device=options["device"].value,
                      out=options["out"], resume=options["resume"], threads=options["threads"],
                      overwrite=options["overwrite"])


def _run_request(run, quiet: bool, scheduler: str = "local", address: str | None = None,
                 workers: int | None = None):
    """Run a cohort or sweep (popsim.api.RunRequest) here or on a Dask cluster, with its
    progress and the one-line report of what it runs."""
    from popsim.virtual_cohort.members import set_threads
    from popsim.progress import Progress
    from popsim.virtual_cohort.run import run_to_parquet

    out, resume, threads, device = run.out, run.resume, run.threads, run.device
    _check_run(out, scheduler, address, workers, threads, device)
    request = run.cohort_request()
    if scheduler == "dask":
        from popsim.cluster.client import prepare_dask_run
        members = prepare_dask_run(request, out, resume, run.overwrite)
    else:
        from popsim.virtual_cohort.run import prepare_run
        used = set_threads(threads)
        members = prepare_run(request, out, resume, overwrite=run.overwrite)
    progress = Progress(request.size, quiet=quiet)
    command = " ".join(["popsim", *sys.argv[1:]])
    groups = request.groups if len(request.groups) <= 6 else [
        *request.groups[:2], "...", request.groups[-1]]
    about = f"popsim: {request.size} members ({len(request.groups)} groups of {request.n}: " \
        f"{', '.join(groups)}), valve {request.valve.upper()}, seed {request.seed}"
    try:
        if scheduler == "dask":
            from popsim.cluster.client import describe_cluster, open_client, run_on_dask
            with open_client(address, workers) as client:
                if not quiet:
                    print(f"{about}, {describe_cluster(client)} -> {out}/", file=sys.stderr)
                run_on_dask(request, out, client, resume=resume, progress=progress,
                            command=command, threads=threads, members=members)
        else:
            if not quiet:
                where = "a GPU" if device == "cuda" else f"{used} threads"
                print(f"{about}, {where} -> {out}", file=sys.stderr)
            run_to_parquet(request, out, resume=resume, progress=progress, command=command,
                           members=members)
    except KeyboardInterrupt:
        progress.close()
        _say_interrupted(out, "partitions" if scheduler == "dask" else "chunks",
                         scheduler == "dask")
    finally:
        progress.close()
    if not quiet:
        print(f"wrote {out}" + ("/ (a Parquet dataset)" if scheduler == "dask" else ""),
              file=sys.stderr)


def _parse_areas(text: str) -> tuple[float, ...]:
    from popsim.virtual_cohort.members import AREAS_LIMIT
    from popsim.errors import InputError
    try:
        if ":" in text:
            low, high, count = text.split(":")
            low, high, count = float(low), float(high), int(count)
        else:
            areas = tuple(float(a) for a in text.split(","))
    except ValueError:
        raise InputError("areas", "LOW:HIGH:COUNT or a comma list of areas in cm2", text) \
            from None
    if ":" in text:
        if not 1 <= count <= AREAS_LIMIT:
            raise InputError("areas", f"LOW:HIGH:COUNT with COUNT an integer in [1, "
                             f"{AREAS_LIMIT}]", text)
        return tuple(float(a) for a in np.round(np.linspace(low, high, count), 6))
    if len(areas) > AREAS_LIMIT:
        raise InputError("areas", f"at most {AREAS_LIMIT} areas", f"{len(areas)} areas")
    return areas


@command("The same patients at a grid of aortic valve areas.",
         "popsim sweep --areas 0.4:2.0:17 --n 200",
         "popsim sweep --areas 0.6,0.8,1.0 --n 1000 --valve M2 --out m2-sweep.parquet")
def sweep(
    areas: str = _option("0.4:2.0:17", help="Aortic opening areas in cm2: LOW:HIGH:COUNT "
                         "(evenly spaced) or a comma list.", panel=COHORT),
    n: int = _option(200, help="Patients (the same patients at every area; patient_id "
                     "names them).", panel=COHORT),
    seed: int = _option(0, help=SEED_HELP, panel=COHORT),
    spec: Optional[Path] = _option(None, help=SPEC_HELP, panel=COHORT),
    valve: Valve = _valve_option(),
    set_: list[str] = _set_option("Fix one parameter for every member; repeatable."),
    steady_tol: float = _option(defaults.STEADY_TOL, help="Steady-state tolerance, in (0, 1).",
                                panel=SOLVER),
    max_beats: int = _option(defaults.MAX_BEATS, help="Beats at most.", panel=SOLVER),
    rtol: float = _option(defaults.COHORT_RTOL, help=RTOL_HELP, panel=SOLVER),
    atol: float = _option(defaults.COHORT_ATOL, help=ATOL_HELP, panel=SOLVER),
    start: Start = _option(defaults.START_STRATEGIES[0], help="fitted, limit-cycle or paper "
                           "(see popsim cohort -h).", panel=SOLVER),
    out: Path = _option(Path("sweep.parquet"), help="Output Parquet file.", panel=OUTPUT),
    resume: bool = _flag(False, "--resume", "Continue an interrupted sweep.", OUTPUT),
    overwrite: bool = _overwrite_option(),
    chunk_size: Optional[int] = _chunk_option("; with --scheduler dask, per partition"),
    quiet: bool = _flag(False, "--quiet", "No progress output.", OUTPUT),
    threads: Optional[int] = _option(None, help="Threads (default: all cores).",
                                     panel=SCALE_OUT),
    device: Device = _device_option(),
    scheduler: Scheduler = _option("local", help="local or dask "
                                   "(docs/distributed.md).", panel=SCALE_OUT),
    address: Optional[str] = _option(None, help="With --scheduler dask: an existing cluster's "
                                     "scheduler, tcp://HOST:PORT.", panel=SCALE_OUT),
    workers: Optional[int] = _option(None, help="With --scheduler dask and no --address: local "
                                     "worker processes (default: one per core).",
                                     panel=SCALE_OUT),
):
    """One cohort at a grid of aortic opening areas: one table, the area a column
    (area_cm2 exactly as asked), the same patient_id for the same patient at every area."""
    _check_run(out, scheduler.value, address, workers, threads, device.value)
    _run_request(_run_options(dict(n=n, grade=None, areas=_parse_areas(areas)), locals()),
                 quiet, scheduler.value, address, workers)


@command("Medians, IQRs and 5-95% per grade or area; guideline agreement.",
         "popsim analyze all.parquet",
         "popsim analyze sweep.parquet --out sweep-summary.csv",
         "popsim analyze all.parquet --by sex")
def analyze(
    results: Path = typer.Argument(..., help="A cohort or sweep Parquet file.",
                                   metavar="RESULTS"),
    by: Optional[str] = _option(None, help="Group by this column (default: grade, or area_cm2 "
                                "for a sweep).", panel=OUTPUT),
    out: Optional[Path] = _option(None, help="Summary table, .parquet or .csv (default "
                                  "RESULTS-summary.parquet).", panel=OUTPUT),
    overwrite: bool = _overwrite_option(),
):
    """Per grade or area: median, IQR and 5-95% of the catheter and Doppler mean gradients, peak
    gradient, Doppler peak velocity, stroke volume and its index, LVEF, cardiac output and LV
    systolic pressure, the ejection time beside the one the timing law's regression predicts
    for the members' heart rates; the share whose grades by area, gradient and velocity
    disagree; and, for valves severe by area, the share of each flow-gradient class."""
    from popsim.analysis.summaries import describe, format_table, read_results, unweighted_groups

    out = out or _default_output(results, "-summary.parquet", "RESULTS")
    _check_table_target(out, (results,), overwrite)
    frame = read_results(results, ["status"])
    from popsim.io.columns import is_trial_table
    if is_trial_table(frame):  # a trial (popsim implant): per prosthesis and size
        from popsim.errors import InputError
        from popsim.prosthesis.report import describe_trial, format_trial
        if by is not None:
            raise InputError("by", "left out for a trial, which is reported per prosthesis "
                             "and size", by)
        summary = describe_trial(frame)
        print(format_trial(summary))
        _write_table(summary, out)
        print(f"wrote {out}")
        return
    summary = describe(frame, by)
    print(format_table(summary))
    for group in unweighted_groups(frame, by):
        print(f"{group}: no weight (the calibration gave every member weight 0), so no "
              "weighted statistic")
    _write_table(summary, out)
    print(f"wrote {out}")


@command("Sobol indices of mean gradient and jet velocity.",
         "popsim sensitivity --grade severe --samples 64",
         "popsim sensitivity --area 0.8 --parameters lv_es,heart_period,d_base_ao --out s.csv")
def sensitivity(
    area: Optional[float] = _option(None, help="Aortic opening area in cm2.", panel=MODEL,
                                    metavar="CM2"),
    grade: Optional[Grade] = _option(None, help="Or a stenosed grade: its band's middle area.",
                                     panel=MODEL),
    case: Optional[int] = _option(None, help="Or the paper's case.", panel=MODEL,
                                  metavar="1..5"),
    valve: Valve = _valve_option(),
    spec: Optional[Path] = _option(None, help="Cohort definition (TOML): the parameters and "
                                   "their ranges.", panel=MODEL),
    set_: list[str] = _set_option("Fix one parameter for every run; repeatable."),
    samples: int = _option(64, help="Saltelli base samples N, a power of two; the model runs "
                           "N (D + 2) times for D parameters.", panel=COHORT),
    parameters: Optional[str] = _option(None, help="Comma list of the definition's parameters "
                                        "to study (default: all it varies).", panel=COHORT),
    seed: int = _option(0, help="Seed of the Sobol sequence's scrambling and bootstrap.",
                        panel=COHORT),
    out: Path = _option(Path("sobol.parquet"), help="Indices, .parquet or .csv.",
                        panel=OUTPUT),
    overwrite: bool = _overwrite_option(),
    quiet: bool = _flag(False, "--quiet", "No progress output.", OUTPUT),
    threads: Optional[int] = _option(None, help="Threads (default: all cores).",
                                     panel=SCALE_OUT),
    device: Device = _device_option(),
):
    """Sobol first-order and total indices (SALib) of mean gradient and peak velocity to each
    varied parameter, with 95% intervals; each row also records the area, N, runs, seed and
    the parameter's bounds."""
    from popsim.virtual_cohort.members import set_threads
    from popsim.progress import Progress
    from popsim.analysis.sobol import (
        check_base_samples, cohort_evaluator, describe_indices, problem_from_spec, run_count,
        sobol_indices,
    )

    request, where = _sensitivity_request(area, grade, case, valve, spec, set_, seed, device,
                                          out, overwrite)
    set_threads(threads)
    names = parameters.split(",") if parameters else None
    problem = problem_from_spec(request.spec, names, tuple(request.sets))
    check_base_samples(samples)
    runs = run_count(problem, samples)
    if not quiet:
        print(f"popsim sensitivity: {where}, valve {request.valve.upper()}, N = {samples} base "
              f"samples x (D = {problem['num_vars']} parameters + 2) = {runs} runs, seed {seed}",
              file=sys.stderr)
    progress = Progress(runs, quiet=quiet)
    try:
        indices = sobol_indices(problem, cohort_evaluator(request, problem, progress=progress),
                                samples, seed)
    finally:
        progress.close()
    table = describe_indices(indices, problem, request, samples, seed)
    shown = table[["output", "parameter", "S1", "S1_conf", "ST", "ST_conf", "low", "high"]]
    print(shown.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    _write_table(table, out)
    print(f"wrote {out}")


def _results_figure(kind: str, results: Path, color_by: str | None, by: str | None):
    """The figure of a results file: gradient-area, distributions, Sobol bars or a trial's."""
    from popsim.analysis.summaries import read_results
    from popsim.errors import InputError
    from popsim.plots import figures as plots
    if kind == "gradient-area":
        frame = read_results(results, ["status", "area_cm2", "ao_mean_gradient_mmhg",
                                       "ao_peak_velocity_m_s"])
        if color_by is not None and color_by not in frame.columns:
            raise InputError("color-by", "a column of the results table", color_by)
        return plots.gradient_vs_area(frame, color_by=color_by)
    if kind == "distributions":
        frame = read_results(results, ["status", "grade", "ao_mean_gradient_mmhg",
                                       "ao_peak_velocity_m_s", "stroke_volume_ml",
                                       "cardiac_output_l_min"])
        if by is not None and by not in frame.columns:
            raise InputError("by", "a column of the results table", by)
        return plots.distributions(frame, by=by)
    if kind in ("trial", "before-after"):
        from popsim.plots import trial as trial_plots
        frame = read_results(results, ["status"])
        if kind == "trial":
            return trial_plots.residual_gradient(frame, by or "d_base_ao")
        return trial_plots.before_after(frame)
    return plots.sobol_bars(read_results(results, ["output", "parameter", "S1", "ST"]))


def _waveform_figure(valve, case: int, member: str | None):
    """The last beat's PV loop and waveforms of the paper's case, or of a cohort member."""
    from popsim.plots import figures as plots
    if member is not None:
        from popsim.virtual_cohort.member import simulate_member_row
        result, title = simulate_member_row(member, waveform=True), f"cohort member {member}"
    else:
        from popsim.patient.simulate import simulate as run
        result = run(valve=valve.value, case=case, waveform=True)
        title = f"{valve.value}, case {case}"
    return plots.waveforms(result.waveform, f"popsim {title}: last beat")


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
    out: Optional[Path] = _option(None, help="Image file, .png, .svg or .pdf (default "
                                  "KIND.png).", panel=OUTPUT),
    overwrite: bool = _overwrite_option(),
    color_by: Optional[str] = _option(None, help="gradient-area: colour the members by this "
                                      "column, e.g. flow_gradient_class.", panel=OUTPUT),
    by: Optional[str] = _option(None, help="distributions: group by this column (default "
                                "grade, or area_cm2 for a sweep); trial: d_base_ao (default) or "
                                "bsa_m2 on the x axis.", panel=OUTPUT),
    valve: Valve = _valve_option("Waveforms"),
    case: int = _option(1, help="waveforms: the paper's case.", panel="Waveforms",
                        metavar="1..5"),
    member: Optional[str] = _option(None, help="waveforms: FILE.parquet:ROW of a cohort instead "
                                    "of the paper's case.", panel="Waveforms",
                                    metavar="FILE:ROW"),
):
    """Figures for papers, with units, n, valve model and seed: gradient and jet velocity
    against area with the population band and guideline thresholds, distributions per
    group, PV loop and waveforms with valve opening and closing marked, Sobol indices."""
    from popsim.plots import figures as plots
    from popsim.errors import InputError
    from popsim.io.guard import check_output_path

    out = out or Path(f"{kind.value}.png")
    check_output_path(out, "out", plots.FORMATS, overwrite=overwrite)
    if kind.value != "waveforms" and results is None:
        raise InputError("RESULTS", f"a results file for {kind.value}")
    if kind.value == "waveforms":
        figure = _waveform_figure(valve, case, member)
    else:
        figure = _results_figure(kind.value, results, color_by, by)
    with _writing(out):
        plots.save(figure, out)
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
    targets: Optional[list[str]] = _option(None, help="Targets TOML file, or the name of a "
                                           "shipped one (default seas_low_gradient_severe); "
                                           "repeatable, each file on the members it describes.",
                                           panel=MODEL),
    out: Optional[Path] = _option(None, help="The weighted table (default "
                                  "RESULTS-calibrated.parquet).", panel=OUTPUT),
    figure: Optional[Path] = _option(None, help="The fit per observable, PNG, SVG or PDF "
                                     "(default RESULTS-calibrated.png).", panel=OUTPUT),
    overwrite: bool = _overwrite_option(),
):
    """Maximum-entropy weights for the members of a cohort so that the weighted cohort has a
    real population's published means and standard deviations (and correlations), each
    allowed to miss by its standard error; writes the table with a weight column (which
    popsim analyze and popsim plot honour) and prints the fit per observable with the effective
    sample size."""
    from popsim.calibration.observables import observable
    from popsim.calibration.population import describe_fit, fit_population, weighted_table
    from popsim.calibration.targets import load_targets
    from popsim.io.files import write_table_atomically
    from popsim.io.read import read_table
    from popsim.plots import figures as plots

    out = out or _default_output(results, "-calibrated.parquet", "RESULTS")
    figure = figure or out.with_suffix(".png")
    _check_table_and_figure(out, figure, (results,), overwrite)
    chosen = [load_targets(t) for t in targets or [None]]
    table = read_table(results)
    frame = table.to_pandas()
    fit = fit_population(frame, chosen)
    print(describe_fit(fit))
    usable = fit.usable
    panels = [{"name": t.observable, "unit": t.unit, "mean": t.mean, "sd": t.sd,
               "values": observable(t.observable).values(frame)[usable]}
              for t in chosen[0].targets]
    with _writing(out, figure):
        write_table_atomically(weighted_table(table, fit, chosen), out)
        plots.save(plots.population_fit(panels, fit.weight[usable], chosen[0].name), figure)
    print(f"wrote {out} and {figure}")


@command("Fit a cohort definition whose unweighted draws match a real population.",
         "popsim calibrate definition wide.parquet --targets seas_low_gradient_severe "
         "--out fitted.toml",
         "popsim calibrate definition wide-severe.parquet wide-moderate.parquet --targets "
         "a.toml --targets b.toml --iterations 4 --members 3000 --out fitted.toml",
         group=calibrate_app, name="definition")
def calibrate_definition(
    results: list[Path] = typer.Argument(..., help="Wide cohort Parquet files, drawn from one "
                                         "definition (docs/population.md).", metavar="WIDE"),
    targets: list[str] = _option(..., help="Targets TOML file, or the name of a shipped one; "
                                 "repeatable, each file on the members it describes (its "
                                 "[population] sex and grades).", panel=MODEL),
    out: Path = _option(..., help="The fitted definition (TOML).", panel=OUTPUT),
    fit: Optional[str] = _option(None, help="Parameters to fit, comma-separated (default: "
                                 "those the wide definition draws uniformly over a range).",
                                 panel=MODEL, metavar="NAMES"),
    iterations: int = _option(3, help="Fits at most (each draws and runs a cohort).",
                              panel=SOLVER),
    accept: float = _option(defaults.ACCEPT_SHARE, help="Stop where an iteration's cohort "
                            "needs weights of an effective size of at least this share of its "
                            "members (in (0, 1]; 1: run every iteration).", panel=SOLVER,
                            metavar="SHARE"),
    members: Optional[int] = _option(None, help="Members of each iteration's cohort, shared "
                                     "among the wide files in proportion to their sizes "
                                     "(default: as many as the wide files).", panel=COHORT),
    seed: int = _option(1, help="Seed of the iterations' cohorts (iteration k: seed + k).",
                        panel=COHORT),
    resume: bool = _flag(False, "--resume", "Continue an interrupted calibration: finished "
                         "iterations are read from OUT.iterations/.", OUTPUT),
    threads: Optional[int] = _option(None, help="Threads (default: all cores).",
                                     panel=SCALE_OUT),
    couple_body: bool = _flag(False, "--couple-body", "Couple body size to the fitted "
                              "parameters in the copula (its marginals kept): a bigger body "
                              "with a bigger stroke volume, where the targets say so "
                              "(docs/population.md).", MODEL),
    quiet: bool = _flag(False, "--quiet", "No progress output.", OUTPUT),
    overwrite: bool = _overwrite_option(),
):
    """Fit the wide definition's parameters so that an unweighted cohort drawn from the new
    definition has the targets' means and SDs: maximum-entropy weights, each parameter's
    weighted draws fitted by maximum likelihood (normal or lognormal, truncated to the wide
    range), their dependence as a Gaussian copula; then a cohort is drawn from the fit and
    weighted again, until the weights are near equal or --iterations are done. Writes the last
    iteration's definition; each fitted number's source says how it was obtained."""
    from popsim.calibration.definition_run import DefinitionRun
    from popsim.virtual_cohort.members import set_threads

    run = DefinitionRun.prepare(results, [t for t in targets], out, fit, iterations, members,
                                seed, resume, quiet, accept, couple_body, overwrite)
    set_threads(threads)
    print(run.execute())


WALKERS_HELP = ("emcee walkers: even, and at least twice the parameters the posterior is over "
                "(the definition's varying ones and the area).")
STEPS_HELP = ("emcee steps, >= 20; the first half is burn-in. A chain shorter than 50 "
              "autocorrelation times (emcee's rule) is warned of.")
POSTERIOR_MEMBERS_HELP = ("Posterior draws written as members, at most (the thinned chain's "
                          "distinct draws, where it holds fewer).")
POSTERIOR_OUT_HELP = ("The posterior members, a cohort table: distinct draws of the thinned "
                      "chain (default PATIENT-posterior.parquet in this folder).")


@command("The posterior of one patient's parameters from their measurements.",
         "popsim calibrate patient patient.toml --out posterior.parquet",
         "popsim calibrate patient patient.toml --valve M1 --steps 200 --walkers 32",
         group=calibrate_app, name="patient")
def calibrate_patient(
    patient: Path = typer.Argument(..., help="The patient's TOML: sex, height, weight and "
                                   "measurements with their sd (docs/calibration.md).",
                                   metavar="PATIENT"),
    valve: Valve = _valve_option(),
    spec: Optional[Path] = _option(None, help=SPEC_HELP + " Its distributions are the prior.",
                                   panel=MODEL),
    walkers: int = _option(32, help=WALKERS_HELP, panel=SOLVER),
    steps: int = _option(400, help=STEPS_HELP, panel=SOLVER),
    members: int = _option(500, help=POSTERIOR_MEMBERS_HELP, panel=OUTPUT),
    seed: int = _option(0, help="Seed of the walkers' start and moves.", panel=COHORT),
    out: Optional[Path] = _option(None, help=POSTERIOR_OUT_HELP, panel=OUTPUT),
    figure: Optional[Path] = _option(None, help="Corner plot, PNG, SVG or PDF (default "
                                     "PATIENT-posterior.png).", panel=OUTPUT),
    quiet: bool = _flag(False, "--quiet", "No progress output.", OUTPUT),
    overwrite: bool = _overwrite_option(),
):
    """A posterior over the cohort definition's uncertain parameters and the aortic opening
    area given one patient's measurements (Gaussian errors), by emcee's ensemble sampler with
    each move one cohort-kernel call; writes posterior draws as a cohort table (every popsim
    command reads it), a corner plot, and which parameters the data identify."""
    from popsim.calibration.patient import (
        PatientModel, parse_patient, posterior_table, read_patient, sample_posterior,
    )
    from popsim.errors import InputError
    from popsim.cohorts.spec import load_spec
    from popsim.io.files import write_table_atomically
    from popsim.progress import Progress
    from popsim.plots import figures as plots

    out = out or Path(_default_output(patient, "-posterior.parquet", "PATIENT").name)
    figure = figure or out.with_suffix(".png")
    _check_table_and_figure(out, figure, (patient,), overwrite)
    if members < 1:
        raise InputError("members", "an integer >= 1", members)
    model = PatientModel(parse_patient(read_patient(patient)), valve.value, load_spec(spec))
    progress = Progress(steps, quiet=quiet)
    try:
        with progress.stage("emcee steps", steps, "steps") as advance:
            posterior = sample_posterior(model, walkers, steps, seed, advance)
    finally:
        progress.close()
    summary = _print_posterior(posterior)
    table, check = posterior_table(model, posterior, members, seed,
                                   " ".join(["popsim", *sys.argv[1:]]))
    _print_predictive_check(check)
    with _writing(out, figure):
        write_table_atomically(table, out)
        plots.save(plots.corner(posterior.samples, posterior.names,
                                summary["identified"].tolist()), figure)
    print(f"wrote {out} ({table.num_rows} members: the distinct draws of the chain thinned "
          f"every {posterior.thin} steps, of --members {members}) and {figure}")


def _print_posterior(posterior):
    """The posterior's summary, what the data leave unidentified and, for a chain that meets
    emcee's rule, its convergence (a shorter one was warned of); returns the summary."""
    summary = posterior.summary()
    print(summary.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(f"{posterior.evaluations} model runs; not identified by these data: " + (", ".join(
        summary.parameter[~summary.identified]) or "none"))
    if posterior.converged:
        print(posterior.convergence_text())
    return summary


def _print_predictive_check(check) -> None:
    """Each measurement beside the posterior's prediction of it, with its percentile there."""
    print("posterior predictive check (members' values plus each measurement's error):")
    for r in check.itertuples():
        verdict = "" if r.reproduced else "  <- not reproduced (outside the central 95%)"
        print(f"  {r.observable:<32} measured {r.measured:8.3g} ± {r.sd:<6.3g} predicted "
              f"{r.predicted_median:8.3g} [{r.predicted_low_90:.3g}, {r.predicted_high_90:.3g}]"
              f"  percentile {r.percentile:5.1f}{verdict}")


@command("Predict a posterior's patients with a new valve, heart rate or contractility.",
         "popsim whatif patient-posterior.parquet --area 1.6",
         "popsim whatif patient-posterior.parquet --area 1.2,1.6,2.0 --out predictions.csv",
         "popsim whatif patient-posterior.parquet --heart-rate 100 --contractility 1.3")
def whatif(
    posterior: Path = typer.Argument(..., help="A posterior (popsim calibrate patient) or any "
                                     "cohort table.", metavar="POSTERIOR"),
    area: Optional[str] = _option(None, help="Aortic opening areas in cm2, a comma list (a "
                                  "prosthesis' effective area).", panel=MODEL, metavar="CM2"),
    heart_rate: Optional[float] = _option(None, help="Heart rate for everyone, 1/min (a "
                                          "stress test).", panel=MODEL),
    contractility: Optional[float] = _option(None, help="Factor on the LV end-systolic "
                                             "elastance.", panel=MODEL),
    out: Optional[Path] = _option(None, help="Predictions, .parquet or .csv (default "
                                  "POSTERIOR-whatif.csv).", panel=OUTPUT),
    overwrite: bool = _overwrite_option(),
):
    """Re-simulate every member of the table as calibrated and under each change asked (each
    area of --area on its own; --heart-rate and --contractility together), and report the
    predicted Doppler mean gradient, peak velocity, stroke volume, systolic and LV systolic
    pressure and cardiac output: median and 90% interval over the members."""
    from popsim.analysis.summaries import read_results
    from popsim.calibration.whatif import Scenario, format_predictions, predict

    out = out or _default_output(posterior, "-whatif.csv", "POSTERIOR")
    _check_table_target(out, (posterior,), overwrite)
    scenarios = [Scenario()]
    if area is not None:
        scenarios += [Scenario(area_cm2=a) for a in _parse_areas(area)]
    if heart_rate is not None or contractility is not None:
        scenarios.append(Scenario(heart_rate_bpm=heart_rate, contractility=contractility))
    for scenario in scenarios:
        scenario.check()
    frame = read_results(posterior, ["status"], field="POSTERIOR")
    predictions = predict(frame, scenarios)
    print(format_predictions(predictions))
    _write_table(predictions, out)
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
    prosthesis: list[str] = _option([], "--prosthesis", help="A shipped family ("
                                    + ", ".join(_shipped_families()) + ") or a catalogue "
                                    ".toml file (cohorts/prostheses/ shows the format); "
                                    "repeatable.", panel=MODEL),
    catalogue: list[Path] = _option([], "--catalogue", help="A catalogue .toml file of your "
                                    "own (the same as --prosthesis FILE); repeatable.",
                                    panel=MODEL),
    seed: int = _option(0, help="Seed of the effective areas drawn from each size's "
                        "distribution.", panel=COHORT),
    out: Optional[Path] = _option(None, help="Trial table, .parquet (default "
                                  "COHORT-trial.parquet).", panel=OUTPUT),
    resume: bool = _flag(False, "--resume", "Continue an interrupted trial of the same "
                         "request: only the missing chunks are computed.", OUTPUT),
    overwrite: bool = _overwrite_option(),
    chunk_size: Optional[int] = _option(None, help="Pairs of member and prosthesis per saved "
                                        "chunk (default 250).", panel=OUTPUT),
    quiet: bool = _flag(False, "--quiet", "No progress output.", OUTPUT),
    threads: Optional[int] = _option(None, help="Threads (default: all cores).",
                                     panel=SCALE_OUT),
):
    """Size each member of the cohort a prosthesis of every family asked for (the size its
    annulus calls for on the family's chart), draw its effective orifice area from that
    size's distribution, and run its own heart, vessels and heart rate to steady state with
    it: one row per member and prosthesis, with the mismatch (VARC-3), the measures after and
    their change from before (docs/valve_replacement.md). Members no size fits are rows of
    status not_sized, with the reason."""
    from popsim.errors import InputError

    if not prosthesis and not catalogue:
        raise InputError("prosthesis", "given at least once (" + ", ".join(
            _shipped_families()) + " or a catalogue file)")
    _run_trial(cohort, (prosthesis, catalogue), seed,
               out or _default_output(cohort, "-trial.parquet", "COHORT"), resume, chunk_size,
               quiet, threads, overwrite)


def _run_trial(cohort: Path, families: tuple[list, list], seed: int, out: Path, resume: bool,
               chunk_size: int | None, quiet: bool, threads: int | None,
               overwrite: bool = False) -> None:
    """Run a trial (popsim.prosthesis.trial) here, with its progress and its one-line report."""
    from popsim.prosthesis.trial import CHUNK_SIZE, load_trial_request, prepare_trial, run_trial
    from popsim.progress import Progress
    from popsim.virtual_cohort.members import set_threads

    used = set_threads(threads)
    request = load_trial_request(cohort, families[0], seed,
                                 CHUNK_SIZE if chunk_size is None else chunk_size, families[1])
    plan = prepare_trial(request, out, resume, overwrite)
    progress = Progress(request.size, quiet=quiet)
    if not quiet:
        print(f"popsim implant: {request.n} members x {len(request.prostheses)} prostheses ("
              + ", ".join(p.name for p in request.prostheses) + f"), seed {seed}, {used} "
              f"threads -> {out}", file=sys.stderr)
    try:
        run_trial(request, out, resume=resume, progress=progress,
                  command=" ".join(["popsim", *sys.argv[1:]]), plan=plan)
    except KeyboardInterrupt:
        progress.close()
        _say_interrupted(out, "chunks")
    finally:
        progress.close()
    if not quiet:
        print(f"wrote {out}", file=sys.stderr)


@command("Every model parameter: unit, default, allowed range, source.",
         "popsim parameters",
         "popsim parameters --json > parameters.json")
def parameters(
    as_json: bool = _flag(False, "--json", "Print a JSON list of objects instead of a table.",
                          OUTPUT),
) -> None:
    """List the model's parameters: name, nominal value, unit, allowed range, meaning and
    source (the names --set and a cohort definition take)."""
    from popsim.model.parameters import PARAMETER_TABLE
    if as_json:
        print(json.dumps([{"name": p.name, "value": p.value, "unit": p.unit,
                           "low": _finite_or_none(p.low), "high": _finite_or_none(p.high),
                           "low_inclusive": p.low_inclusive, "range": p.range_text,
                           "description": p.description, "source": p.source}
                          for p in PARAMETER_TABLE], indent=1, allow_nan=False))
        return
    from rich.console import Console
    from rich.table import Table
    table = Table(title="popsim parameters (--set NAME=VALUE; cohort definitions)",
                  title_justify="left", show_lines=False)
    for column in ("name", "value", "unit", "allowed range", "meaning", "source"):
        table.add_column(column, overflow="fold")
    for p in PARAMETER_TABLE:
        table.add_row(p.name, f"{p.value:g}", p.unit, p.range_text.removesuffix(p.unit).strip(),
                      p.description, p.source)
    Console(width=max(Console().width, 160), soft_wrap=False).print(table)


@command("A popsim table as CSV.",
         "popsim export all.parquet --out all.csv",
         "popsim export dask-run.parquet/ --out run.csv")
def export(
    results: Path = typer.Argument(..., help="A popsim Parquet file (cohort, sweep, summary, "
                                   "Sobol indices) or a Dask run's dataset directory.",
                                   metavar="RESULTS"),
    out: Optional[Path] = _option(None, help="CSV file (default RESULTS with .csv).",
                                  panel=OUTPUT),
    overwrite: bool = _overwrite_option(),
):
    """Write a popsim table as CSV (one header line; categories as their names; NaN as an
    empty field), for tools that do not read Parquet. Units: docs/columns.md."""
    from popsim.io.files import write_csv_atomically
    from popsim.io.guard import check_not_an_input, check_output_path
    from popsim.io.read import read_table

    out = out or _default_output(results, ".csv", "RESULTS")
    check_not_an_input(out, (results,))
    check_output_path(out, "out", (".csv",), overwrite=overwrite)
    table = read_table(results)
    with _writing(out):
        write_csv_atomically(table, out)
    print(f"wrote {out} ({table.num_rows} rows, {table.num_columns} columns)")


@command("popsim against scipy (and numbalsoda) at matched accuracy.",
         "popsim bench --quick", "popsim bench --json bench.json")
def bench(
    quick: bool = _flag(False, "--quick", "Two members and a short tolerance ladder (about a "
                        "minute).", OUTPUT),
    as_json: Optional[Path] = _option(None, "--json", help="Also write the results as JSON to "
                                      "this file.", panel=OUTPUT),
    overwrite: bool = _overwrite_option(),
):
    """popsim against scipy's solve_ivp (RK45, LSODA) and, where it is installed, numbalsoda
    (DOP853, LSODA; valve model 1 only, it has no events) on the same model and members, in
    one process: error against a tight reference, time per member, evaluations, steps, and the
    ratio at matched accuracy."""
    import importlib.util

    from popsim.bench.comparison import matched_text, run_benchmark
    from popsim.errors import RunFailed
    if importlib.util.find_spec("scipy") is None:
        raise RunFailed("popsim bench compares popsim with scipy's solve_ivp, and scipy is not "
                        'installed: pip install scipy (or pip install ".[test]")')
    if as_json is not None:
        from popsim.io.guard import check_output_path
        check_output_path(as_json, "json", (".json",), overwrite=overwrite)
    print("popsim bench" + (" --quick" if quick else "") + ": 10 beats per member, compile "
          "time excluded (every method runs once first)")
    report = run_benchmark(quick=quick)
    print(matched_text(report["matched"]))
    if as_json is not None:
        from popsim.io.files import atomic_path
        with atomic_path(as_json) as tmp:
            tmp.write_text(json.dumps(report, indent=1))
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


INTERRUPTED = 130  # the exit code of a run ended by Ctrl-C or SIGTERM


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _say_interrupted(out: Path, what: str, dataset: bool = False) -> None:
    """What an interrupted run leaves: its finished chunks to resume, or nothing yet."""
    if dataset:
        from popsim.cluster.dataset import DatasetStore as Store
    else:
        from popsim.io.chunks import ChunkStore as Store
    progress_saved = Store.saved_parts(out)
    if progress_saved:
        print(f"\ninterrupted: the {len(progress_saved)} finished {what} are kept in "
              f"{out}.parts; rerun the same command with --resume to complete it",
              file=sys.stderr)
    else:
        import shutil
        from popsim.io.chunks import parts_directory
        shutil.rmtree(parts_directory(out), ignore_errors=True)  # its manifest only
        print(f"\ninterrupted before any of the {what} was finished: nothing was saved (rerun "
              "the same command to start again)", file=sys.stderr)
    _end_interrupted()


def _end_interrupted() -> None:
    """Exit 130. A kernel call the signal cut short runs on in a thread of its own
    (popsim.solver.call_interruptibly); whatever was saved is saved and the locks are
    released by now, so the process ends at once rather than wait for it."""
    engine = sys.modules.get("popsim.solver")
    if engine is not None and engine.kernel_running():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(INTERRUPTED)
    sys.exit(INTERRUPTED)


def _fail_interrupted() -> None:
    print("popsim: error: interrupted", file=sys.stderr)
    _end_interrupted()


def _field_name(field: str) -> str:
    if field in ARGUMENT_FIELDS:
        return f"argument {ARGUMENT_FIELDS[field]}"
    return f"--{field}" if field in OPTION_FIELDS else field


def _printable_streams() -> None:
    """Standard output and error that cannot encode popsim's units and signs (an ASCII
    terminal: LC_ALL=C without UTF-8 mode) write them as escapes instead of failing."""
    for stream in (sys.stdout, sys.stderr):
        try:
            "\u00b1\u00b5\u00b2\u2013".encode(stream.encoding or "ascii")
        except (UnicodeEncodeError, LookupError):
            try:
                stream.reconfigure(errors="backslashreplace")
            except (AttributeError, ValueError):  # not a text stream popsim can reconfigure
                pass


def _matplotlib_config_quietly() -> None:
    """Where matplotlib's configuration folder cannot be created (an unwritable or missing
    home), point MPLCONFIGDIR at a temporary folder, as matplotlib would itself, so that its
    two warning lines about it do not precede popsim's output."""
    if os.environ.get("MPLCONFIGDIR"):
        return
    try:
        base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
        folder = Path(os.path.abspath(Path(base) / "matplotlib"))
        while not folder.exists() and folder != folder.parent:  # what matplotlib would create
            folder = folder.parent
        if folder.is_dir() and os.access(folder, os.W_OK | os.X_OK):
            return
    except (OSError, RuntimeError):  # RuntimeError: no home directory at all
        pass
    import atexit
    import shutil
    import tempfile
    os.environ["MPLCONFIGDIR"] = tempfile.mkdtemp(prefix="popsim-matplotlib-")
    atexit.register(shutil.rmtree, os.environ["MPLCONFIGDIR"], ignore_errors=True)


CHOICE_ERROR = re.compile(r"Invalid value for '([^']+)': (?:Value error, )?'(.*?)' is not "
                          r"one of (.*?)\.?$")


def _choice_message(err) -> str | None:
    """A bad choice (--grade sever) in popsim's words, with the nearest choice; None for
    other usage errors."""
    from popsim.errors import did_you_mean
    found = CHOICE_ERROR.match(err.format_message().strip())
    if found is None:
        return None
    option, given, listed = found.groups()
    names = re.findall(r"'([^']*)'", listed)
    return (f"{option} must be one of {', '.join(names)} (got {given!r}"
            f"{did_you_mean(given, names)})")


def main(argv: list[str] | None = None) -> None:
    """Console entry point: bad input ends in one line and exit code 2, a run that cannot give
    its result in one line and exit code 1, Ctrl-C in exit code 130; --debug (or POPSIM_DEBUG=1)
    shows the traceback of anything unexpected."""
    from popsim.errors import InputError, RunFailed

    _printable_streams()
    _matplotlib_config_quietly()
    global _debug
    _debug = os.environ.get(DEBUG_VARIABLE, "0") not in ("", "0")
    command = typer.main.get_command(app)
    previous = warnings.showwarning
    warnings.showwarning = _show_warning
    if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:  # a kill ends as Ctrl-C does:
        signal.signal(signal.SIGTERM, _interrupt)          # what is saved stays, locks go
    try:
        code = command.main(args=argv, prog_name="popsim", standalone_mode=False)
        if code == INTERRUPTED:  # typer turns a KeyboardInterrupt into a returned 130
            raise KeyboardInterrupt
    except InputError as err:
        got = "" if err.got is None else f" (got {err.got!r})"
        _fail(f"{_field_name(err.field)} must be {err.allowed}{got}")
    except USAGE_ERROR as err:
        if type(err).__name__ in NO_ARGS_IS_HELP:
            command.main(args=["--help"], prog_name="popsim", standalone_mode=False)
            sys.exit(0)
        _fail(_choice_message(err) or err.format_message().replace("\n", " "))
    except (typer.Abort, KeyboardInterrupt):
        _fail_interrupted()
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
