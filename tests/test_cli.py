"""The command line as a user runs it: output, files, errors."""

import json

import pandas as pd
import pyarrow.parquet as pq
import pytest
from helpers import run_popsim

from popsim.tables import COUNTER_NAMES, SUMMARY_NAMES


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
