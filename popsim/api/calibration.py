"""Calibration from Python, as the commands of the same names compute it: a cohort weighted to
a population's published statistics (calibrate population), a definition fitted to them
(calibrate definition), one patient's posterior (calibrate patient) and a table's members
with another valve, heart rate or contractility (whatif).

    import popsim
    weighted = popsim.calibrate_population("wide.parquet")     # .table, .fit, .report
    fitted = popsim.calibrate_definition("wide.parquet", "seas_low_gradient_severe",
                                         "fitted.toml")        # .path, .text, .report
    case = popsim.calibrate_patient("patient.toml", steps=200)  # .posterior, .summary,
                                                                # .members, .check
    popsim.whatif(case.members, areas=[1.6, 2.0])               # the predictions

Each checks its arguments before any work: an InputError names the argument and what it
allows, a missing input file is a FileNotFoundError. Each writes files only where asked
(``out=``, ``figure=``; calibrate definition's result is its file); ``report`` holds the text
the command line prints.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from popsim.api.arguments import (
    call_text, flag, integer, listed, path, path_or_none, real,
)
from popsim.errors import InputError
from popsim.io.outputs import check_table_and_figure
from popsim.model.defaults import (
    ACCEPT_SHARE, DEFAULT_VALVE, DEFINITION_ITERATIONS, DEFINITION_SEED, POSTERIOR_MEMBERS,
    POSTERIOR_STEPS, POSTERIOR_WALKERS,
)

if TYPE_CHECKING:
    from popsim.calibration.definition import Iteration
    from popsim.calibration.population import PopulationFit
    from popsim.calibration.posterior import Posterior

__all__ = ["DefinitionCalibration", "PatientCalibration", "PopulationCalibration",
           "calibrate_definition", "calibrate_patient", "calibrate_population",
           "whatif"]



def _frame_of(table, out: Path | None) -> pd.DataFrame:
    """An Arrow table as popsim.read reads it back (categories, units, metadata): ``out``
    where it was written there, else through a temporary file."""
    from popsim.io.files import write_table_atomically
    from popsim.io.read import read
    if out is not None:
        return read(out)
    with tempfile.TemporaryDirectory(prefix="popsim-") as folder:
        path = Path(folder) / "table.parquet"
        write_table_atomically(table, path)
        return read(path)


def _arrow_of(frame: pd.DataFrame):
    """A DataFrame that popsim.read gave, as the Arrow table of its file (its popsim
    metadata from ``frame.attrs``)."""
    import pyarrow as pa

    from popsim.io.files import METADATA_PREFIX, with_metadata
    meta = {METADATA_PREFIX + key: value if isinstance(value, str) else json.dumps(value)
            for key, value in frame.attrs.get("popsim", {}).items()}
    return with_metadata(pa.Table.from_pandas(frame, preserve_index=False), meta)


# ------------------------------------------------------------------ calibrate population

@dataclass(frozen=True)
class PopulationCalibration:
    table: pd.DataFrame      # the weighted cohort, its weight column included
    fit: PopulationFit       # the weights and the report per target
    report: str              # what popsim calibrate population prints


def calibrate_population(results, targets=None, *, out=None, figure=None,
                         overwrite: bool = False,
                         command: str | None = None) -> PopulationCalibration:
    """Maximum-entropy weights for the members of a cohort (a Parquet file's path, or the
    DataFrame popsim.read gives) so that the weighted cohort has the published statistics of
    ``targets`` (a targets file or a shipped one's name, or a list of them, each on the
    members it describes; default seas_low_gradient_severe): the weighted table, the fit and
    its report. Writes the weighted table to ``out`` (Parquet) and the fit's figure to
    ``figure`` (PNG, SVG or PDF) where given; ``command``: what their lock records."""
    from popsim.calibration.population import (
        describe_fit, figure_panels, fit_population, weighted_table,
    )
    from popsim.calibration.targets import load_targets

    given = isinstance(results, pd.DataFrame)
    if not given:
        path(results, "results", "a cohort Parquet file's path or a DataFrame")
    chosen = [None] if targets is None else listed(
        targets, "targets", "a targets file, a shipped one's name, or a list of them")
    out = path_or_none(out, "out", "a path ending in .parquet")
    figure = path_or_none(figure, "figure", "a path ending in .png, .svg or .pdf")
    overwrite = flag(overwrite, "overwrite")
    check_table_and_figure(out, figure, () if given else (results,), overwrite)
    target_sets = [load_targets(t) for t in chosen]
    if given:
        frame, table = results, _arrow_of(results)
    else:
        from popsim.io.read import read_table
        table = read_table(results, "results")
        frame = table.to_pandas()
    fit = fit_population(frame, target_sets)
    weighted = weighted_table(table, fit, target_sets)
    lines = [describe_fit(fit)]
    written = [target for target in (out, figure) if target is not None]
    if written:
        from popsim.io.files import write_table_atomically
        from popsim.io.outputs import writing
        with writing(*written, command=command or call_text(
                "calibrate_population", results=results, targets=targets, out=out,
                figure=figure)):
            if out is not None:
                write_table_atomically(weighted, out)
            if figure is not None:
                from popsim.plots import figures as plots
                plots.save(plots.population_fit(figure_panels(frame, fit, target_sets),
                                                fit.weight[fit.usable], target_sets[0].name),
                           figure)
        lines.append("wrote " + " and ".join(map(str, written)))
    return PopulationCalibration(_frame_of(weighted, out), fit, "\n".join(lines))


# ------------------------------------------------------------------ calibrate definition

@dataclass(frozen=True)
class DefinitionCalibration:
    path: Path               # the fitted definition's file (TOML)
    text: str                # its text
    report: str              # what popsim calibrate definition prints
    iterations: tuple[Iteration, ...]  # one per fit


def calibrate_definition(results, targets, out, *, fit=None,
                         iterations: int = DEFINITION_ITERATIONS, accept: float = ACCEPT_SHARE,
                         members: int | None = None, seed: int = DEFINITION_SEED,
                         resume: bool = False, couple_body: bool = False,
                         threads: int | None = None, progress: bool = False,
                         overwrite: bool = False,
                         command: str | None = None) -> DefinitionCalibration:
    """A cohort definition whose unweighted draws match ``targets`` (a targets file or a
    shipped one's name, or a list of them), fitted from the wide cohort file ``results`` (or
    a list of files drawn from one definition) and written to ``out`` (TOML; its iterations
    kept in OUT.iterations/, which ``resume=True`` continues). ``fit``: the parameters to
    fit (a list, or names separated by commas; default those the wide definition draws
    uniformly); ``iterations`` at most, stopping where a cohort needs weights of an
    effective size of at least ``accept`` of its ``members``; ``couple_body``: body size in
    the copula; ``progress``: each step on standard error; ``command``: what the file says
    made it."""
    from popsim.calibration.definition_run import DefinitionRun
    from popsim.virtual_cohort.batches import set_threads

    paths = listed(results, "results", "a wide cohort file's path, or a list of them")
    chosen = listed(targets, "targets", "a targets file, a shipped one's name, or a list of "
                    "them")
    out = path(out, "out", "a path ending in .toml")
    if fit is not None and not isinstance(fit, str):
        fit = ",".join(listed(fit, "fit", "parameter names, a list or separated by commas"))
    iterations = integer(iterations, "iterations")
    accept = real(accept, "accept", "a share in (0, 1]")
    members = None if members is None else integer(members, "members")
    seed = integer(seed, "seed")
    resume, couple_body, progress, overwrite = (
        flag(v, n) for v, n in ((resume, "resume"), (couple_body, "couple_body"),
                                 (progress, "progress"), (overwrite, "overwrite")))
    command = command or call_text(
        "calibrate_definition", results=results, targets=targets, out=out, fit=fit,
        iterations=iterations, accept=accept, members=members, seed=seed,
        couple_body=couple_body)
    run = DefinitionRun.prepare(paths, [str(t) for t in chosen], out, fit, iterations,
                                members, seed, resume, not progress, accept, couple_body,
                                overwrite, command)
    set_threads(threads)
    done = run.iterate()
    return DefinitionCalibration(out, done.text, done.report, tuple(done.history))


# ------------------------------------------------------------------ calibrate patient

@dataclass(frozen=True)
class PatientCalibration:
    posterior: Posterior      # the chain, its diagnostics and summary
    summary: pd.DataFrame     # per coordinate: median, 90% interval, shrinkage, identified
    members: pd.DataFrame     # the posterior members, a cohort table
    check: pd.DataFrame       # the posterior predictive check of each measurement
    report: str               # what popsim calibrate patient prints


def _patient_text(patient) -> str:
    """A patient file's text: read from its path, or written from a dict of its tables."""
    from popsim.calibration.patient import read_patient
    from popsim.calibration.toml_text import toml_document
    if isinstance(patient, dict):
        try:
            return toml_document(patient)
        except TypeError as err:
            raise InputError("patient", "a patient file's path, or a dict of its tables with "
                             f"TOML's values ({err})") from None
    if not isinstance(patient, (str, Path)):
        raise InputError("patient", "a patient file's path or a dict of its tables",
                         type(patient).__name__)
    return read_patient(patient)


