"""The command line's options: their choices (from the library's tables), help panels and
texts, and the typer options the commands share, in a module that needs no numba."""

from __future__ import annotations

import enum

import numpy as np
import typer

from popsim.cohorts.grades import GRADES
from popsim.devices import DEVICES
from popsim.model import defaults
from popsim.model.parameters import PARAMETER_SETS
from popsim.model.valve_models import VALVE_MODEL_TABLE


VALVE_NAMES = ", ".join(model.name for model in VALVE_MODEL_TABLE)
VALVE_HELP = "Valve model: " + "; ".join(f"{model.name}, {model.description}"
                                         for model in VALVE_MODEL_TABLE) + "."


def tolerance_text(value: float) -> str:
    """A tolerance as the help writes it: 1e-5, not 1e-05 or 0.00001."""
    return f"{value:.0e}".replace("e-0", "e-")


COHORT_RTOL_TEXT, COHORT_ATOL_TEXT = (tolerance_text(defaults.COHORT_RTOL),
                                      tolerance_text(defaults.COHORT_ATOL))
PAPER_RTOL_TEXT, PAPER_ATOL_TEXT = (tolerance_text(defaults.PAPER_RTOL),
                                    tolerance_text(defaults.PAPER_ATOL))


def choices(name: str, values) -> type[enum.Enum]:
    """An option's choices as an enumeration (typer lists them in the help and completes
    them in the shell); each member's name and value are the text the user types."""
    return enum.Enum(name, {value: value for value in values}, type=str)


Valve = choices("Valve", (model.name for model in VALVE_MODEL_TABLE))
Grade = choices("Grade", [*GRADES, "all"])
Method = choices("Method", defaults.METHOD_NAMES)
ParameterSet = choices("ParameterSet", PARAMETER_SETS)
Start = choices("Start", defaults.START_STRATEGIES)
Scheduler = choices("Scheduler", defaults.SCHEDULERS)
Device = choices("Device", DEVICES)
PlotKind = choices("PlotKind", defaults.PLOT_KINDS)


# Help panels: options grouped by what they decide.
MODEL, COHORT, SOLVER, OUTPUT, SCALE_OUT = "Model", "Cohort", "Solver", "Output", "Scale-out"



def help_text(text: str) -> str:
    """Help text as rich shows it: square brackets (units) escaped, not read as markup."""
    return text.replace("[", "\\[")


def examples_text(*lines: str) -> str:
    """A command's example block (its help epilog)."""
    return "[bold]Examples[/bold]\n\n" + "\n\n".join(f"  {help_text(line)}" for line in lines)


def flag(default: bool, name: str, help: str, panel: str):
    """An on/off option shown without a value placeholder."""
    return typer.Option(default, name, help=help_text(help), rich_help_panel=panel, metavar="")


def option(default, *names, help: str, panel: str, **kwargs):
    return typer.Option(default, *names, help=help_text(help), rich_help_panel=panel, **kwargs)


# ---------------------------------------------------------------- options shared by commands
def valve_option(panel: str = MODEL):
    return option(defaults.DEFAULT_VALVE, help=VALVE_HELP, panel=panel)


OVERWRITE_HELP = "Replace an existing output (without it, popsim refuses to write over one)."


def overwrite_option():
    return flag(False, "--overwrite", OVERWRITE_HELP, OUTPUT)


def device_option():
    return option("cpu", help="cpu (all cores) or cuda (one NVIDIA GPU; pip install "
                   "'popsim[cuda]'; docs/performance.md).", panel=SCALE_OUT)


def chunk_option(what: str):
    return option(None, help=f"Members per saved chunk and row group (default "
                   f"{defaults.CHUNK_SIZE:,} on the CPU, {defaults.CUDA_CHUNK_SIZE:,} on a "
                   f"GPU){what}.", panel=OUTPUT, show_default=False)


def set_option(help: str):
    return option([], "--set", help=help, panel=MODEL, metavar="NAME=VALUE")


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


WALKERS_HELP = ("emcee walkers: even, and at least twice the parameters the posterior is over "
                "(the definition's varying ones and the area).")
STEPS_HELP = ("emcee steps, >= 20; the first half is burn-in. A chain shorter than 50 "
              "autocorrelation times (emcee's rule) is warned of.")
POSTERIOR_MEMBERS_HELP = ("Posterior draws written as members, at most (the thinned chain's "
                          "distinct draws, where it holds fewer).")
POSTERIOR_OUT_HELP = ("The posterior members, a cohort table: distinct draws of the thinned "
                      "chain (default PATIENT-posterior.parquet in this folder).")


# ---------------------------------------------------------------- options given as text
def parse_sets(pairs: list[str]) -> dict[str, float]:
    """--set NAME=VALUE pairs as {name: value}."""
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


def parse_range(text: str, field: str) -> tuple[float, float]:
    """LOW:HIGH as two numbers."""
    from popsim.errors import InputError
    try:
        low, high = (float(part) for part in text.split(":"))
    except ValueError:
        raise InputError(field, "LOW:HIGH, two numbers", text) from None
    return low, high


def parse_areas(text: str) -> tuple[float, ...]:
    """--areas: LOW:HIGH:COUNT (evenly spaced, rounded to 6 decimals) or a comma list."""
    from popsim.virtual_cohort.request import AREAS_LIMIT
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
