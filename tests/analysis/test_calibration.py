"""Calibration: maximum-entropy weights with a known answer, a weighted population, the
shipped targets files, a synthetic patient recovered by the posterior, what-if predictions,
the weights honoured by analyze and the plots, and bad input refused before any work."""

import os

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli

import popsim
from popsim.analysis.summaries import describe
from popsim.calibration.observables import OBSERVABLE_INDEX
from popsim.calibration.patient import Measurement, Patient, PatientModel, parse_patient
from popsim.calibration.posterior import sample_posterior
from popsim.calibration.predictive import posterior_members
from popsim.calibration.population import fit_population
from popsim.calibration.targets import load_targets, parse_targets, shipped_targets
from popsim.calibration.weights import maximum_entropy_weights
from popsim.calibration.whatif import Scenario, predict
from popsim.cohorts.spec import DEFAULT_SPEC, load_spec
from popsim.errors import InputError
from popsim.virtual_cohort.rows import chunk_table

TOY_TARGETS = """
[population]
name = "toy"
n = 400
source = "a test"

[targets.heart_rate_bpm]
mean = 75.0
sd = 8.0
unit = "1/min"
source = "the test's choice"
"""


def test_weights_tilt_a_normal_sample_to_the_known_normal():
    """Of N(0, 1), the maximum-entropy weighting with mean 0.5 and sd 1 is N(0.5, 1): weights
    proportional to exp(0.5 x), no x^2 term."""
    x = np.random.default_rng(1).standard_normal(50_000)
    moments = np.column_stack([x - 0.5, (x - 0.5) ** 2 - 1.0])
    result = maximum_entropy_weights(moments)
    assert result.converged
    design = np.column_stack([np.ones_like(x), x, x ** 2])
    _, a, b = np.linalg.lstsq(design, np.log(result.weights), rcond=None)[0]
    assert a == pytest.approx(0.5, abs=0.02)
    assert abs(b) < 0.01
    assert result.effective_size == pytest.approx(x.size * np.exp(-0.25), rel=0.03)


def test_targets_out_of_reach_are_missed_and_said_so():
    x = np.random.default_rng(2).uniform(0, 1, 2_000)
    exact = maximum_entropy_weights(np.column_stack([x - 2.0]))
    assert not exact.converged  # no weighting of values in [0, 1] has mean 2
    soft = maximum_entropy_weights(np.column_stack([x - 2.0]), np.array([0.05]))
    assert soft.converged and soft.residual > 0.9  # the nearest it can: the largest values


def _toy_cohort(n=4000, seed=3):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"status": ["ok"] * (n - 10) + ["failed"] * 10,
                         "heart_period": 60.0 / rng.uniform(50, 100, n)})


def test_a_toy_population_is_matched_and_failed_members_weigh_nothing():
    table = _toy_cohort()
    fit = fit_population(table, parse_targets(TOY_TARGETS))
    assert fit.matched, fit.report
    assert np.all(fit.weight[-10:] == 0)
    rate = 60.0 / table.heart_period.to_numpy()
    w = fit.weight / fit.weight.sum()
    assert np.sum(w * rate) == pytest.approx(75.0, abs=0.1 * 8.0 / np.sqrt(400))
    assert np.sqrt(np.sum(w * (rate - 75.0) ** 2)) == pytest.approx(8.0, rel=0.02)


def test_shipped_targets_have_sources_and_known_units():
    assert shipped_targets()
    for name in shipped_targets():
        targets = load_targets(name)
        assert targets.source and targets.n > 1
        for t in targets.targets:
            assert t.source and t.sd > 0
            assert t.unit == OBSERVABLE_INDEX[t.observable].unit