def calibrate_patient(patient, *, valve: str = DEFAULT_VALVE, spec=None,
                      walkers: int = POSTERIOR_WALKERS,
                      steps: int = POSTERIOR_STEPS,
                      members: int = POSTERIOR_MEMBERS, seed: int = 0, out=None, figure=None,
                      progress: bool = False, overwrite: bool = False,
                      command: str | None = None) -> PatientCalibration:
    """The posterior over the cohort definition's uncertain parameters (``spec``'s; default
    the adult aortic-stenosis cohort's) and the aortic opening area given one patient's
    measurements (``patient``: a patient TOML file's path, or a dict of its tables:
    docs/calibration.md), by emcee's ensemble of ``walkers`` for ``steps`` steps with the
    valve model ``valve``; up to ``members`` distinct posterior draws run as members, and
    the predictive check of each measurement. Writes the members' table to ``out`` (Parquet)
    and a corner plot to ``figure`` where given; ``progress``: the steps on standard error;
    ``command``: what the table's metadata says made it."""
    from popsim.calibration.patient import PatientModel, parse_patient
    from popsim.calibration.posterior import check_sampler, posterior_text, sample_posterior
    from popsim.calibration.predictive import (
        posterior_table, predictive_check_text, written_text,
    )
    from popsim.cohorts.spec import load_spec
    from popsim.model.valve_models import valve_model
    from popsim.progress import Progress

    walkers = integer(walkers, "walkers")  # their ranges: check_sampler, once the model is
    steps = integer(steps, "steps")        # made
    seed = integer(seed, "seed", 0)
    out = path_or_none(out, "out", "a path ending in .parquet")
    figure = path_or_none(figure, "figure", "a path ending in .png, .svg or .pdf")
    progress, overwrite = flag(progress, "progress"), flag(overwrite, "overwrite")
    inputs = (patient,) if isinstance(patient, (str, Path)) else ()
    check_table_and_figure(out, figure, inputs, overwrite)
    members = integer(members, "members", 1)
    valve = valve_model(valve).name
    model = PatientModel(parse_patient(_patient_text(patient)), valve, load_spec(spec))
    check_sampler(model.names, walkers, steps)
    command = command or call_text(
        "calibrate_patient", patient=patient, valve=valve, spec=spec, walkers=walkers,
        steps=steps, members=members, seed=seed, out=out, figure=figure)
    report = Progress(steps, quiet=not progress)
    try:
        with report.stage("emcee steps", steps, "steps") as advance:
            posterior = sample_posterior(model, walkers, steps, seed, advance)
    finally:
        report.close()
    summary = posterior.summary()
    table, check = posterior_table(model, posterior, members, seed, command)
    lines = [posterior_text(posterior, summary), predictive_check_text(check)]
    written = [target for target in (out, figure) if target is not None]
    if written:
        from popsim.io.files import write_table_atomically
        from popsim.io.outputs import writing
        with writing(*written, command=command):
            if out is not None:
                write_table_atomically(table, out)
            if figure is not None:
                from popsim.plots import figures as plots
                plots.save(plots.corner(posterior.samples, posterior.names,
                                        summary["identified"].tolist()), figure)
        lines.append(written_text(out, figure, table.num_rows, posterior.thin, members))
    return PatientCalibration(posterior, summary, _frame_of(table, out), check,
                              "\n".join(lines))


