"""Cohort definitions fitted to real populations: correlated parameters (a Gaussian copula),
calibrate definition recovering a known generating distribution, its refusals, and the
default definition of aortic-stenosis patients it gave (docs/population.md)."""

import hashlib

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli

from popsim.calibration.definition import fit_marginal, fittable
from popsim.calibration.definition import best_iteration, calibrate_definition
from popsim.calibration.targets import parse_targets
from popsim.cohorts.copula import normal_quantile, truncated_cdf, truncated_quantile
from popsim.cohorts.sampler import correlated_uniforms, sample, sample_ejection_share
from popsim.cohorts.spec import DEFAULT_SPEC, NOMINAL_SPEC, load_spec, parse_spec
from popsim.errors import InputError
from popsim.model.parameters import PARAMETER_INDEX, default_vector
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.sampling import sample_members

CORRELATED = """
[[correlations]]
between = ["lv_es", "c_sat"]
r = -0.6
source = "a test"

[[correlations]]
between = ["heart_period", "r_sar"]
r = 0.5
source = "a test"
"""


def _members(spec, n=4000, seed=3):
    return sample_members(CohortRequest(n=n, spec=spec, seed=seed))


def _scores(spec, members, name):
    """Normal scores of a drawn quantity under its own marginal (the copula's coordinates)."""
    dist = next(d for d in spec.parameters if d.name == name)
    x = members.params[PARAMETER_INDEX[name]]
    return normal_quantile(truncated_cdf(dist, members.male, x))


# ------------------------------------------------------------------------ correlations


def test_correlations_are_sampled_with_the_requested_r():
    spec = parse_spec(load_spec(NOMINAL_SPEC).text + CORRELATED)
    members = _members(spec, n=6000)
    for (a, b), r in ((("lv_es", "c_sat"), -0.6), (("heart_period", "r_sar"), 0.5)):
        got = np.corrcoef(_scores(spec, members, a), _scores(spec, members, b))[0, 1]
        assert got == pytest.approx(r, abs=3 * (1 - r ** 2) / np.sqrt(6000))
    unrelated = np.corrcoef(_scores(spec, members, "lv_es"),
                            _scores(spec, members, "heart_period"))[0, 1]
    assert abs(unrelated) < 3 / np.sqrt(6000)


def test_a_correlation_keeps_each_marginal_and_changes_only_what_it_names():
    base = load_spec(NOMINAL_SPEC)
    spec = parse_spec(base.text + CORRELATED)
    plain, correlated = _members(base), _members(spec)
    for name in ("d_base_ao", "h_cusp_ao", "t_cusp_ao", "d_base_mi"):
        assert np.array_equal(plain.params[PARAMETER_INDEX[name]],
                              correlated.params[PARAMETER_INDEX[name]])
    assert np.array_equal(plain.male, correlated.male)
    assert np.array_equal(plain.body["height_cm"], correlated.body["height_cm"])
    lv_es = next(d for d in spec.parameters if d.name == "lv_es")
    x = correlated.params[PARAMETER_INDEX["lv_es"]]
    assert x.min() >= lv_es.low[0] and x.max() <= lv_es.high[0]
    # the marginal: the same truncated normal, by its quantiles
    assert np.quantile(x, [0.1, 0.5, 0.9]) == pytest.approx(
        np.quantile(plain.params[PARAMETER_INDEX["lv_es"]], [0.1, 0.5, 0.9]), rel=0.03)


def test_a_definition_without_correlations_draws_todays_members():
    """The members of the nominal definition, seed 5: a digest recorded at 26630bc (before
    the copula), so correlations cost nothing to a definition that has none."""
    members = _members(load_spec(NOMINAL_SPEC), n=64, seed=5)
    digest = hashlib.sha256(members.params.tobytes() + members.male.tobytes() + b"".join(
        members.body[k].tobytes() for k in sorted(members.body))).hexdigest()
    assert digest == NOMINAL_MEMBERS_DIGEST


NOMINAL_MEMBERS_DIGEST = "a1422642c1d2d0a70462e9360023db510b125ed3433c263dd86023b5caf28c01"


def test_truncated_quantile_inverts_the_distribution_function():
    spec = load_spec(NOMINAL_SPEC)
    u = np.linspace(0.001, 0.999, 201)
    male = np.zeros(u.size, dtype=bool)
    for dist in spec.parameters:
        if dist.low == dist.high:  # a fixed ratio
            continue
        x = truncated_quantile(dist, male, u)
        assert np.allclose(truncated_cdf(dist, male, x), u, atol=1e-9), dist.name


@pytest.mark.parametrize("block, field", [
    ('between = ["lv_es", "lv_ess"]\nr = 0.3', "correlations[0].between"),
    ('between = ["lv_es", "lv_es"]\nr = 0.3', "correlations[0].between"),
    ('between = ["lv_es", "c_sat"]\nr = 1.0', "correlations[0].r"),
    ('between = ["lv_es", "c_sat"]\nr = "high"', "correlations[0].r"),
    ('between = ["lv_es", "c_sat"]\nrho = 0.3', "correlations[0].rho"),
    ('between = ["lv_es", "p_start"]\nr = 0.3', "correlations[0].between"),       # not drawn
    ('between = ["lv_es", "d_sinus_ao"]\nr = 0.3', "correlations[0].between"),    # a ratio
    ('between = ["lv_es", "r_scp"]\nr = 0.3', "correlations[0].between"),         # a ratio
])
def test_bad_correlations_name_their_entry(block, field):
    with pytest.raises(InputError) as error:
        parse_spec(load_spec(NOMINAL_SPEC).text + "\n[[correlations]]\n" + block + "\n")
    assert error.value.field == field


