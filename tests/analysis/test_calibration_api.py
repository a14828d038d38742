"""The calibration commands as Python functions (popsim.api.calibration): the tables they
return, nothing written without ``out``, the files with it, the text the command line prints,
and bad arguments refused by their Python names before any work."""

import os
import re

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli
from test_calibration import TOY_TARGETS

import popsim
from popsim.api.calibration import (
    DefinitionCalibration, PatientCalibration, PopulationCalibration, calibrate_definition,
    calibrate_patient, calibrate_population, whatif,
)
from popsim.calibration.population import PopulationFit
from popsim.calibration.posterior import Posterior
from popsim.calibration.whatif import format_predictions
from popsim.cohorts.spec import DEFAULT_SPEC, load_spec
from popsim.errors import InputError, PopsimWarning

PATIENT = {"patient": {"sex": "male", "height_cm": 175.0, "weight_kg": 80.0, "source": "a test"},
           "measurements": {"heart_rate_bpm": {"value": 70.0, "sd": 3.0},
                            "mean_gradient_mmhg": {"value": 40.0, "sd": 4.0}}}
PREDICTION_COLUMNS = ["scenario", "quantity", "median", "low_90", "high_90", "members", "of"]
# the sampler at a small size: twice the posterior's coordinates (the default definition's
# varying parameters and the area), a chain too short for emcee's rule (warned of)
WALKERS, STEPS, MEMBERS = 24, 20, 8


@pytest.fixture(scope="module")
def wide(tmp_path_factory):
    """A small wide cohort (M1, 60 severe members) and its folder."""
    folder = tmp_path_factory.mktemp("wide")
    popsim.cohort(n=60, grade="severe", valve="M1", seed=4, out=folder / "wide.parquet",
                  spec=str(DEFAULT_SPEC.with_name("wide_adult_aortic_stenosis.toml")))
    (folder / "targets.toml").write_text(TOY_TARGETS)
    return folder


def _files(folder):
    return sorted(os.listdir(folder))


def _same_text(api: str, cli: str, api_folder, cli_folder) -> None:
    """The function's report and the command's standard output, but for the paths written."""
    assert api.replace(str(api_folder) + os.sep, "") == cli.rstrip("\n"), (api, cli)


# ------------------------------------------------------------------ calibrate population

def test_calibrate_population_returns_the_weighted_table_and_writes_only_when_asked(wide,
                                                                                    tmp_path):
    before = _files(wide)
    result = calibrate_population(wide / "wide.parquet", wide / "targets.toml")
    assert isinstance(result, PopulationCalibration) and isinstance(result.fit, PopulationFit)
    assert _files(wide) == before and _files(tmp_path) == []
    cohort = popsim.read(wide / "wide.parquet")
    assert list(result.table.columns) == [*cohort.columns, "weight"]
    assert result.table.attrs["units"]["weight"] == "1"
    np.testing.assert_array_equal(result.table["weight"].to_numpy(), result.fit.weight)
    assert "effective sample size" in result.report and "wrote" not in result.report
    # a DataFrame popsim.read gave weighs as its file does
    again = calibrate_population(cohort, str(wide / "targets.toml"))
    np.testing.assert_array_equal(again.fit.weight, result.fit.weight)
    assert again.report == result.report


def test_calibrate_population_writes_what_the_command_writes_and_says_it(wide, tmp_path):
    (tmp_path / "api").mkdir()
    result = calibrate_population(wide / "wide.parquet", [wide / "targets.toml"],
                                  out=tmp_path / "api" / "w.parquet",
                                  figure=tmp_path / "api" / "w.png")
    assert _files(tmp_path / "api") == ["w.parquet", "w.png"]
    assert popsim.read(tmp_path / "api" / "w.parquet").equals(result.table)
    (tmp_path / "cli").mkdir()
    code, out, err = run_cli(["calibrate", "population", wide / "wide.parquet", "--targets",
                              wide / "targets.toml", "--out", "w.parquet", "--figure", "w.png"],
                             tmp_path / "cli")
    assert code == 0, err
    _same_text(result.report, out, tmp_path / "api", tmp_path / "cli")
    assert pd.read_parquet(tmp_path / "cli" / "w.parquet").equals(
        pd.read_parquet(tmp_path / "api" / "w.parquet"))
    only_out = calibrate_population(wide / "wide.parquet", wide / "targets.toml",
                                    out=tmp_path / "o.parquet")
    assert only_out.report.endswith(f"wrote {tmp_path / 'o.parquet'}")
    assert not (tmp_path / "o.png").exists()


