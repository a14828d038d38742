"""Activation timing from heart rate in cohorts (cohorts/timing.py); the paper's cases keep the
paper's timing, bit for bit."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from popsim.cohorts.spec import DEFAULT_SPEC, NOMINAL_SPEC, load_spec, parse_spec
from popsim import simulate
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.starts import build_members
from popsim.errors import InputError
from popsim.model.parameters import PARAMETER_INDEX
from popsim.virtual_cohort.run import run_to_parquet

TIMING = load_spec().timing


def default_without_timing(timing: bool = False):
    """The default definition less its [timing.NAME] tables (``timing``: with them) and the
    correlations of the timing law's drawn share (the others kept)."""
    import tomllib

    from popsim.calibration.toml_text import definition_toml
    data = tomllib.loads(DEFAULT_SPEC.read_text())
    if not timing:
        del data["timing"]
    data["correlations"] = [entry for entry in data.get("correlations", [])
                            if "ejection_share" not in entry["between"]]
    return parse_spec(definition_toml(data))


@pytest.mark.parametrize("rate", [60.0, 90.0])
def test_timing_rule_at_two_heart_rates_against_the_published_equation(rate):
    period = 60.0 / rate
    # Weissler, Harris & Schoenfeld 1968, written out here: LVET = 413 - 1.7 HR (men),
    # 418 - 1.6 HR (women) [ms]
    for male, published in ((True, 413 - 1.7 * rate), (False, 418 - 1.6 * rate)):
        assert 1e3 * TIMING.ejection_time_s(period, male) == pytest.approx(published, abs=1e-9)
        t1, t2 = TIMING.fractions(period, male)
        share = TIMING.share_at_60_bpm + TIMING.share_slope_per_bpm * (rate - 60.0)
        assert t1 * period == pytest.approx(published / 1e3 / share, rel=1e-12)
        assert t2 - t1 == pytest.approx(TIMING.relaxation_fraction, rel=1e-12)
    # one sd of spread moves the ejection time, and so T1, by the regression's scatter
    t1_shifted, _ = TIMING.fractions(period, True, 1.0)
    t1_mean, _ = TIMING.fractions(period, True)
    share = TIMING.share_at_60_bpm + TIMING.share_slope_per_bpm * (rate - 60.0)
    assert (t1_shifted - t1_mean) * period == pytest.approx(
        1e-3 * TIMING.sd_ms[1] / share, rel=1e-9)


def test_systole_shortens_with_heart_rate_by_the_slope_not_in_proportion():
    t1_60, _ = TIMING.fractions(1.0, True)
    t1_90, _ = TIMING.fractions(60 / 90, True)
    # the paper's fractions would shorten T1 by a third from 60 to 90 beats/min
    assert t1_90 * (60 / 90) > 0.85 * t1_60 * 1.0


def test_cohort_members_get_the_law_and_a_spread_and_fixed_fractions_stay_possible():
    members = build_members(CohortRequest(n=400, grade="mild", start="paper", seed=4))
    period = members.params[PARAMETER_INDEX["heart_period"]]
    t1 = members.params[PARAMETER_INDEX["t1_fraction"]]
    # the law at each member's own ejection share (the default draws it)
    t1_mean, _ = TIMING.fractions(period, members.male, share_at_60_bpm=members.ejection_share)
    spread = (t1 - t1_mean) * period  # seconds of T1 away from the law's mean
    assert 0.5 < spread.std() / (1e-3 * 15.0 / 0.7) < 1.5 and abs(spread.mean()) < 3e-3
    fixed = build_members(CohortRequest(n=50, grade="mild", start="paper", seed=4,
                                        spec=default_without_timing()))
    assert (fixed.params[PARAMETER_INDEX["t1_fraction"]] == 0.3).all()
    assert (fixed.params[PARAMETER_INDEX["t2_fraction"]] == 0.45).all()
    # the same patients otherwise: the timing law draws from a stream of its own
    timed = build_members(CohortRequest(n=50, grade="mild", start="paper", seed=4,
                                        spec=default_without_timing(timing=True)))
    for name in ("heart_period", "d_base_ao", "lv_es", "ar_max_ao"):
        np.testing.assert_array_equal(timed.params[PARAMETER_INDEX[name]],
                                      fixed.params[PARAMETER_INDEX[name]])
    np.testing.assert_array_equal(timed.body["height_cm"], fixed.body["height_cm"])