def test_a_correlation_matrix_that_is_not_positive_definite_is_refused():
    text = load_spec(NOMINAL_SPEC).text + "".join(
        f'\n[[correlations]]\nbetween = ["{a}", "{b}"]\nr = {r}\n'
        for a, b, r in (("lv_es", "c_sat", 0.9), ("c_sat", "r_sar", 0.9),
                        ("lv_es", "r_sar", -0.9)))
    with pytest.raises(InputError) as error:
        parse_spec(text)
    assert error.value.field == "correlations" and "positive definite" in error.value.allowed


def test_a_typo_of_the_correlations_table_is_refused():
    with pytest.raises(InputError) as error:
        parse_spec(load_spec(NOMINAL_SPEC).text + '\n[[correlation]]\nbetween = ["lv_es", '
                   '"c_sat"]\nr = 0.2\n')
    assert error.value.field == "correlation"


def test_a_bad_correlation_through_the_command_line_writes_nothing(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(load_spec(NOMINAL_SPEC).text + '\n[[correlations]]\nbetween = ["lv_es", '
                    '"nothing"]\nr = 0.2\n')
    code, _, err = run_cli(["cohort", "--spec", spec, "--n", "4", "--quiet"], tmp_path)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "correlations[0]" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


# ------------------------------------------------------------ calibrate definition, a toy

TOY_WIDE = """
[cohort]
name = "toy-wide"
male_fraction = 0.5

[parameters.lv_es]
distribution = "uniform"
low = 0.8
high = 5.0
source = "the toy's prior"

[parameters.c_sat]
distribution = "uniform"
low = 0.3
high = 2.0
source = "the toy's prior"
"""
TOY_MAP = np.array([[15.0, -20.0], [5.0, 10.0]])   # (systolic, diastolic) = A (lv_es, c_sat) + b
TOY_OFFSET = np.array([100.0, 60.0])
TRUE_MEAN, TRUE_SD, TRUE_R = np.array([2.5, 1.0]), np.array([0.5, 0.25]), 0.5


def _toy_targets() -> str:
    """The toy population's observables: a linear map of the true normal parameters."""
    covariance = np.diag(TRUE_SD) @ np.array([[1, TRUE_R], [TRUE_R, 1]]) @ np.diag(TRUE_SD)
    mean = TOY_MAP @ TRUE_MEAN + TOY_OFFSET
    cov = TOY_MAP @ covariance @ TOY_MAP.T
    sd = np.sqrt(np.diag(cov))
    r = cov[0, 1] / (sd[0] * sd[1])
    return f"""
[population]
name = "toy"
n = 20000
source = "the toy's truth"

[targets.systolic_pressure_mmhg]
mean = {mean[0]}
sd = {sd[0]}
unit = "mmHg"
source = "the toy's truth"

[targets.diastolic_pressure_mmhg]
mean = {mean[1]}
sd = {sd[1]}
unit = "mmHg"
source = "the toy's truth"

[[correlations]]
between = ["systolic_pressure_mmhg", "diastolic_pressure_mmhg"]
r = {r}
source = "the toy's truth"
"""


def _toy_cohort(text: str, k: int, n: int = 4000) -> pd.DataFrame:
    """The toy model: a cohort of ``text``'s definition, its pressures a linear map."""
    spec = parse_spec(text)
    uniforms = correlated_uniforms(spec, n, np.random.default_rng(100 + k))
    male, values = sample(spec, n, np.random.default_rng(k), default_vector(), uniforms)
    x = np.column_stack([values["lv_es"], values["c_sat"]])
    y = x @ TOY_MAP.T + TOY_OFFSET
    return pd.DataFrame({"status": "ok", "sex": np.where(male, "male", "female"),
                         "grade": "severe", "lv_es": x[:, 0], "c_sat": x[:, 1],
                         "systemic_arterial_systolic_mmhg": y[:, 0],
                         "systemic_arterial_diastolic_mmhg": y[:, 1]})


def test_calibrate_definition_recovers_a_known_generating_distribution():
    wide = parse_spec(TOY_WIDE)
    assert fittable(wide) == ["lv_es", "c_sat"]
    history = calibrate_definition(wide, _toy_cohort(TOY_WIDE, 0, 10_000),
                                   [parse_targets(_toy_targets())], ["lv_es", "c_sat"],
                                   _toy_cohort, iterations=4, about="a test")
    fitted = parse_spec(best_iteration(history).text)
    for dist, mean, sd in zip(fitted.parameters, TRUE_MEAN, TRUE_SD):
        assert dist.distribution == "normal"
        assert dist.mean[0] == pytest.approx(mean, abs=0.05 * sd), dist.name
        assert dist.sd[0] == pytest.approx(sd, rel=0.05), dist.name
    (correlation,) = fitted.correlations
    assert correlation.r == pytest.approx(TRUE_R, abs=0.05)
    assert best_iteration(history).share > 0.9  # its own cohort needs no weights
    assert "the toy's prior" in best_iteration(history).text  # the wide prior is named
    assert "iteration" in fitted.parameters[0].source


def _selected_truth_parameters(seed: int = 99, n: int = 400_000) -> np.ndarray:
    """Draws [member, (lv_es, c_sat)] of the toy's truth whose diastolic pressure is at
    least 80 mmHg: the members a study selecting on it would see."""
    rng = np.random.default_rng(seed)
    covariance = np.diag(TRUE_SD) @ np.array([[1, TRUE_R], [TRUE_R, 1]]) @ np.diag(TRUE_SD)
    x = rng.multivariate_normal(TRUE_MEAN, covariance, n)
    return x[(x @ TOY_MAP.T + TOY_OFFSET)[:, 1] >= 80.0]


def _selected_toy_targets() -> str:
    """The toy's truth among the members with a diastolic pressure of at least 80 mmHg (its
    selected moments by Monte Carlo)."""
    kept = _selected_truth_parameters() @ TOY_MAP.T + TOY_OFFSET
    return f"""
[population]
name = "toy selected"
n = 20000
source = "the toy's truth"

[population.selection]
diastolic_pressure_mmhg = {{ at_least = 80.0 }}

[targets.systolic_pressure_mmhg]
mean = {kept[:, 0].mean()}
sd = {kept[:, 0].std()}
unit = "mmHg"
source = "the toy's truth"

[targets.diastolic_pressure_mmhg]
mean = {kept[:, 1].mean()}
sd = {kept[:, 1].std()}
unit = "mmHg"
source = "the toy's truth"

[[correlations]]
between = ["systolic_pressure_mmhg", "diastolic_pressure_mmhg"]
r = {np.corrcoef(kept.T)[0, 1]}
source = "the toy's truth"
"""


def test_calibrate_definition_fits_the_population_whose_selected_part_matches():
    """Targets of the members a study selected (diastolic >= 80 mmHg): the fitted definition
    is the whole population they were selected from, not the selected part."""
    wide = parse_spec(TOY_WIDE)
    history = calibrate_definition(wide, _toy_cohort(TOY_WIDE, 0, 10_000),
                                   [parse_targets(_selected_toy_targets())],
                                   ["lv_es", "c_sat"], _toy_cohort, iterations=5,
                                   about="a test", accept_share=0.99)
    fitted = parse_spec(best_iteration(history).text)
    # the selected members' own parameters, of which a fit of the selected part alone would
    # be made: about 0.4 SD above the population's in lv_es
    selected_mean = _selected_truth_parameters().mean(axis=0)
    assert selected_mean[0] - TRUE_MEAN[0] > 0.35 * TRUE_SD[0]
    for dist, mean, sd, biased in zip(fitted.parameters, TRUE_MEAN, TRUE_SD, selected_mean):
        # a selection hides part of the population: its selected moments pin the
        # definition less tightly than a whole population's (0.05 SD in the test above)
        assert dist.mean[0] == pytest.approx(mean, abs=0.15 * sd), dist.name
        assert abs(dist.mean[0] - mean) < abs(biased - mean) or abs(biased - mean) < 0.1 * sd
        assert dist.sd[0] == pytest.approx(sd, rel=0.1), dist.name
    (correlation,) = fitted.correlations
    assert correlation.r == pytest.approx(TRUE_R, abs=0.1)


TOY_TIMING = """
[timing.ejection_time_ms]
intercept = 413.0
slope = 1.7
sd = 0.001
source = "the toy's law"

[timing.ejection_share]
distribution = "uniform"
low = 0.6
high = 1.0
slope_per_bpm = 0.0
source = "the toy's prior"

[timing.relaxation_fraction]
value = 0.15
source = "the toy's law"
"""
SHARE_MEAN, SHARE_SD = 0.85, 0.05
TOY_EJECTION_S = 0.25  # the toy model's ejection time is this times 0.85 / share


def _share_targets() -> str:
    """The toy's ejection time, 1000 TOY_EJECTION_S SHARE_MEAN / share, to first order in
    the share's sd, of a share of N(SHARE_MEAN, SHARE_SD)."""
    mean = 1000 * TOY_EJECTION_S
    return f"""
[population]
name = "toy timing"
n = 5000
source = "the toy's truth"

[targets.ejection_time_ms]
mean = {mean * (1 + (SHARE_SD / SHARE_MEAN) ** 2)}
sd = {mean * SHARE_SD / SHARE_MEAN}
unit = "ms"
source = "the toy's truth"
"""


def _share_cohort(text: str, k: int, n: int = 6000) -> pd.DataFrame:
    spec = parse_spec(text)
    rng = np.random.default_rng(k)
    uniforms = correlated_uniforms(spec, n, rng)
    male, values = sample(spec, n, rng, default_vector(), uniforms)
    share = sample_ejection_share(spec, male, np.random.default_rng(50 + k), uniforms)
    return pd.DataFrame({"status": "ok", "sex": np.where(male, "male", "female"),
                         "grade": "severe", "lv_es": values["lv_es"], "c_sat": values["c_sat"],
                         "ejection_share": share,
                         "ejection_time_s": TOY_EJECTION_S * SHARE_MEAN / share})


def test_the_ejection_share_is_fitted_to_ejection_times():
    """A drawn [timing.ejection_share] is fittable, fitted like a parameter and written back
    with the law's slope."""
    wide = parse_spec(TOY_WIDE + TOY_TIMING)
    assert "ejection_share" in fittable(wide)
    history = calibrate_definition(wide, _share_cohort(wide.text, 0, 12_000),
                                   [parse_targets(_share_targets())], ["ejection_share"],
                                   _share_cohort, iterations=4, about="a test")
    fitted = parse_spec(best_iteration(history).text)
    share = fitted.timing.share_distribution
    assert share.distribution in ("normal", "lognormal")
    assert share.mean[0] == pytest.approx(SHARE_MEAN, abs=0.1 * SHARE_SD)
    assert share.sd[0] == pytest.approx(SHARE_SD, rel=0.1)
    assert fitted.timing.share_at_60_bpm == share.mean[0]
    assert "iteration" in share.source and "the toy's prior" in share.source
    assert fitted.timing.share_slope_per_bpm == 0.0


def test_a_definition_that_draws_the_share_draws_it_and_nothing_else_changes():
    wide = load_spec(DEFAULT_SPEC.with_name("wide_adult_aortic_stenosis.toml")).text
    drawn_share = 'distribution = "uniform"\nlow = 0.7\nhigh = 1.0\n'
    assert drawn_share in wide
    fixed = parse_spec(wide.replace(drawn_share, "at_60_bpm = 0.713\n"))
    drawn = parse_spec(wide.replace(drawn_share, 'distribution = "normal"\nmean = 0.8\n'
                                                 'sd = 0.05\nlow = 0.7\nhigh = 1.0\n'))
    before, after = _members(fixed, n=500), _members(drawn, n=500)
    assert np.all(before.ejection_share == 0.713)
    assert 0.7 <= after.ejection_share.min() and after.ejection_share.max() <= 1.0
    assert after.ejection_share.mean() == pytest.approx(0.8, abs=0.01)
    timing = [PARAMETER_INDEX["t1_fraction"], PARAMETER_INDEX["t2_fraction"]]
    others = np.setdiff1d(np.arange(before.params.shape[0]), timing)
    assert np.array_equal(before.params[others], after.params[others])
    assert np.array_equal(before.body["height_cm"], after.body["height_cm"])
    assert not np.array_equal(before.params[timing], after.params[timing])


BODY_HEART = """
[[correlations]]
between = ["height_cm", "lv_ed"]
r = -0.45
source = "a test"
"""


def test_a_body_heart_correlation_is_drawn_with_its_r():
    wide = load_spec(DEFAULT_SPEC.with_name("wide_adult_aortic_stenosis.toml"))
    spec = parse_spec(wide.text + BODY_HEART)
    members = _members(spec, n=6000)
    height = next(d for d in spec.body if d.name == "height_cm")
    got = np.corrcoef(normal_quantile(truncated_cdf(height, members.male,
                                                    members.body["height_cm"])),
                      _scores(spec, members, "lv_ed"))[0, 1]
    assert got == pytest.approx(-0.45, abs=3 * (1 - 0.45 ** 2) / np.sqrt(6000))


def test_the_fit_couples_body_size_to_the_heart():
    """Weights that make stroke volume grow with height: the fitted copula gives height and
    the parameter a correlation, height's marginal left as the wide definition draws it."""
    from popsim.calibration.definition import coupled_body, fit_definition
    from popsim.calibration.population import PopulationFit
    wide = load_spec(DEFAULT_SPEC.with_name("wide_adult_aortic_stenosis.toml"))
    members = _members(wide, n=6000)
    table = pd.DataFrame({"status": "ok", "sex": np.where(members.male, "male", "female"),
                          "lv_ed": members.params[PARAMETER_INDEX["lv_ed"]],
                          **{k: v for k, v in members.body.items()}})
    assert coupled_body(wide, ["lv_ed"]) == ["height_cm", "bmi_kg_m2"]
    z_height = normal_quantile(truncated_cdf(next(d for d in wide.body
                                                  if d.name == "height_cm"),
                                             members.male, table.height_cm.to_numpy()))
    weight = np.exp(-0.8 * z_height * (table.lv_ed.to_numpy() - 0.2) / 0.1)
    fit = PopulationFit(weight / weight.mean(), np.ones(len(table), bool), None,
                        pd.DataFrame())
    fitted = fit_definition(wide, table, fit, np.ones(len(table), bool), ["lv_ed"],
                            "a test", False, couple_body=True)
    assert not any("height_cm" in c.between for c in fit_definition(
        wide, table, fit, np.ones(len(table), bool), ["lv_ed"], "a test", False).spec.correlations)
    r = {tuple(c.between): c.r for c in fitted.spec.correlations}
    assert r[("lv_ed", "height_cm")] < -0.2
    assert abs(r.get(("lv_ed", "bmi_kg_m2"), 0.0)) < 0.1
    height = next(d for d in fitted.spec.body if d.name == "height_cm")
    assert height == next(d for d in wide.body if d.name == "height_cm")


def test_fit_marginal_tells_a_lognormal_from_a_normal():
    rng = np.random.default_rng(4)
    x = rng.lognormal(np.log(1.0), 0.5, 20_000)
    x = x[(x > 0.2) & (x < 4.0)]
    fit = fit_marginal("c_sat", x, np.ones(x.size), 0.2, 4.0)
    assert fit.distribution == "lognormal"
    y = rng.normal(2.0, 0.4, 20_000)
    y = y[(y > 0.8) & (y < 5.0)]
    fit = fit_marginal("lv_es", y, np.ones(y.size), 0.8, 5.0)
    assert fit.distribution == "normal" and fit.mean[0] == pytest.approx(2.0, abs=0.02)


# ------------------------------------------------------ calibrate definition, the command


@pytest.fixture(scope="module")
def small_wide(tmp_path_factory):
    """A small wide cohort (M1, 60 severe members) for the command's plumbing."""
    folder = tmp_path_factory.mktemp("wide")
    code, _, err = run_cli(["cohort", "--n", "60", "--grade", "severe", "--valve", "M1",
                            "--spec", DEFAULT_SPEC.with_name("wide_adult_aortic_stenosis.toml"),
                            "--out", "wide.parquet", "--quiet"], folder)
    assert code == 0, err
    return folder / "wide.parquet"


def _without_selection(name: str) -> str:
    """A shipped targets file's text less its [population.selection] (60 members keep too
    few of a selection for the command's plumbing)."""
    import re
    from popsim.calibration.targets import load_targets
    text = load_targets(name).text
    return re.sub(r"\[population\.selection\]\n(.+\n)+", "", text)


def test_calibrate_definition_writes_a_definition_with_its_provenance(small_wide, tmp_path):
    (tmp_path / "seas.toml").write_text(_without_selection("seas_low_gradient_severe"))
    code, out, err = run_cli(["calibrate", "definition", small_wide, "--targets",
                              "seas.toml", "--out", "fitted.toml",
                              "--iterations", "1", "--members", "40", "--quiet"], tmp_path)
    assert code == 0, err
    fitted = load_spec(tmp_path / "fitted.toml")
    wide = load_spec(DEFAULT_SPEC.with_name("wide_adult_aortic_stenosis.toml"))
    assert [d.name for d in fitted.parameters] == [d.name for d in wide.parameters]
    for dist in fitted.parameters:
        source_of_wide = next(d.source for d in wide.parameters if d.name == dist.name)
        if dist.name in fittable(wide):
            assert dist.distribution in ("normal", "lognormal")
            assert "iteration 1" in dist.source and "wide.parquet" in dist.source
            assert "seas" in dist.source.lower() and source_of_wide in dist.source
        else:
            assert dist.source == source_of_wide
    assert "mean_gradient" not in out  # the gradient and the area are not fitted
    assert (tmp_path / "fitted.toml.iterations" / "definition-1.toml").exists()
    # a second run into the same place is refused, --resume reads the finished iteration
    code, _, err = run_cli(["calibrate", "definition", small_wide, "--targets",
                            "seas.toml", "--out", "fitted.toml",
                            "--iterations", "1", "--members", "40", "--quiet"], tmp_path)
    assert code == 2 and "--resume" in err
    code, _, err = run_cli(["calibrate", "definition", small_wide, "--targets",
                            "seas.toml", "--out", "fitted.toml",
                            "--iterations", "1", "--members", "40", "--quiet", "--resume"],
                           tmp_path)
    assert code == 0, err
    # a resume with other settings is refused, naming them
    code, _, err = run_cli(["calibrate", "definition", small_wide, "--targets",
                            "seas.toml", "--out", "fitted.toml", "--iterations", "1",
                            "--members", "30", "--quiet", "--resume"], tmp_path)
    assert code == 2 and "members: 40 then, 30 now" in err, err
    # a damaged iteration cohort is computed again on --resume
    (cohort,) = (tmp_path / "fitted.toml.iterations").glob("cohort-1-*.parquet")
    cohort.write_bytes(cohort.read_bytes()[:100])
    code, _, err = run_cli(["calibrate", "definition", small_wide, "--targets",
                            "seas.toml", "--out", "fitted.toml", "--iterations", "1",
                            "--members", "40", "--quiet", "--resume"], tmp_path)
    assert code == 0, err
    assert f"{cohort.name} of an earlier run is damaged and is computed again" in err
    assert len(pd.read_parquet(cohort)) == 40


def test_calibrate_definition_shares_members_over_the_grades(small_wide, tmp_path):
    """--members counts every member of an iteration, whatever the wide file's grades: 20
    members of a grade-all wide file are 4 a grade, not 20."""
    from popsim.calibration.definition_run import DefinitionRun

    (tmp_path / "seas.toml").write_text(_without_selection("seas_low_gradient_severe"))
    run = DefinitionRun.prepare([small_wide], [str(tmp_path / "seas.toml")], tmp_path / "f.toml",
                                None, 1, 40, 1, False, True)
    assert run.group_sizes() == [40]
    wide = run.wides[0]
    everyone = dict(wide.fingerprint, grade="all")
    run.wides[0] = type(wide)(wide.path, wide.frame, everyone)
    run.members = 20
    assert run.group_sizes() == [4]


def test_calibrate_definition_refuses_what_it_would_fail_on_later(small_wide, tmp_path):
    """Before any cohort runs: --members below what the targets need, wide
    files of two valve models, a file where OUT.iterations/ goes."""
    import shutil

    import pyarrow.parquet as pq

    (tmp_path / "seas.toml").write_text(_without_selection("seas_low_gradient_severe"))
    base = ["calibrate", "definition", "wide.parquet", "--targets", "seas.toml", "--out",
            "f.toml", "--quiet"]
    shutil.copy(small_wide, tmp_path / "wide.parquet")
    code, _, err = run_cli([*base, "--members", "5"], tmp_path)
    assert code == 2 and "--members must be an integer >= " in err, err
    table = pq.read_table(small_wide)
    meta = dict(table.schema.metadata)
    meta[b"popsim.request"] = meta[b"popsim.request"].replace(b'"valve": "M1"',
                                                              b'"valve": "M3"')
    pq.write_table(table.replace_schema_metadata(meta), tmp_path / "m3.parquet")
    code, _, err = run_cli([*base, "m3.parquet"], tmp_path)
    assert code == 2 and "cohorts of one valve model" in err and "M1 and M3" in err, err
    (tmp_path / "f.toml.iterations").write_text("")
    code, _, err = run_cli(base, tmp_path)
    assert code == 2 and "f.toml.iterations is free (it is a file)" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "f.toml.iterations", "m3.parquet", "seas.toml", "wide.parquet"]
    # another calibration writing f.toml holds its lock: refused by name, even for --resume
    #
    import json
    import os
    import socket
    (tmp_path / "f.toml.iterations").unlink()
    (tmp_path / "f.toml.lock").write_text(json.dumps({"pid": os.getpid(),
                                                      "host": socket.gethostname()}))
    for extra in ([], ["--resume"]):
        code, _, err = run_cli([*base, *extra], tmp_path)
        assert code == 2 and "being written by popsim pid" in err, err