@pytest.mark.parametrize("arguments, field", [
    (dict(results=42), "results"),
    (dict(targets="nothing_such"), "targets"),
    (dict(figure="fit.jpg"), "figure"),
    (dict(out="weighted.csv"), "out"),
    (dict(overwrite="yes"), "overwrite"),
])
def test_calibrate_population_names_the_bad_argument(wide, tmp_path, arguments, field):
    arguments = {"results": wide / "wide.parquet", "targets": wide / "targets.toml",
                 **{k: tmp_path / v if k in ("out", "figure") else v
                    for k, v in arguments.items()}}
    with pytest.raises(InputError) as error:
        calibrate_population(arguments.pop("results"), arguments.pop("targets"), **arguments)
    assert error.value.field == field
    assert _files(tmp_path) == []


@pytest.mark.parametrize("call, field", [
    (lambda wide, folder: calibrate_population(folder / "missing.parquet"), "results"),
    (lambda wide, folder: calibrate_population(wide / "wide.parquet", folder / "missing.toml"),
     "targets"),
    (lambda wide, folder: calibrate_definition(
        [wide / "wide.parquet", folder / "missing.parquet"], "seas_low_gradient_severe",
        folder / "f.toml"), "results"),
    (lambda wide, folder: calibrate_patient(folder / "missing.toml"), "patient"),
    (lambda wide, folder: calibrate_patient(PATIENT, spec=folder / "missing.toml"), "spec"),
    (lambda wide, folder: whatif(folder / "missing.parquet"), "posterior"),
])
def test_a_missing_input_file_is_file_not_found(wide, tmp_path, call, field):
    with pytest.raises(FileNotFoundError) as error:
        call(wide, tmp_path)
    assert isinstance(error.value, InputError) and error.value.field == field
    assert "missing." in str(error.value)
    assert _files(tmp_path) == []


# ------------------------------------------------------------------ calibrate definition

def _seas_without_selection(folder):
    """The shipped SEAS targets less their selection (60 members keep too few of it)."""
    from popsim.calibration.targets import load_targets
    text = re.sub(r"\[population\.selection\]\n(.+\n)+", "",
                  load_targets("seas_low_gradient_severe").text)
    (folder / "seas.toml").write_text(text)
    return folder / "seas.toml"


def test_calibrate_definition_writes_its_definition_and_returns_it(wide, tmp_path):
    seas = _seas_without_selection(tmp_path)
    result = calibrate_definition(wide / "wide.parquet", seas, tmp_path / "fitted.toml",
                                  iterations=1, members=40)
    assert isinstance(result, DefinitionCalibration)
    assert result.path == tmp_path / "fitted.toml"
    assert result.text == (tmp_path / "fitted.toml").read_text()
    assert result.text.startswith("# Made by: popsim.calibrate_definition(results=")
    fitted = load_spec(result.path)
    assert any("iteration 1" in d.source for d in fitted.parameters)
    assert result.report.endswith(f"wrote {tmp_path / 'fitted.toml'} (iteration 1)")
    assert len(result.iterations) == 1 and result.iterations[0].number == 1
    assert (tmp_path / "fitted.toml.iterations" / "definition-1.toml").exists()


