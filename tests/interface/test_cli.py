"""The command line as a user runs it: output, files, errors."""

import json
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
from helpers import run_popsim

from popsim.model.tables import COUNTER_NAMES, SUMMARY_NAMES


popsim = run_popsim


def test_simulate_json_has_every_summary_and_matches_the_api():
    from popsim import simulate
    run = popsim("simulate", "--valve", "M3", "--case", "4", "--json")
    assert run.returncode == 0, run.stderr
    record = json.loads(run.stdout)
    for name in SUMMARY_NAMES + COUNTER_NAMES:
        assert name in record
    api = simulate("M3", 4).summary
    assert record["ao_peak_gradient_mmhg"] == pytest.approx(api["ao_peak_gradient_mmhg"], rel=1e-12)
    assert record["status"] == "ok" and record["beats"] == 10


def test_simulate_prints_a_table_with_units():
    run = popsim("simulate", "--valve", "M1", "--case", "2", "--beats", "3")
    assert run.returncode == 0, run.stderr
    assert "ao_peak_gradient_mmhg" in run.stdout and "mmHg" in run.stdout
    assert "beat 3 of 3" in run.stdout


def test_waveform_file(tmp_path):
    path = tmp_path / "wave.parquet"
    run = popsim("simulate", "--valve", "M3", "--case", "3", "--waveform", str(path))
    assert run.returncode == 0, run.stderr
    frame = pd.read_parquet(path)
    for column in ("time_s", "p_lv", "p_as", "q_ao", "v_lv", "theta_ao", "ar_ao", "re_ao",
                   "k_contraction_ao", "k_friction_ao", "k_expansion_ao", "held_ao"):
        assert column in frame.columns
    assert frame.time_s.is_monotonic_increasing
    assert frame.time_s.iloc[0] == 0.0 and frame.time_s.iloc[-1] == pytest.approx(1.0)
    units = json.loads(pq.read_schema(path).metadata[b"popsim.units"])
    assert units["p_lv"] == "mmHg" and units["q_ao"] == "mL/s" and units["theta_ao"] == "deg"


@pytest.mark.parametrize("args, option", [
    (["--valve", "M4"], "--valve"), (["--case", "6"], "--case"), (["--case", "x"], "--case"),
    (["--area", "0"], "--area"), (["--area", "5"], "--area"), (["--beats", "1"], "--beats"),
    (["--rtol", "-1"], "--rtol"), (["--atol", "0"], "--atol"), (["--method", "euler"], "--method"),
    (["--method", "rk4", "--dt", "0"], "--dt"), (["--set", "nothing=1"], "--set"),
])
def test_bad_input_is_one_line_naming_the_option(args, option):
    run = popsim("simulate", *args)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and option in lines[0], run.stderr
    assert run.stdout == ""


def test_help_explains_units():
    run = popsim("simulate", "--help")
    assert run.returncode == 0
    for word in ("cm2", "--waveform", "--dt", "rk4", "mmHg"):
        assert word in run.stdout


# ------------------------------------------------------ a command line that explains itself

def test_help_shows_choices_panels_units_and_examples():
    run = popsim("simulate", "-h")
    assert run.returncode == 0, run.stderr
    text = run.stdout
    words = " ".join(text.replace("│", " ").split())  # the help's words, unwrapped
    assert "M1|M2|M3" in text and "tsit5|rk4" in text           # choices, not <str>
    for panel in ("Model", "Solver", "Output"):
        assert f"─ {panel} " in text
    assert "pressures [mmHg]" in words and "flows [mL/s]" in words  # units survive markup
    assert "Examples" in text and "popsim simulate --area 0.8 --steady" in words
    assert "--json <bool>" not in words                              # a flag takes no value
    cohort = popsim("cohort", "--help").stdout
    for panel in ("Cohort", "Model", "Solver", "Output", "Scale-out"):
        assert f"─ {panel} " in cohort, panel
    assert "GRADE" in cohort and "critical [0.3, 0.6) cm2, or all" in " ".join(
        cohort.replace("│", " ").split())


def test_version_and_a_bad_choice():
    run = popsim("--version")
    assert run.returncode == 0 and run.stdout.strip() == f"popsim {popsim_version()}"
    run = popsim("cohort", "--grade", "awful")
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1
    assert "--grade" in run.stderr and "severe" in run.stderr


def popsim_version():
    import popsim as package
    return package.__version__


def test_parameters_lists_every_parameter_with_unit_range_and_source():
    from popsim.model.parameters import PARAMETER_TABLE
    run = popsim("parameters", "--json")
    assert run.returncode == 0, run.stderr
    rows = json.loads(run.stdout)
    assert [r["name"] for r in rows] == [p.name for p in PARAMETER_TABLE]
    for row, p in zip(rows, PARAMETER_TABLE):
        assert row["unit"] == p.unit and row["source"] == p.source and row["value"] == p.value
        assert row["range"] == p.range_text
    table = popsim("parameters").stdout
    assert all(p.name in table for p in PARAMETER_TABLE) and "source" in table


def test_export_writes_the_table_as_csv(tmp_path):
    frame = pd.DataFrame({"member_id": [0, 1], "grade": pd.Categorical(
        ["severe", "mild"], categories=["mild", "severe"], ordered=True), "x": [1.5, None]})
    source = tmp_path / "t.parquet"
    frame.to_parquet(source)
    run = popsim("export", str(source))
    assert run.returncode == 0, run.stderr
    back = pd.read_csv(tmp_path / "t.csv")
    assert back.grade.tolist() == ["severe", "mild"] and back.x.isna().tolist() == [False, True]
    refused = popsim("export", str(source), "--out", str(tmp_path / "t.xlsx"))
    assert refused.returncode == 2 and "--out" in refused.stderr


def test_a_positional_argument_is_named_as_such(tmp_path):
    run = popsim("analyze", str(tmp_path / "missing.parquet"))
    assert run.returncode == 2 and "argument RESULTS" in run.stderr


def test_the_cli_imports_no_private_typer_module():
    source = (Path(__file__).resolve().parents[2] / "cli.py").read_text()
    assert "typer._" not in source
