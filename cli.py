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
                 "parameter-set", "set", "waveform"}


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
):
    """Simulate the paper's patient and print the summary of the last beat."""
    from popsim.simulate import simulate as run
    from popsim.summaries import COUNTER_DEFINITIONS, SUMMARY_UNITS

    if waveform is not None and waveform.suffix != ".parquet":
        from popsim.errors import InputError
        raise InputError("waveform", "a path ending in .parquet", str(waveform))
    result = run(valve=valve, case=case, area_cm2=area, beats=beats, method=method, dt=dt,
                 rtol=rtol, atol=atol, parameter_set=parameter_set,
                 overrides=_parse_sets(set_), waveform=waveform is not None)
    if waveform is not None:
        from popsim.io import write_waveform
        write_waveform(result, waveform)
    record = result.as_dict()
    record["case"] = case if area is None else None
    record["area_cm2"] = area
    if as_json:
        print(json.dumps({k: (None if isinstance(v, float) and math.isnan(v) else v)
                          for k, v in record.items()}))
        return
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