@pytest.mark.parametrize("arguments, field", [
    (dict(iterations=0), "iterations"),
    (dict(iterations=2.5), "iterations"),
    (dict(members=5), "members"),
    (dict(accept=1.5), "accept"),
    (dict(fit="nothing"), "fit"),
    (dict(fit=["lv_es", 3]), "fit"),
    (dict(seed=-1), "seed"),
    (dict(threads=0), "threads"),
    (dict(results=42), "results"),
    (dict(targets="no_such_targets"), "targets"),
    (dict(out="fitted.txt"), "out"),
])
def test_calibrate_definition_names_the_bad_argument(wide, tmp_path, arguments, field):
    seas = _seas_without_selection(tmp_path)
    given = {"results": wide / "wide.parquet", "targets": seas, "out": "fitted.toml",
             **arguments}
    given["out"] = tmp_path / given["out"]
    with pytest.raises(InputError) as error:
        calibrate_definition(given.pop("results"), given.pop("targets"), given.pop("out"),
                             **given)
    assert error.value.field == field
    assert _files(tmp_path) == ["seas.toml"]


# ------------------------------------------------------------------ calibrate patient

@pytest.fixture(scope="module")
def patient_case(tmp_path_factory):
    """calibrate_patient of a dict, nothing written, and the folder it ran in."""
    folder = tmp_path_factory.mktemp("patient")
    here = os.getcwd()
    os.chdir(folder)
    try:
        with pytest.warns(PopsimWarning, match="too short for emcee's rule"):
            result = calibrate_patient(PATIENT, valve="M1", walkers=WALKERS, steps=STEPS,
                                       members=MEMBERS, seed=2)
    finally:
        os.chdir(here)
    return result, folder


def test_calibrate_patient_returns_the_posterior_and_writes_nothing_without_out(patient_case):
    result, folder = patient_case
    assert _files(folder) == []
    assert isinstance(result, PatientCalibration) and isinstance(result.posterior, Posterior)
    assert list(result.summary.columns) == ["parameter", "median", "low_90", "high_90",
                                            "prior_sd", "posterior_sd", "shrinkage",
                                            "identified"]
    assert result.summary.parameter.tolist() == result.posterior.names
    assert list(result.check.columns) == [
        "observable", "measured", "sd", "predicted_median", "predicted_low_90",
        "predicted_high_90", "percentile", "reproduced"]
    assert result.check.observable.tolist() == ["heart_rate_bpm", "mean_gradient_mmhg"]
    assert 1 <= len(result.members) <= MEMBERS
    assert {"member_id", "status", "grade", "area_cm2", "heart_period"} <= set(
        result.members.columns)
    assert (result.members.valve_model == "M1").all()
    assert "posterior predictive check" in result.report and "wrote" not in result.report


def test_calibrate_patient_writes_its_table_and_figure_when_asked(patient_case, tmp_path):
    import tomllib

    from popsim.calibration.toml_text import toml_document
    before, _ = patient_case
    (tmp_path / "patient.toml").write_text(toml_document(PATIENT))
    assert tomllib.loads((tmp_path / "patient.toml").read_text()) == PATIENT
    with pytest.warns(PopsimWarning):
        result = calibrate_patient(tmp_path / "patient.toml", valve="m1", walkers=WALKERS,
                                   steps=STEPS, members=MEMBERS, seed=2,
                                   out=tmp_path / "p.parquet", figure=tmp_path / "p.png")
    assert _files(tmp_path) == ["p.parquet", "p.png", "patient.toml"]
    assert popsim.read(tmp_path / "p.parquet").equals(result.members)
    # the file's patient is the dict's: the same chain, the same members
    assert result.members.drop(columns="member_id").equals(before.members.drop(
        columns="member_id"))
    assert result.report.startswith(before.report)
    assert result.report.endswith(
        f"wrote {tmp_path / 'p.parquet'} ({len(result.members)} members: the distinct draws "
        f"of the chain thinned every {result.posterior.thin} steps, of --members {MEMBERS}) "
        f"and {tmp_path / 'p.png'}")