@pytest.mark.parametrize("edit, field", [
    (("unit = \"1/min\"", "unit = \"bpm\""), "targets.heart_rate_bpm.unit"),
    (("source = \"the test's choice\"", "source = \"\""), "targets.heart_rate_bpm.source"),
    (("targets.heart_rate_bpm]", "targets.pulse]"), "targets.pulse"),
    (("sd = 8.0", "sd = -1"), "targets.heart_rate_bpm.sd"),
    (("n = 400", "n = 0"), "population.n"),
    (("n = 400", "n = 100000000000000000"), "population.n"),
    (("n = 400", "n = 1e29"), "population.n"),
    (("sd = 8.0", "sd = 1e-300"), "targets.heart_rate_bpm.sd"),
    (("sd = 8.0", "sd = 8.0\nsigma = 2.0"), "targets.heart_rate_bpm.sigma"),
    (("[population]", "correlations = 5\n[population]"), "correlations"),
    (("[population]", "[[correlation]]\nr = 0.2\n[population]"), "correlation"),
    (("source = \"the test's choice\"", "source = \"the test's choice\"\n[[correlations]]\n"
      "between = [[\"a\"], [\"b\"]]\nr = 0.2\nsource = \"x\""), "correlations[0].between"),
])
def test_a_bad_targets_file_names_its_entry(edit, field):
    with pytest.raises(InputError) as error:
        parse_targets(TOY_TARGETS.replace(*edit))
    assert error.value.field == field


SELECTED_TARGETS = TOY_TARGETS.replace("[targets.heart_rate_bpm]", """screened = 1000
[population.selection]
lv_ejection_fraction_percent = { at_least = 55.0 }

[targets.heart_rate_bpm]""")


def _two_part_cohort(n=6000, seed=5):
    """Members of EF >= 55 % with heart rates of 50-100 /min, the others of 90-130 /min."""
    rng = np.random.default_rng(seed)
    selected = rng.uniform(size=n) < 0.5
    rate = np.where(selected, rng.uniform(50, 100, n), rng.uniform(90, 130, n))
    ef = np.where(selected, rng.uniform(0.55, 0.75, n), rng.uniform(0.30, 0.549, n))
    return pd.DataFrame({"status": "ok", "heart_period": 60.0 / rate,
                         "lv_ejection_fraction": ef}), selected


def test_a_selection_is_applied_before_the_moments():
    """The targets describe the selected members: their weighted heart rate meets the table,
    where the whole cohort's would be pulled up by the unselected part."""
    table, selected = _two_part_cohort()
    text = SELECTED_TARGETS.replace("screened = 1000\n", "")
    fit = fit_population(table, parse_targets(text))
    assert fit.matched, fit.report
    rate = 60.0 / table.heart_period.to_numpy()
    w = fit.weight
    assert np.average(rate[selected], weights=w[selected]) == pytest.approx(75.0, abs=0.3)
    assert np.sqrt(np.average((rate[selected] - 75.0) ** 2, weights=w[selected])) == \
        pytest.approx(8.0, rel=0.03)
    assert np.allclose(w[~selected], w[~selected][0])  # the unselected are not constrained
    report = fit.report.set_index("observable")
    assert report.loc["heart_rate_bpm", "cohort_mean"] == pytest.approx(rate[selected].mean())


def test_the_share_selected_is_a_target_among_the_screened():
    table, selected = _two_part_cohort()
    fit = fit_population(table, parse_targets(SELECTED_TARGETS))
    assert fit.matched, fit.report
    share = np.average(selected, weights=fit.weight)
    assert share == pytest.approx(400 / 1000, abs=0.01)
    row = fit.report.set_index("observable").loc["share selected"]
    assert row.weighted_mean == pytest.approx(share) and row.target_mean == 0.4


def test_a_selection_that_keeps_too_few_members_is_refused_naming_it(tmp_path):
    table, _ = _two_part_cohort()
    strict = SELECTED_TARGETS.replace("at_least = 55.0", "at_least = 74.99")
    with pytest.raises(InputError) as error:
        fit_population(table, parse_targets(strict))
    assert error.value.field == "selection of toy"
    assert "lv_ejection_fraction_percent >= 74.99" in str(error.value)
    popsim.cohort(n=60, grade="severe", valve="M1", seed=4, out=tmp_path / "wide.parquet",
                  spec=str(popsim_spec("wide_adult_aortic_stenosis.toml")))
    (tmp_path / "targets.toml").write_text(strict)
    assert "selection of toy" in _refused(tmp_path, "calibrate", "population",
                                          "wide.parquet", "--targets", "targets.toml")