@pytest.mark.parametrize("args, field", [
    (["--targets", "no_such_targets"], "--targets"),
    (["--targets", "seas_low_gradient_severe", "--fit", "lv_es,d_sinus_ao"], "--fit"),
    (["--targets", "seas_low_gradient_severe", "--fit", "nothing"], "--fit"),
    (["--targets", "seas_low_gradient_severe", "--iterations", "0"], "--iterations"),
    (["--targets", "seas_low_gradient_severe", "--members", "0"], "--members"),
    (["--targets", "seas_low_gradient_severe", "--accept", "0"], "--accept"),
    (["--targets", "seas_low_gradient_severe", "--accept", "1.5"], "--accept"),
])
def test_calibrate_definition_refuses_bad_input_before_any_work(small_wide, tmp_path, args,
                                                                field):
    code, _, err = run_cli(["calibrate", "definition", small_wide, "--out", "fitted.toml",
                            "--quiet", *args], tmp_path)
    assert code == 2 and len(err.strip().splitlines()) == 1 and field in err, err
    assert list(tmp_path.iterdir()) == []


def test_calibrate_definition_refuses_targets_of_only_what_the_model_predicts(small_wide,
                                                                              tmp_path):
    targets = tmp_path / "gradient.toml"
    targets.write_text('[population]\nname = "g"\nn = 100\nsource = "a test"\n'
                       '[targets.mean_gradient_mmhg]\nmean = 30.0\nsd = 8.0\nunit = "mmHg"\n'
                       'source = "a test"\n')
    code, _, err = run_cli(["calibrate", "definition", small_wide, "--targets", targets,
                            "--out", "fitted.toml"], tmp_path)
    assert code == 2 and "--targets" in err and "mean_gradient_mmhg" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gradient.toml"]