@pytest.mark.parametrize("arguments, field", [
    (dict(walkers=3), "walkers"),
    (dict(walkers=25), "walkers"),
    (dict(walkers="many"), "walkers"),
    (dict(steps=5), "steps"),
    (dict(members=0), "members"),
    (dict(seed=-1), "seed"),
    (dict(valve="M4"), "valve"),
    (dict(spec="no_such_definition"), "spec"),
    (dict(out="p.csv"), "out"),
    (dict(figure="p.gif"), "figure"),
    (dict(patient=42), "patient"),
    (dict(patient={"patient": {"sex": "man"}}), "patient.sex"),
    (dict(patient={"patient": {"sex": "male"}, "measurements": {"x": {"value": np.int64(1)}}}),
     "patient"),
])
def test_calibrate_patient_names_the_bad_argument(tmp_path, arguments, field):
    given = {"patient": PATIENT, "valve": "M1", "walkers": WALKERS, "steps": STEPS,
             **arguments}
    for key in ("out", "figure"):
        if key in given:
            given[key] = tmp_path / given[key]
    with pytest.raises(InputError) as error:
        calibrate_patient(given.pop("patient"), **given)
    assert error.value.field == field
    assert _files(tmp_path) == []


# ------------------------------------------------------------------ whatif

def test_whatif_returns_the_predictions_and_writes_only_when_asked(patient_case, tmp_path):
    result, _ = patient_case
    predictions = whatif(result.members, areas=[1.2, 1.8], heart_rate=90, contractility=1.2)
    assert list(predictions.columns) == PREDICTION_COLUMNS
    assert predictions.scenario.unique().tolist() == [
        "as calibrated", "area 1.2 cm2", "area 1.8 cm2",
        "heart rate 90/min, contractility x1.2"]
    assert _files(tmp_path) == []
    one = whatif(result.members, areas=1.2)
    assert one.scenario.unique().tolist() == ["as calibrated", "area 1.2 cm2"]
    pd.testing.assert_frame_equal(one, predictions.iloc[:len(one)])


def test_whatif_writes_what_the_command_writes_and_prints_its_text(wide, tmp_path):
    (tmp_path / "api").mkdir()
    (tmp_path / "cli").mkdir()
    predictions = whatif(str(wide / "wide.parquet"), areas=(0.9,),
                         out=tmp_path / "api" / "w.csv")
    assert _files(tmp_path / "api") == ["w.csv"]
    code, out, err = run_cli(["whatif", wide / "wide.parquet", "--area", "0.9", "--out",
                              "w.csv"], tmp_path / "cli")
    assert code == 0, err
    assert out == format_predictions(predictions) + "\nwrote w.csv\n"
    assert (tmp_path / "cli" / "w.csv").read_bytes() == (tmp_path / "api" / "w.csv").read_bytes()
    parquet = whatif(wide / "wide.parquet", out=tmp_path / "w.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "w.parquet"), parquet)


@pytest.mark.parametrize("arguments, field", [
    (dict(areas=9.0), "areas"),
    (dict(areas=[1.0, "big"]), "areas"),
    (dict(heart_rate=500), "heart_rate"),
    (dict(heart_rate="fast"), "heart_rate"),
    (dict(contractility=10.0), "contractility"),
    (dict(out="w.txt"), "out"),
    (dict(posterior=42), "posterior"),
    (dict(posterior=pd.DataFrame({"x": [1]})), "posterior"),
])
def test_whatif_names_the_bad_argument(wide, tmp_path, arguments, field):
    given = {"posterior": wide / "wide.parquet", **arguments}
    if "out" in given:
        given["out"] = tmp_path / given["out"]
    with pytest.raises(InputError) as error:
        whatif(given.pop("posterior"), **given)
    assert error.value.field == field
    assert _files(tmp_path) == []


def test_the_command_line_names_its_own_options_from_the_python_names(wide, tmp_path):
    """The functions name Python's arguments; the command line that calls them says its own
    options and arguments for them (popsim.console.field_name)."""
    import typer

    from popsim import cli, console
    command = typer.main.get_command(cli.app)
    with pytest.raises(InputError) as error:
        whatif(wide / "wide.parquet", heart_rate=500)
    assert error.value.field == "heart_rate"
    argv = ["whatif", "posterior.parquet", "--heart-rate", "500"]
    assert console.field_name(command, "heart_rate", argv) == "--heart-rate"
    assert console.field_name(command, "areas", argv) == "--area"
    assert console.field_name(command, "posterior", argv) == "argument POSTERIOR"
    assert console.field_name(command, "results", ["calibrate", "definition", "w.parquet"]) == \
        "argument WIDE"