@pytest.mark.parametrize("edit, field", [
    (("at_least = 55.0", "over = 55.0"), "population.selection.lv_ejection_fraction_percent"
                                          ".over"),
    (("lv_ejection_fraction_percent =", "ef ="), "population.selection.ef"),
    (("at_least = 55.0", "at_least = \"high\""),
     "population.selection.lv_ejection_fraction_percent.at_least"),
    (("lv_ejection_fraction_percent = { at_least = 55.0 }", "sex = \"men\""),
     "population.selection.sex"),
    (("screened = 1000", "screened = 10"), "population.screened"),
    (("lv_ejection_fraction_percent = { at_least = 55.0 }", "sex = \"female\""),
     "population.screened"),
])
def test_a_bad_selection_names_its_entry(edit, field):
    with pytest.raises(InputError) as error:
        parse_targets(SELECTED_TARGETS.replace(*edit))
    assert error.value.field == field


def test_a_sex_in_the_selection_is_the_population_s_sex():
    targets = parse_targets(SELECTED_TARGETS.replace(
        "lv_ejection_fraction_percent = { at_least = 55.0 }", "sex = \"female\"").replace(
        "screened = 1000\n", ""))
    assert targets.sex == "female" and targets.selection == ()


def test_shipped_selections_are_read():
    seas = load_targets("seas_low_gradient_severe")
    assert {c.observable for c in seas.selection} == {
        "mean_gradient_mmhg", "valve_area_cm2", "lv_ejection_fraction_percent",
        "peak_velocity_m_s"}
    assert "mean_gradient_mmhg <= 40" in seas.selection_text