@pytest.mark.slow
def test_a_mild_cohort_ejects_as_the_regression_predicts_and_severity_prolongs_it(tmp_path):
    # on the definition the law's ejection share was calibrated and measured on
    # (docs/activation_timing.md; the fitted default ejects longer: docs/population.md)
    nominal = load_spec(NOMINAL_SPEC)
    out = tmp_path / "mild.parquet"
    run_to_parquet(CohortRequest(n=300, grade="mild", spec=nominal), out)
    frame = pd.read_parquet(out)
    ok = frame[frame.status == "ok"]
    ratio = ok.ejection_time_s.median() / ok.ejection_time_regression_s.median()
    assert 0.9 <= ratio <= 1.1, ratio
    sweep = tmp_path / "sweep.parquet"
    run_to_parquet(CohortRequest(n=40, grade=None, areas=(0.45, 0.8, 1.75), spec=nominal),
                   sweep)
    frame = pd.read_parquet(sweep)
    by_area = frame.groupby(frame.area_cm2.round(6)).ejection_time_s.median()
    assert list(by_area.index) == [0.45, 0.8, 1.75]
    assert by_area.iloc[0] > by_area.iloc[1] > by_area.iloc[2]


def test_the_papers_cases_keep_the_papers_timing_bit_for_bit():
    fixture = json.loads((DEFAULT_SPEC.parents[1] / "tests" / "data" /
                          "paper_cases_summaries.json").read_text())
    for name, expected in fixture.items():
        model, _, case = name.split()
        summary = simulate(model, int(case)).summary
        for column, value in expected.items():
            got = summary[column]
            assert (math.isnan(got) and value == "nan") or got == float(value), (name, column)


LAW = ("[timing.ejection_time_ms]\nintercept = 413.0\nslope = 1.7\n"
       "[timing.ejection_share]\nat_60_bpm = 0.7\nslope_per_bpm = 0.0\n"
       "[timing.relaxation_fraction]\nvalue = 0.15\n")


@pytest.mark.parametrize("table, field", [
    ("[timing.ejection_time_ms]\nintercept = 413.0\nslope = 1.7\n", "timing"),
    ("[timing.ejection_time_ms]\nintercept = 5000.0\nslope = 1.7\n"
     "[timing.ejection_share]\nat_60_bpm = 0.7\nslope_per_bpm = 0.0\n"
     "[timing.relaxation_fraction]\nvalue = 0.15\n", "timing.ejection_time_ms.intercept"),
    ("[timing.ejection_time_ms]\nintercept = 413.0\nslope = 1.7\n"
     "[timing.ejection_share]\nat_60_bpm = 0.7\nslope_per_bpm = 0.0\n"
     "[timing.relaxation_fraction]\nvalue = 0.15\n"
     "[parameters.t1_fraction]\ndistribution = 'uniform'\nlow = 0.2\nhigh = 0.3\n",
     "parameters.t1_fraction"),
    *((LAW.replace("at_60_bpm = 0.7\n", share), field) for share, field in (
        ("distribution = 'normal'\nmean = 0.8\nsd = 0.05\nat_60_bpm = 0.7\n",
         "timing.ejection_share.at_60_bpm"),
        ("distribution = 'normal'\nmean = 0.8\nsd = 0.05\nlow = 0.05\n",
         "timing.ejection_share.low"),
        ("distribution = 'normal'\nmean = 0.8\n", "timing.ejection_share.sd"),
        ("distribution = 'gamma'\nmean = 0.8\nsd = 0.05\n",
         "timing.ejection_share.distribution"),
        ("distribution = 'uniform'\nlow = 0.7\nhigh = 0.9\nrelative_to = 'ejection_share'\n",
         "timing.ejection_share.relative_to"),
        ("at_60_bpm = 0.7\nmean = 0.8\n", "timing.ejection_share.mean"),
        ("distribution = 'normal'\nmean = { female = 0.8, male = 0.85 }\nsd = 0.05\n"
         "low = 0.7\nhigh = 1.0\n", "timing.ejection_share.mean"),
        ("distribution = 'uniform'\nlow = 0.9\nhigh = 1.1\n", "timing.ejection_share.high"),
        ("at_60_bpm = 1.1\n", "timing.ejection_share.at_60_bpm"),
    )),
])
def test_bad_timing_tables_name_the_field(table, field):
    with pytest.raises(InputError) as err:
        parse_spec(table)
    assert err.value.field == field


def test_a_law_that_runs_past_the_beat_is_refused_before_anything_runs():
    text = DEFAULT_SPEC.read_text().replace("value = 0.15\n", "value = 0.5\n")
    with pytest.raises(InputError) as err:
        build_members(CohortRequest(n=200, grade="mild", start="paper", spec=parse_spec(text)))
    assert err.value.field == "timing"