# ------------------------------------------------------------------ whatif

def _areas(areas) -> list[float]:
    """Opening areas: one number or a sequence of them, each checked (check_opening_area)."""
    from popsim.model.cases import check_opening_area
    from popsim.virtual_cohort.request import AREAS_LIMIT
    if areas is None:
        return []
    values = list(areas) if isinstance(areas, (list, tuple, np.ndarray, pd.Series)) \
        else [areas]
    if len(values) > AREAS_LIMIT:
        raise InputError("areas", f"at most {AREAS_LIMIT} areas", f"{len(values)} areas")
    allowed = "an opening area in cm2, or a sequence of them"
    return [check_opening_area(real(a, "areas", allowed), "areas") for a in values]


def whatif(posterior, *, areas=None, heart_rate: float | None = None,
           contractility: float | None = None, out=None, overwrite: bool = False,
           command: str | None = None) -> pd.DataFrame:
    """Every member of ``posterior`` (a posterior of calibrate_patient, or any cohort table:
    a path, or the DataFrame popsim.read gives) re-simulated as calibrated and under each
    change: each opening area of ``areas`` [cm2] on its own, ``heart_rate`` [1/min] and
    ``contractility`` (a factor on the LV end-systolic elastance) together. Per scenario and
    quantity the median and 90% interval over the members (weighted where the table is) and
    the members that ran; written to ``out`` (.parquet or .csv) where given (``command``: what
    its lock records)."""
    from popsim.analysis.summaries import read_results
    from popsim.calibration.whatif import (
        CONTRACTILITY_RANGE, HEART_RATE_RANGE, Scenario, predict,
    )

    given = isinstance(posterior, pd.DataFrame)
    if not given:
        path(posterior, "posterior", "a cohort table's path or a DataFrame")
    out = path_or_none(out, "out", "a path ending in .parquet or .csv")
    overwrite = flag(overwrite, "overwrite")
    if out is not None:
        from popsim.io.outputs import check_table_target
        check_table_target(out, () if given else (posterior,), overwrite)
    scenarios = [Scenario()] + [Scenario(area_cm2=a) for a in _areas(areas)]
    if heart_rate is not None:
        heart_rate = real(heart_rate, "heart_rate", "in [%g, %g] /min" % HEART_RATE_RANGE)
    if contractility is not None:
        contractility = real(contractility, "contractility",
                             "a factor in [%g, %g]" % CONTRACTILITY_RANGE)
    if heart_rate is not None or contractility is not None:
        scenarios.append(Scenario(heart_rate_bpm=heart_rate, contractility=contractility))
    for scenario in scenarios:
        scenario.check()
    predictions = predict(read_results(posterior, ["status"], field="posterior"), scenarios)
    if out is not None:
        from popsim.io.outputs import write_result_table
        write_result_table(predictions, out, command or call_text(
            "whatif", posterior=posterior, areas=areas, heart_rate=heart_rate,
            contractility=contractility, out=out))
    return predictions