def test_analyze_honours_the_weights():
    frame = popsim.cohort(n=40, grade="severe", valve="M1", seed=2)
    ok = frame[frame.status == "ok"].copy()
    half = ok.index[: len(ok) // 2]
    ok["weight"] = 0.0
    ok.loc[half, "weight"] = 2.0
    weighted = describe(ok).set_index("quantity")
    plain = describe(ok.loc[half].drop(columns="weight")).set_index("quantity")
    for quantity in ("doppler_mean_gradient_mmhg", "stroke_volume_ml"):
        # the weighted median is the median of the members that weigh
        assert weighted.loc[quantity, "median"] == pytest.approx(plain.loc[quantity, "median"],
                                                                 rel=1e-12)


def test_the_patient_prior_carries_the_definitions_correlations():
    """The default definition's copula in calibrate patient's prior: its draws have the
    definition's normal-score correlations, and the prior density prefers a pair of values
    that follows a correlation to one that goes against it."""
    from popsim.cohorts.copula import normal_quantile, truncated_cdf
    model = PatientModel(Patient(True, 175.0, 80.0, ()), valve="M1")
    spec = model.spec
    (a, b), r = max(((c.between, c.r) for c in spec.correlations), key=lambda x: abs(x[1]))
    i, j = model.names.index(a), model.names.index(b)
    draws = model.prior_draws(8000, np.random.default_rng(2))
    male = np.ones(len(draws), dtype=bool)
    z = [normal_quantile(truncated_cdf(model.free[k], male, draws[:, k])) for k in (i, j)]
    assert np.corrcoef(*z)[0, 1] == pytest.approx(r, abs=0.05)
    median = np.median(draws, axis=0)
    along, against = median.copy(), median.copy()
    spread_i, spread_j = np.std(draws[:, i]), np.std(draws[:, j])
    along[i] += spread_i
    along[j] += np.sign(r) * spread_j
    against[i] += spread_i
    against[j] -= np.sign(r) * spread_j
    along_density, against_density = model.log_prior(np.vstack([along, against]))
    assert along_density > against_density


@pytest.mark.slow
def test_a_synthetic_patient_is_recovered_and_its_what_if_predicted():
    """A patient made by popsim (a prior draw, M1, measurements with noise): the true value of
    every parameter the data identify lies inside its 90% credible interval, the geometry the
    data cannot see is reported as not identified, and a larger valve lowers the gradient. On
    the nominal definition's prior (uncorrelated)."""
    rng = np.random.default_rng(3)
    nominal = load_spec(DEFAULT_SPEC.with_name("nominal_adult_aortic_stenosis.toml"))
    blank = PatientModel(Patient(True, 175.0, 80.0, ()), valve="M1", spec=nominal)
    truth = blank.prior_draws(1, rng)
    truth[0, -1] = 0.8
    frame, status = blank.simulate(truth)
    assert status[0] == 0
    noise = {"heart_rate_bpm": 2, "systolic_pressure_mmhg": 5, "diastolic_pressure_mmhg": 5,
             "stroke_volume_ml": 6, "lv_ejection_fraction_percent": 4, "mean_gradient_mmhg": 3,
             "peak_velocity_m_s": 0.2, "valve_area_cm2": 0.1}
    measured = tuple(Measurement(name, float(OBSERVABLE_INDEX[name].values(frame)[0] +
                                             rng.normal(0, sd)), sd)
                     for name, sd in noise.items())
    model = PatientModel(Patient(True, 175.0, 80.0, measured), valve="M1", spec=nominal)
    posterior = sample_posterior(model, walkers=32, steps=200, seed=1)
    summary = posterior.summary()
    summary["truth"] = truth[0]
    identified = summary[summary.identified]
    assert {"lv_es", "r_sar", "heart_period", "area_cm2"} <= set(identified.parameter)
    inside = (identified.low_90 <= identified.truth) & (identified.truth <= identified.high_90)
    assert inside.all(), identified
    # M1's flow ignores the mitral and tricuspid annuli: the data cannot identify them
    assert not summary.set_index("parameter").loc[["d_base_mi", "d_base_ti"], "identified"].any()

    request, members, out = posterior_members(model, posterior, 40, seed=0)
    table = chunk_table(request, members, 0, members.params.shape[1], out).to_pandas()
    assert (table.status == "ok").mean() > 0.9
    predictions = predict(table, [Scenario(), Scenario(area_cm2=1.8)]).set_index(
        ["scenario", "quantity"])
    before = predictions.loc[("as calibrated", "mean_gradient_mmhg"), "median"]
    after = predictions.loc[("area 1.8 cm2", "mean_gradient_mmhg"), "median"]
    assert after < 0.5 * before


PATIENT = """
[patient]
sex = "male"
height_cm = 175.0
weight_kg = 80.0

[measurements.heart_rate_bpm]
value = 70.0
sd = 3.0
"""


def test_a_patient_file_is_checked():
    assert parse_patient(PATIENT).measurements[0].value == 70.0
    assert parse_patient(PATIENT + 'unit = "1/min"\n').measurements[0].value == 70.0
    gradient = "[measurements.mean_gradient_mmhg]\nvalue = 40.0\nsd = 4.0\n"
    for edit, field in ((("male", "man"), "patient.sex"),
                        (("sd = 3.0", "sd = 0"), "measurements.heart_rate_bpm.sd"),
                        (("sd = 3.0", "sd = 1e-300"), "measurements.heart_rate_bpm.sd"),
                        (("heart_rate_bpm]", "pulse]"), "measurements.pulse"),
                        (("height_cm = 175.0", "height_cm = 17500.0"), "patient.height_cm"),
                        # ranges, units, unknown tables and keys
                        (("value = 70.0", "value = 0.0"), "measurements.heart_rate_bpm.value"),
                        (("value = 70.0", "value = -70.0"), "measurements.heart_rate_bpm.value"),
                        (("sd = 3.0", 'sd = 3.0\nunit = "bpm"'),
                         "measurements.heart_rate_bpm.unit"),
                        (("sd = 3.0", "sd = 3.0\nnote = 1"), "measurements.heart_rate_bpm.note"),
                        (("weight_kg = 80.0", "weight_kg = 80.0\nage = 70"), "patient.age"),
                        (("[measurements.heart_rate_bpm]", "[measurement.heart_rate_bpm]"),
                         "measurement"),
                        (("sd = 3.0", "sd = 3.0\n" + gradient.replace("40.0", "500.0")),
                         "measurements.mean_gradient_mmhg.value"),
                        (("sd = 3.0", "sd = 3.0\n" + gradient + 'unit = "m/s"'),
                         "measurements.mean_gradient_mmhg.unit"),
                        (("sd = 3.0", "sd = 3.0\n[measurements.lv_ejection_fraction_percent]\n"
                          "value = 150.0\nsd = 5.0"),
                         "measurements.lv_ejection_fraction_percent.value"),
                        (("sd = 3.0", "sd = 3.0\n[measurements.valve_area_cm2]\n"
                          "value = 9.0\nsd = 0.1"), "measurements.valve_area_cm2.value")):
        with pytest.raises(InputError) as error:
            parse_patient(PATIENT.replace(*edit))
        assert error.value.field == field


def _refused(tmp_path, *args):
    before = sorted(os.listdir(tmp_path))
    code, out, err = run_cli(args, cwd=tmp_path)
    lines = err.strip().splitlines()
    assert code == 2, (code, out, err)
    assert len(lines) == 1 and lines[0].startswith("popsim: error: "), err
    assert sorted(os.listdir(tmp_path)) == before, "a refused run left files behind"
    return lines[0]


def test_the_new_commands_refuse_bad_input_in_one_line(tmp_path):
    (tmp_path / "patient.toml").write_text(PATIENT.replace("male", "man"))
    (tmp_path / "targets.toml").write_text(TOY_TARGETS.replace("n = 400", "n = 1"))
    assert "patient.sex" in _refused(tmp_path, "calibrate", "patient", "patient.toml")
    assert "PATIENT" in _refused(tmp_path, "calibrate", "patient", "missing.toml")
    assert "RESULTS" in _refused(tmp_path, "calibrate", "population", "missing.parquet")
    assert "targets" in _refused(tmp_path, "calibrate", "population", "x.parquet",
                                 "--targets", "nothing-such")
    assert "--area" in _refused(tmp_path, "whatif", "missing.parquet", "--area", "9")
    assert "--heart-rate" in _refused(tmp_path, "whatif", "missing.parquet", "--heart-rate",
                                      "500")


def test_calibrate_population_writes_a_weighted_table_every_command_reads(tmp_path):
    popsim.cohort(n=60, grade="severe", valve="M1", seed=4, out=tmp_path / "wide.parquet",
                  spec=str(popsim_spec("wide_adult_aortic_stenosis.toml")))
    (tmp_path / "targets.toml").write_text(TOY_TARGETS)
    code, out, err = run_cli(["calibrate", "population", "wide.parquet", "--targets",
                              "targets.toml"], cwd=tmp_path)
    assert code == 0, err
    assert "heart_rate_bpm" in out and "effective sample size" in out
    weighted = popsim.read(tmp_path / "wide-calibrated.parquet")
    assert weighted.attrs["units"]["weight"] == "1"
    ok = weighted.status == "ok"
    assert weighted.loc[ok, "weight"].mean() == pytest.approx(1.0)
    rate = 60.0 / weighted.loc[ok, "heart_period"]
    assert np.average(rate, weights=weighted.loc[ok, "weight"]) == pytest.approx(75.0, abs=0.5)
    assert (tmp_path / "wide-calibrated.png").stat().st_size > 0
    for args in (["analyze", "wide-calibrated.parquet"],
                 ["plot", "distributions", "wide-calibrated.parquet", "--out", "d.png"],
                 ["whatif", "wide-calibrated.parquet", "--area", "0.9"]):
        code, out, err = run_cli(args, cwd=tmp_path)
        assert code == 0, (args, err)


def popsim_spec(name):
    import popsim.cohorts
    from pathlib import Path
    return Path(popsim.cohorts.__file__).parent / name


def test_a_chain_that_never_moves_is_a_failure_not_a_posterior():
    """A likelihood no proposal can improve on (the walkers' starts the only points of finite
    density, as with an sd of 1e-300): RunFailed, not the starts written as a posterior
   ."""
    from types import SimpleNamespace

    from popsim.errors import RunFailed
    starts = {}

    def prior_draws(n, rng):
        draws = rng.normal(size=(n, 2))
        starts.update({tuple(row): True for row in draws})
        return draws

    def log_posterior(theta):
        return np.array([0.0 if tuple(row) in starts else -np.inf for row in theta])
    model = SimpleNamespace(names=["a", "b"], prior_draws=prior_draws, scale=np.ones(2),
                            log_posterior=log_posterior, evaluations=0,
                            patient=SimpleNamespace(measurements=()))
    with pytest.raises(RunFailed, match="the chain did not move"):
        sample_posterior(model, walkers=4, steps=20, seed=0)


def test_grade_of_area_names_every_area():
    """Above the mild band is no stenosis (not mild), below the critical band still
    critical."""
    from popsim.cohorts.grades import grade_of_area
    areas = np.array([0.2, 0.3, 0.59, 0.6, 0.99, 1.0, 1.49, 1.5, 1.99, 2.0, 3.5])
    assert grade_of_area(areas).tolist() == [
        "critical", "critical", "critical", "severe", "severe", "moderate", "moderate",
        "mild", "mild", "none", "none"]


def test_whatif_keeps_each_member_s_ejection_share():
    """A member's drawn share where the table has it; the table's own definition's law
    where it has none (a table made before the column), never another definition's."""
    from popsim.calibration.whatif import member_shares
    from popsim.cohorts.spec import NOMINAL_SPEC
    nominal = load_spec(NOMINAL_SPEC)
    old = pd.DataFrame({"status": ["ok", "ok"]})
    old.attrs["popsim"] = {"cohort_definition": nominal.text}
    assert np.all(member_shares(old, old) == nominal.timing.share_at_60_bpm)
    drawn = old.assign(ejection_share=[0.8, np.nan])
    assert member_shares(drawn, drawn).tolist() == [0.8, nominal.timing.share_at_60_bpm]


def gaussian_model(measurements=()):
    """A stand-in PatientModel whose posterior is a standard normal in two coordinates."""
    from types import SimpleNamespace
    return SimpleNamespace(names=["a", "b"], scale=np.ones(2), evaluations=0,
                           prior_draws=lambda n, rng: rng.normal(size=(n, 2)),
                           log_posterior=lambda theta: -0.5 * (theta ** 2).sum(axis=1),
                           patient=SimpleNamespace(measurements=measurements))


def test_a_chain_too_short_for_emcees_rule_is_warned_of_and_says_so():
    """A 20-step chain is warned of; a long one is not."""
    from popsim.calibration.posterior import AUTOCORRELATION_LENGTHS
    from popsim.errors import PopsimWarning

    with pytest.warns(PopsimWarning, match="too short for emcee's rule of 50 autocorrelation "
                                           r"times.*--steps \d+ or more"):
        short = sample_posterior(gaussian_model(), walkers=8, steps=20, seed=0)
    assert not short.converged and short.diagnostics()["converged"] is False
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error", PopsimWarning)
        long = sample_posterior(gaussian_model(), walkers=8, steps=3000, seed=0)
    d = long.diagnostics()
    assert long.converged and d["converged"] is True
    assert long.kept_steps >= AUTOCORRELATION_LENGTHS * d["autocorrelation_time_max"]
    assert 0.2 < d["acceptance"] < 0.9 and d["steps_needed"] <= 3000


def test_posterior_draws_are_thinned_and_distinct():
    """No member twice: a rejected move repeats a walker's state, and the written members
    were drawn with replacement from such a chain."""
    posterior = sample_posterior(gaussian_model(), walkers=8, steps=400, seed=1)
    draws = posterior.draws()
    assert len(np.unique(draws, axis=0)) == len(draws)
    assert len(draws) <= posterior.walkers * -(-posterior.kept_steps // posterior.thin)
    assert posterior.thin >= 1 and len(draws) > 8


def test_the_predictive_check_places_each_measurement_in_its_prediction():
    from popsim.calibration.predictive import predictive_check

    measured = (Measurement("heart_rate_bpm", 60.0, 2.0),
                Measurement("heart_rate_bpm", 90.0, 2.0))
    members = pd.DataFrame({"status": ["ok"] * 400,
                            "heart_period": np.random.default_rng(0).normal(1.0, 0.01, 400)})
    check = predictive_check(gaussian_model(measured), members)
    assert check.reproduced.tolist() == [True, False]
    assert 20 < check.percentile[0] < 80 and check.percentile[1] == 100.0
    assert 58 < check.predicted_median[0] < 62