@pytest.mark.parametrize("extra, field", [
    ('grades = ["serious"]', "population.grades"),
    ('sex = "other"', "population.sex"),
    ("male_fraction = 1.5", "population.male_fraction"),
    ('sex = "male"\nmale_fraction = 0.5', "population.male_fraction"),
    ("size = 3", "population.size"),
])
def test_bad_population_entries_of_a_targets_file_are_refused(small_wide, tmp_path, extra,
                                                               field):
    targets = tmp_path / "targets.toml"
    targets.write_text(f'[population]\nname = "p"\nn = 100\nsource = "a test"\n{extra}\n'
                       '[targets.heart_rate_bpm]\nmean = 70.0\nsd = 10.0\nunit = "1/min"\n'
                       'source = "a test"\n')
    code, _, err = run_cli(["calibrate", "definition", small_wide, "--targets", targets,
                            "--out", "fitted.toml"], tmp_path)
    assert code == 2 and field in err and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["targets.toml"]


def test_a_targets_file_of_one_grade_constrains_only_its_members():
    """Weights to a heart rate of one grade move that grade's members and leave the other's
    alone."""
    rng = np.random.default_rng(8)
    table = pd.DataFrame({"status": "ok", "sex": rng.choice(["female", "male"], 4000),
                          "grade": np.repeat(["mild", "severe"], 2000),
                          "heart_period": 60.0 / rng.uniform(50, 100, 4000)})
    targets = parse_targets('[population]\nname = "p"\nn = 400\nsource = "a test"\n'
                            'grades = ["severe"]\nmale_fraction = 0.7\n'
                            '[targets.heart_rate_bpm]\nmean = 85.0\nsd = 5.0\nunit = "1/min"\n'
                            'source = "a test"\n')
    from popsim.calibration.population import fit_population
    fit = fit_population(table, targets)
    assert fit.matched, fit.report
    severe = (table.grade == "severe").to_numpy()
    rate = 60.0 / table.heart_period.to_numpy()
    w = fit.weight
    assert np.average(rate[severe], weights=w[severe]) == pytest.approx(85.0, abs=0.5)
    assert np.average((table.sex == "male")[severe], weights=w[severe]) == pytest.approx(
        0.7, abs=0.02)
    assert np.allclose(w[~severe], w[~severe][0])  # the mild members keep equal weights


