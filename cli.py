"""popsim's command line (typer). Parses and validates, calls popsim, reports."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Optional

import typer

try:  # typer >= 0.20 carries its own copy of click
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - older typer on the public click
    from click import exceptions as click_exceptions

NO_ARGS_IS_HELP = getattr(click_exceptions, "NoArgsIsHelpError",
                          getattr(click_exceptions, "NoArgsIsHelp", None))

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="popsim: population simulator of aortic stenosis (Laubscher, Liebenberg & Herbst "
         "2022 closed-loop model, valve models M1, M2, M3).",
)

OPTION_FIELDS = {"valve", "case", "area", "beats", "method", "dt", "rtol", "atol",
                 "parameter-set", "set", "waveform", "member", "n", "grade", "seed", "spec",
                 "out", "resume", "threads", "steady-tol", "max-beats", "start", "chunk-size"}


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


def _format_value(value: float) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "-"
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.0f}"


@app.callback()
def _popsim() -> None:
    """popsim: population simulator of aortic stenosis."""


@app.command()
def simulate(
    valve: str = typer.Option("M3", help="Valve model: M1 (orifice), M2 (leaflet angle, "
                              "Korakianitis & Shi) or M3 (nozzle, Laubscher et al.)."),
    case: int = typer.Option(1, help="Stenosis case of the paper's Table cases: 1 none, "
                             "2 moderate, 3 severe, 4 very severe, 5 critical."),
    area: Optional[float] = typer.Option(None, help="Aortic opening area A_base*Ar_max in cm2, "
                                         "in (0, A_base] (4.79 cm2 for the 24.7 mm valve); "
                                         "replaces the case's stenosis."),
    beats: int = typer.Option(10, help="Beats to simulate from the paper's start (>= 2); the "
                              "last one is summarised."),
    method: str = typer.Option("tsit5", help="tsit5 (adaptive Tsitouras 5/4) or rk4 "
                               "(fixed-step classic Runge-Kutta)."),
    dt: Optional[float] = typer.Option(None, help="Fixed step of rk4 in s, in (0, 0.1] "
                                       "(default 1e-4 s); ignored by tsit5."),
    rtol: float = typer.Option(1e-4, help="Relative tolerance of tsit5 (> 0)."),
    atol: float = typer.Option(1e-6, help="Absolute tolerance of tsit5 (> 0), in the units "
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
                                         "of a cohort file (row number from 0) with its "
                                         "parameters, start and solver settings; the other "
                                         "model options are then ignored."),
):
    """Simulate the paper's patient (or one cohort member) and print its last beat."""
    from popsim.errors import InputError
    from popsim.simulate import simulate as run
    from popsim.summaries import COUNTER_DEFINITIONS, SUMMARY_UNITS

    if waveform is not None and waveform.suffix != ".parquet":
        raise InputError("waveform", "a path ending in .parquet", str(waveform))
    if member is not None:
        from popsim.member import simulate_member_row
        result = simulate_member_row(member, waveform=waveform is not None)
        case, area = None, None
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
        print(json.dumps({k: (None if isinstance(v, float) and math.isnan(v) else v)
                          for k, v in record.items()}))
        return
    if member is not None:
        title = f"popsim {result.valve}, cohort member {member}"
    else:
        title = f"popsim {result.valve}, " + (f"case {case}" if area is None
                                             else f"aortic opening {area:g} cm2")
    print(f"{title}: beat {result.beats} of {result.beats}, status {result.status}"
          + (f" ({result.status_detail})" if result.status_detail else ""))
    width = max(map(len, result.summary)) + 2
    for name, value in result.summary.items():
        print(f"  {name:<{width}}{_format_value(value):>12}  {SUMMARY_UNITS[name]}")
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
    valve: str = typer.Option("M3", help="Valve model M1, M2 or M3."),
    seed: int = typer.Option(0, help="Seed of numpy.random.default_rng: the same seed and n "
                             "give the same rows, whatever the threads or chunks."),
    spec: Optional[Path] = typer.Option(None, help="Cohort definition (TOML); default: the "
                                        "adult aortic-stenosis cohort of "
                                        "cohorts/adult_aortic_stenosis.toml."),
    set_: list[str] = typer.Option([], "--set", help="NAME=VALUE: fix one parameter for every "
                                   "member; repeatable."),
    out: Optional[Path] = typer.Option(None, help="Output Parquet file (default GRADE.parquet, "
                                       "case-N.parquet or all.parquet)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted run of the "
                                "same request: only the missing chunks are computed."),
    threads: Optional[int] = typer.Option(None, help="Threads (default: all cores)."),
    steady_tol: float = typer.Option(1e-3, help="Steady state: largest beat-to-beat relative "
                                     "change of the summary, in (0, 1)."),
    max_beats: int = typer.Option(30, help="Beats at most; a member still above --steady-tol "
                                  "then is written with status not_converged."),
    rtol: float = typer.Option(1e-5, help="Relative tolerance of tsit5 (> 0). The cohort "
                               "default is below the paper's 1e-4, where the beat summaries "
                               "carry up to 0.5% of noise from beat to beat: more than the "
                               "steady-state tolerance."),
    atol: float = typer.Option(1e-7, help="Absolute tolerance of tsit5 (> 0)."),
    start: str = typer.Option("limit-cycle", help="limit-cycle (the nominal patient's periodic "
                              "state, rescaled to each member's blood volume) or paper (the "
                              "paper's start)."),
    chunk_size: int = typer.Option(250, help="Members per kernel call and per row group."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress output."),
):
    """Simulate a virtual cohort to steady state: one Parquet row per member."""
    from popsim.cohort import CohortRequest, Progress, set_threads
    from popsim.engine import SolverSettings
    from popsim.errors import InputError
    from popsim.runner import run_to_parquet
    from cohorts.spec import load_spec

    if grade is None and case is None:
        grade = "severe"
    if out is None:
        out = Path(f"{grade}.parquet" if grade is not None else f"case-{case}.parquet")
    if out.suffix != ".parquet":
        raise InputError("out", "a path ending in .parquet", str(out))
    request = CohortRequest(
        n=n, grade=grade, case=case, valve=valve, seed=seed, spec=load_spec(spec),
        sets=_parse_sets(set_), settings=SolverSettings(rtol=rtol, atol=atol),
        steady_tol=steady_tol, max_beats=max_beats, start=start, chunk_size=chunk_size)
    used = set_threads(threads)
    progress = Progress(request.size, quiet=quiet, tty=sys.stderr.isatty(),
                        write=lambda text: (sys.stderr.write(text), sys.stderr.flush()))
    if not quiet:
        print(f"popsim cohort: {request.size} members ({', '.join(request.groups)}), valve "
              f"{request.valve.upper()}, seed {seed}, {used} threads -> {out}", file=sys.stderr)
    try:
        run_to_parquet(request, out, resume=resume, progress=progress,
                       command=" ".join(["popsim", *sys.argv[1:]]))
    except KeyboardInterrupt:
        print(f"\ninterrupted: the finished chunks are kept in {out}.parts; rerun the same "
              "command with --resume to complete it", file=sys.stderr)
        sys.exit(130)
    if not quiet:
        print(f"wrote {out}", file=sys.stderr)


def _fail(message: str) -> None:
    print(f"popsim: error: {message}", file=sys.stderr)
    sys.exit(2)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: usage errors and bad input end in one line and exit code 2."""
    from popsim.errors import InputError

    command = typer.main.get_command(app)
    try:
        command.main(args=argv, prog_name="popsim", standalone_mode=False)
    except InputError as err:
        field = f"--{err.field}" if err.field in OPTION_FIELDS else err.field
        got = "" if err.got is None else f" (got {err.got!r})"
        _fail(f"{field} must be {err.allowed}{got}")
    except click_exceptions.UsageError as err:
        if NO_ARGS_IS_HELP is not None and isinstance(err, NO_ARGS_IS_HELP):
            command.main(args=["--help"], prog_name="popsim", standalone_mode=False)
            sys.exit(0)
        _fail(err.format_message().replace("\n", " "))
    except typer.Abort:
        _fail("aborted")


if __name__ == "__main__":
    main()
