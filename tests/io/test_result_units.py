"""One simulated patient carries its units as a cohort table does: ``attrs["units"]`` on the
waveform's DataFrame and on the summary's and echo's Series, from the model's tables."""

import json
import math

import pandas as pd
import pytest

import popsim
from popsim.io.columns import column_units
from popsim.model.clinical import ECHO_COLUMNS
from popsim.model.tables import SUMMARY_NAMES, SUMMARY_UNITS, WAVEFORM, WAVEFORM_UNITS
from popsim.patient.simulate import SimulationResult, write_waveform


@pytest.fixture(scope="module")
def result():
    return popsim.simulate("M3", case=3, waveform=True)


def test_the_waveform_has_a_unit_for_every_column(result, tmp_path):
    wave = result.waveform
    assert list(wave.columns) == [row.name for row in WAVEFORM] and len(wave.columns) == 71
    units = wave.attrs["units"]
    assert units == WAVEFORM_UNITS and all(units.values())
    assert units["time_s"] == "s" and units["theta_ao"] == "deg" and units["omega_ao"] == "rad/s"
    assert units["q_ao"] == "mL/s" and units["p_lv"] == "mmHg" and units["v_lv"] == "mL"
    assert units["velocity_ao"] == "m/s" and units["held_ao"] == "1 open, -1 closed, 0 free"
    out = tmp_path / "wave.parquet"
    write_waveform(result, out)
    again = popsim.read(out)  # the file's units are the frame's
    assert again.attrs["units"] == units
    summary = json.loads(again.attrs["popsim"]["summary"])
    assert summary["stroke_volume_ml"] == result.summary["stroke_volume_ml"]
    pd.testing.assert_frame_equal(again, wave, check_exact=True)


def test_summary_and_echo_are_series_with_the_cohort_tables_units(result):
    cohort = column_units()  # what popsim.read gives a cohort table in attrs["units"]
    summary, echo = result.summary, result.echo
    assert isinstance(summary, pd.Series) and isinstance(echo, pd.Series)
    assert list(summary.index) == list(SUMMARY_NAMES) and summary.dtype == float
    assert summary.attrs["units"] == SUMMARY_UNITS == {n: cohort[n] for n in SUMMARY_NAMES}
    assert list(echo.index) == list(ECHO_COLUMNS)
    assert echo.attrs["units"] == {n: cohort[n] for n in ECHO_COLUMNS}
    assert result.previous.attrs["units"] == SUMMARY_UNITS
    # dict-like as before: by name, items, keys, in, a dict of it
    assert result.summary["ao_mean_gradient_mmhg"] > 0
    assert "stroke_volume_ml" in summary and dict(summary.items()) == dict(summary)
    assert list(summary.keys()) == list(SUMMARY_NAMES)
    assert isinstance(echo["flow_gradient_class"], str)  # '' where a valve has no class
    assert echo["grade_by_area"] in ("mild", "moderate", "severe")
    assert isinstance(echo["grades_disagree"], bool)
    assert math.isnan(echo["bsa_m2"])  # the paper's patient has no body size


def test_as_dict_holds_python_values_as_before(result):
    record = result.as_dict()
    for name in (*SUMMARY_NAMES, *ECHO_COLUMNS):
        value = record[name]
        assert type(value) in (float, str, bool), (name, type(value))
    assert record["ao_mean_gradient_mmhg"] == float(result.summary["ao_mean_gradient_mmhg"])


def test_a_result_made_from_mappings_holds_series(result):
    again = SimulationResult(
        valve="M3", summary=result.summary.to_dict(), previous=dict(result.previous),
        counters=result.counters, status=result.status, status_detail="", beats=result.beats,
        beat_to_beat_change=result.beat_to_beat_change, parameters=result.parameters)
    pd.testing.assert_series_equal(again.summary, result.summary)
    assert again.summary.attrs["units"] == SUMMARY_UNITS
    assert json.dumps(again.as_dict()) == json.dumps(result.as_dict())  # NaN equal too