# ------------------------------------------------------------------- the default it gave


@pytest.fixture(scope="module")
def default_severe(tmp_path_factory):
    """An unweighted severe M3 cohort of the default definition."""
    out = tmp_path_factory.mktemp("default") / "severe.parquet"
    code, _, err = run_cli(["cohort", "--n", "300", "--grade", "severe", "--seed", "21",
                            "--out", out, "--quiet"], out.parent)
    assert code == 0, err
    return out


def _within(frame, names, mean_sd: float, sd_ratio: float, skip=()) -> None:
    """Each targets file's fitted observables, over the members its selection keeps, within
    ``mean_sd`` target SDs of its mean and ``sd_ratio`` of its SD."""
    from popsim.calibration.observables import OBSERVABLE_INDEX
    from popsim.calibration.population import selected
    from popsim.calibration.targets import load_targets
    for name in names:
        targets = load_targets(name)
        kept = frame[selected(frame, targets)]
        assert len(kept) >= 50, name
        for target in targets.targets:
            observable = OBSERVABLE_INDEX[target.observable]
            if not observable.fits_definition or target.observable in skip:
                continue
            x = observable.values(kept)
            assert abs(x.mean() - target.mean) <= mean_sd * target.sd, (name, target.observable)
            assert abs(x.std() / target.sd - 1) <= sd_ratio, (name, target.observable)


def test_the_default_draws_patients_with_aortic_stenosis(default_severe):
    """Looser versions of the goals of docs/population.md (2,000 members there, 300 here),
    each table's selection applied."""
    import popsim
    frame = popsim.read(default_severe)
    ok = frame[frame.status.astype(str) == "ok"]
    assert len(ok) >= 0.98 * len(frame)
    assert 55 <= 100 * ok.lv_ejection_fraction.mean() <= 68
    small = ok[ok.area_cm2 < 1.0]
    assert (small.lv_ejection_fraction < 0.5).mean() <= 0.35
    _within(ok, ["severe_stenosis_ejection_time"], 0.3, 0.3)
    _within(ok, ["low_gradient_severe_409"], 0.6, 0.3)  # held out
    spec = load_spec()
    assert spec.correlations and "nominal" not in spec.name
    assert all("iteration" in d.source for d in spec.drawn if d.name in (
        "lv_es", "r_sar", "c_sat", "lv_ed", "heart_period", "ejection_share"))


@pytest.mark.slow
def test_the_default_s_seas_members_are_the_tables_patients(tmp_path):
    """The SEAS table over the members its criteria keep (about 6% of the severe grade:
    2,000 members for about 100). SVi and LVEF within 0.6 SD: the table's flow at its area
    lies above its own gradient criterion under the model (docs/population.md, "Where the
    goals are missed"), the rest within 0.3 SD."""
    import popsim
    out = tmp_path / "severe.parquet"
    code, _, err = run_cli(["cohort", "--n", "2000", "--grade", "severe", "--seed", "23",
                            "--out", out, "--quiet"], tmp_path)
    assert code == 0, err
    frame = popsim.read(out)
    ok = frame[frame.status.astype(str) == "ok"]
    missed = ("stroke_volume_index_ml_m2", "lv_ejection_fraction_percent")
    _within(ok, ["seas_low_gradient_severe"], 0.3, 0.3, skip=missed)
    from popsim.calibration.population import selected
    from popsim.calibration.targets import load_targets
    seas = load_targets("seas_low_gradient_severe")
    kept = ok[selected(ok, seas)]
    assert abs(kept.stroke_volume_index_ml_m2.mean() - 35.1) <= 0.6 * 7.0
    assert abs(100 * kept.lv_ejection_fraction.mean() - 66.6) <= 0.6 * 6.0


@pytest.mark.slow
def test_the_valve_replacement_candidates_are_the_tables_patients(tmp_path):
    """Looser versions of the candidates' goals (docs/population.md) on 300 severe members:
    the fitted table's ejection fraction and the held-out tables'."""
    import popsim
    from popsim.cohorts.spec import CANDIDATES_SPEC
    out = tmp_path / "candidates.parquet"
    code, _, err = run_cli(["cohort", "--n", "300", "--grade", "severe", "--seed", "22",
                            "--spec", CANDIDATES_SPEC, "--out", out, "--quiet"], tmp_path)
    assert code == 0, err
    frame = popsim.read(out)
    ok = frame[frame.status.astype(str) == "ok"]
    assert len(ok) >= 0.95 * len(frame)
    _within(ok, ["partner1_core_lab"], 0.3, 0.3)
    _within(ok, ["tavi_registry_3972", "tavi_120"], 0.6, 0.6)
    assert 0.1 <= (ok.lv_ejection_fraction < 0.5).mean() <= 0.6


def test_rows_of_the_default_are_the_models(default_severe):
    """Random rows of the default, re-simulated from their own parameters by simulate
    --member, give their rows exactly."""
    import json
    import popsim
    from popsim.model.tables import SUMMARY_NAMES
    frame = popsim.read(default_severe)
    for index in np.random.default_rng(5).choice(len(frame), 2, replace=False):
        code, out, err = run_cli(["simulate", "--member", f"{default_severe}:{index}",
                                  "--json"], default_severe.parent)
        assert code == 0, err
        record = json.loads(out)
        row = frame.iloc[index]
        assert record["beats"] == row.n_beats
        for name in SUMMARY_NAMES:
            assert record[name] == row[name] or (record[name] is None and np.isnan(row[name]))


def test_groups_of_members_are_held_to_one_population():
    """A heart rate measured in the severe members only: with the groups held to one
    population, the mild members' weighted heart periods follow the severe ones'."""
    from popsim.calibration.definition import weigh
    rng = np.random.default_rng(9)
    table = pd.DataFrame({"status": "ok", "sex": rng.choice(["female", "male"], 6000),
                          "grade": np.repeat(["mild", "severe"], 3000),
                          "heart_period": rng.uniform(0.55, 1.3, 6000),
                          "stroke_volume_index_ml_m2": rng.normal(40, 8, 6000)})
    severe_rate = parse_targets('[population]\nname = "s"\nn = 400\nsource = "a test"\n'
                                'grades = ["severe"]\n[targets.heart_rate_bpm]\nmean = 80.0\n'
                                'sd = 6.0\nunit = "1/min"\nsource = "a test"\n')
    mild_flow = parse_targets('[population]\nname = "m"\nn = 400\nsource = "a test"\n'
                              'grades = ["mild"]\n[targets.stroke_volume_index_ml_m2]\n'
                              'mean = 42.0\nsd = 8.0\nunit = "mL/m2"\nsource = "a test"\n')
    fit = weigh(table, [severe_rate, mild_flow], ["heart_period"])
    rate = 60.0 / table.heart_period.to_numpy()
    mild = (table.grade == "mild").to_numpy()
    for group in (mild, ~mild):
        assert np.average(rate[group], weights=fit.weight[group]) == pytest.approx(80.0, abs=1.0)


def test_fit_marginal_by_sex_fits_each_sex_on_its_own_members():
    rng = np.random.default_rng(6)
    male = rng.random(20_000) < 0.5
    x = np.where(male, rng.normal(172.0, 7.0, male.size), rng.normal(158.0, 6.0, male.size))
    fit = fit_marginal("height_cm", x, np.ones(x.size), (135.0, 145.0), (185.0, 205.0), male)
    assert fit.mean == pytest.approx((158.0, 172.0), abs=0.2)
    assert fit.sd == pytest.approx((6.0, 7.0), rel=0.03)


def test_a_cohort_of_a_paper_case_draws_from_the_nominal_definition(tmp_path):
    """cohort --case keeps the paper's nominal patient: without --spec its members come from
    the nominal definition, not the fitted default."""
    import popsim
    request = popsim.CohortRun(n=3, grade=None, case=4, valve="M1", seed=2).request()
    assert request.spec.name == load_spec(NOMINAL_SPEC).name
    graded = popsim.CohortRun(n=3, grade="severe", valve="M1", seed=2).request()
    assert graded.spec.name == load_spec().name
    frame = popsim.cohort(n=3, case=4, valve="M1", seed=2, max_beats=4)
    assert "nominal" in frame.attrs["popsim"]["cohort_definition"]


def test_a_correlation_matrix_singular_to_rounding_is_refused():
    """r(a,c) = r(a,b) r(b,c) + sqrt(1 - r(a,b)^2) sqrt(1 - r(b,c)^2) makes c a linear function
    of a and b: eigenvalues of about 1e-16, which Cholesky still factors, and a posterior's
    chain that cannot move."""
    text = load_spec(NOMINAL_SPEC).text + "".join(
        f'\n[[correlations]]\nbetween = ["{a}", "{b}"]\nr = {r}\n'
        for a, b, r in (("lv_es", "c_sat", 0.6), ("c_sat", "r_sar", 0.8),
                        ("lv_es", "r_sar", 0.96)))
    with pytest.raises(InputError, match=r"smallest eigenvalue at least 1e-06 \(it is "
                                         r"-?\d.*e-1\d: one parameter is, or nearly is, a "
                                         r"linear function of others\)"):
        parse_spec(text)


def test_a_copula_from_weights_without_spread_says_so():
    """Targets the wide cohort cannot meet put all weight on members at a marginal's edge:
    their normal scores were infinite, and the fitted definition said "correlations[0].r must
    be a number in (-1, 1) (got -inf)", an entry the user never wrote."""
    from popsim.calibration.definition import SCORE_CLIP, fit_copula, normal_scores
    from popsim.errors import RunFailed

    wide = load_spec(DEFAULT_SPEC.with_name("wide_adult_aortic_stenosis.toml"))
    dist = next(d for d in wide.parameters if d.name == "lv_es")
    male = np.array([True, False, True])
    edge = np.array([dist.low[0], dist.high[1], dist.high[0] * 2])
    scores = normal_scores(dist, male, edge)
    edge_score = -normal_quantile(np.array([SCORE_CLIP]))[0]  # 7.03; 1 - SCORE_CLIP rounds
    assert np.isfinite(scores).all() and np.abs(scores).max() < edge_score * (1 + 1e-6)
    one_member = np.array([1.0, 0.0, 0.0])
    with pytest.raises(RunFailed, match=r"cannot be met from this wide cohort: its weights "
                                        r"leave no spread in lv_es, c_sat"):
        fit_copula(np.column_stack([scores, scores]), one_member, ["lv_es", "c_sat"])
