"""Echo measures, sweeps, population statistics, Sobol indices and plots."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_popsim
from SALib.test_functions import Ishigami

from popsim.analysis.summaries import describe
from popsim.virtual_cohort.request import CohortRequest
from popsim.patient.echo import GORLIN_CONSTANT, grade_of
from popsim.virtual_cohort.run import run_to_parquet
from popsim.analysis.sobol import sobol_indices



popsim = run_popsim


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "sweep.parquet"
    request = CohortRequest(n=10, grade=None, areas=(0.5, 0.8, 1.2, 1.6, 2.0), seed=1)
    run_to_parquet(request, out)
    return out


def test_sweep_uses_the_same_patients_and_gradient_falls_with_area(sweep_file):
    frame = pd.read_parquet(sweep_file)
    assert sorted(frame.area_cm2.round(6).unique()) == [0.5, 0.8, 1.2, 1.6, 2.0]
    by_area = frame.groupby(frame.area_cm2.round(6))
    for column in ("d_base_ao", "lv_es", "heart_period", "sex"):
        first = by_area.get_group(0.5)[column].to_numpy()
        for _, group in by_area:
            assert (group[column].to_numpy() == first).all(), column
    medians = by_area.ao_mean_gradient_mmhg.median().to_numpy()
    assert np.all(np.diff(medians) < 0), medians
    np.testing.assert_allclose(frame.ao_open_area_cm2, frame.area_cm2, rtol=1e-9)


def test_gorlin_area_recomputed_from_a_row(sweep_file):
    row = pd.read_parquet(sweep_file).iloc[7]
    mean_flow = row.stroke_volume_ml / row.ao_forward_time_s
    assert row.mean_systolic_flow_ml_s == pytest.approx(mean_flow, rel=1e-12)
    gorlin = mean_flow / (GORLIN_CONSTANT * math.sqrt(row.ao_mean_gradient_mmhg))
    assert row.gorlin_area_cm2 == pytest.approx(gorlin, rel=1e-12)
    sinus = math.pi * (0.1 * row.d_sinus_ao) ** 2 / 4
    eoa = row.ao_open_area_cm2
    assert row.energy_loss_coefficient_cm2 == pytest.approx(eoa * sinus / (sinus - eoa))
    assert row.doppler_peak_gradient_mmhg == pytest.approx(4 * row.ao_peak_velocity_m_s**2)


def test_guideline_grades_at_their_thresholds():
    assert list(grade_of([1.6, 1.5, 1.2, 1.0, 0.99], "area")) == \
        ["mild", "moderate", "moderate", "moderate", "severe"]
    assert list(grade_of([19.9, 20.0, 39.9, 40.0], "mean_gradient")) == \
        ["mild", "moderate", "moderate", "severe"]
    assert list(grade_of([2.9, 3.0, 4.0, np.nan], "peak_velocity")) == \
        ["mild", "moderate", "severe", ""]


def test_describe_gives_hand_computed_quantiles():
    values = np.arange(1.0, 21.0)  # 1..20
    frame = pd.DataFrame({
        "grade": ["severe"] * 20 + ["mild"] * 4,
        "status": ["ok"] * 19 + ["failed"] + ["ok"] * 4,
        "ao_mean_gradient_mmhg": np.concatenate([values, [1, 2, 3, 4]]),
        "grades_disagree": [True] * 5 + [False] * 15 + [False, False, True, True],
    })
    summary = describe(frame, quantities=("ao_mean_gradient_mmhg",))
    severe = summary[(summary.group == "severe") & (summary.quantity == "ao_mean_gradient_mmhg")]
    # the failed member (20) is left out: 1..19, linear interpolation between order statistics
    assert severe.n.item() == 19 and severe["median"].item() == 10.0
    assert severe.q25.item() == 5.5 and severe.q75.item() == 14.5
    assert severe.p05.item() == pytest.approx(1.9) and severe.p95.item() == pytest.approx(18.1)
    mild = summary[(summary.group == "mild") & (summary.quantity == "ao_mean_gradient_mmhg")]
    assert mild["median"].item() == 2.5
    share = summary[(summary.group == "severe") & (summary.quantity == "grades_disagree")]
    assert share["median"].item() == pytest.approx(5 / 19)


def test_describe_gives_the_share_of_each_flow_gradient_class():
    frame = pd.DataFrame({
        "grade": ["severe"] * 6 + ["mild"] * 2,
        "status": ["ok"] * 5 + ["failed"] + ["ok"] * 2,
        "ao_mean_gradient_mmhg": np.arange(8.0),
        "flow_gradient_class": ["high-gradient", "high-gradient", "high-gradient",
                                "paradoxical low-flow low-gradient", "", "high-gradient", "",
                                ""],
    })
    summary = describe(frame, quantities=("ao_mean_gradient_mmhg",)).set_index(
        ["group", "quantity"])
    high = summary.loc[("severe", "class: high-gradient")]
    # among the 4 ok members with a class (the failed one and the unclassified one left out)
    assert high.n == 4 and high["median"] == pytest.approx(0.75)
    assert summary.loc[("severe", "class: paradoxical low-flow low-gradient"), "median"] == 0.25
    assert not any(q.startswith("class:") for g, q in summary.index if g == "mild")


def test_sobol_pipeline_recovers_the_ishigami_indices():
    problem = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[-math.pi, math.pi]] * 3}
    indices = sobol_indices(problem, lambda x: {"y": Ishigami.evaluate(x)}, 2048, seed=3)
    exact_s1 = {"x1": 0.3139, "x2": 0.4424, "x3": 0.0}
    exact_st = {"x1": 0.5576, "x2": 0.4424, "x3": 0.2437}
    for _, row in indices.iterrows():
        assert row.S1 == pytest.approx(exact_s1[row.parameter], abs=0.04), row.parameter
        assert row.ST == pytest.approx(exact_st[row.parameter], abs=0.04), row.parameter
        assert row.S1_conf > 0 and row.ST_conf > 0


def test_sobol_indices_are_the_same_twice_at_the_default_seed():
    """Seed 0, the default, gives the same table twice, confidence intervals included (SALib
    leaves its bootstrap unseeded for a seed of 0)."""
    problem = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[-math.pi, math.pi]] * 3}
    first, second = (sobol_indices(problem, lambda x: {"y": Ishigami.evaluate(x)}, 256, seed=0)
                     for _ in range(2))
    pd.testing.assert_frame_equal(first, second)


def test_sensitivity_command_runs_the_cohort_kernel(tmp_path):
    out = tmp_path / "sobol.parquet"
    run = popsim("sensitivity", "--area", "0.8", "--samples", "4", "--parameters",
                 "lv_es,heart_period", "--valve", "M2", "--out", str(out))
    assert run.returncode == 0, run.stderr
    indices = pd.read_parquet(out)
    assert set(indices.parameter) == {"lv_es", "heart_period"}
    assert set(indices.output) == {"ao_mean_gradient_mmhg", "ao_peak_velocity_m_s"}


def test_analyze_command_prints_and_writes(sweep_file, tmp_path):
    out = tmp_path / "summary.parquet"
    run = popsim("analyze", str(sweep_file), "--out", str(out))
    assert run.returncode == 0, run.stderr
    assert "ao_mean_gradient_mmhg" in run.stdout and "grades disagree" in run.stdout
    assert "doppler_mean_gradient_mmhg" in run.stdout and "stroke_volume_index" in run.stdout
    summary = pd.read_parquet(out)
    assert set(summary.group_by) == {"area_cm2"} and summary.group.nunique() == 5


def _svg_text(path):
    return Path(path).read_text()


@pytest.mark.parametrize("kind, needs_results, labels", [
    ("gradient-area", True, ["catheter mean gradient [mmHg]", "Doppler peak jet velocity",
                             "aortic valve area"]),
    ("distributions", True, ["stroke volume [mL]", "cardiac output [L/min]"]),
    ("waveforms", False, ["LV volume [mL]", "LV pressure [mmHg]", "area ratio"]),
])
def test_plot_commands_write_images_with_their_axes(sweep_file, tmp_path, kind, needs_results,
                                                    labels):
    out = tmp_path / f"{kind}.svg"
    args = ["plot", kind] + ([str(sweep_file)] if needs_results else ["--case", "3"])
    env_rc = tmp_path / "matplotlibrc"
    env_rc.write_text("svg.fonttype: none\n")
    run = subprocess.run([sys.executable, "-m", "popsim", *args, "--out",
                          str(out)], capture_output=True, text=True, timeout=900,
                         env=dict(os.environ, MATPLOTLIBRC=str(env_rc)))
    assert run.returncode == 0, run.stderr
    text = _svg_text(out)
    for label in labels:
        assert label in text, label
    png = tmp_path / f"{kind}.png"
    run = popsim(*args, "--out", str(png))
    assert run.returncode == 0 and png.stat().st_size > 10_000


def test_gradient_area_coloured_by_flow_gradient_class(sweep_file, tmp_path):
    out = tmp_path / "classes.svg"
    env_rc = tmp_path / "matplotlibrc"
    env_rc.write_text("svg.fonttype: none\n")
    run = subprocess.run([sys.executable, "-m", "popsim", "plot", "gradient-area",
                          str(sweep_file), "--color-by", "flow_gradient_class", "--out", str(out)],
                         capture_output=True, text=True, timeout=900,
                         env=dict(os.environ, MATPLOTLIBRC=str(env_rc)))
    assert run.returncode == 0, run.stderr
    classes = set(pd.read_parquet(sweep_file).flow_gradient_class) - {""}
    assert classes and all(name in _svg_text(out) for name in classes)
    refused = popsim("plot", "gradient-area", str(sweep_file), "--color-by", "nothing",
                     "--out", str(tmp_path / "x.png"))
    assert refused.returncode == 2 and "--color-by" in refused.stderr
    assert not (tmp_path / "x.png").exists()


def test_sobol_plot(tmp_path):
    indices = pd.DataFrame({"output": ["y"] * 2, "parameter": ["a", "b"], "S1": [0.6, 0.1],
                            "S1_conf": [0.05, 0.05], "ST": [0.7, 0.2], "ST_conf": [0.05, 0.04]})
    path = tmp_path / "sobol.parquet"
    indices.to_parquet(path)
    run = popsim("plot", "sobol", str(path), "--out", str(tmp_path / "s.png"))
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "s.png").stat().st_size > 5_000


@pytest.mark.parametrize("make, args, field", [
    ("empty", ["analyze"], "RESULTS"),
    ("missing_column", ["analyze"], "RESULTS"),
    ("garbage", ["analyze"], "RESULTS"),
    ("missing_column", ["plot", "gradient-area"], "RESULTS"),
    (None, ["plot", "nonsense"], "KIND"),
    (None, ["sweep", "--areas", "a:b"], "--areas"),
    (None, ["sweep", "--areas", "0.5,9"], "--areas"),
    (None, ["sensitivity", "--grade", "awful"], "--grade"),
])
def test_bad_input_is_one_line(tmp_path, make, args, field):
    path = tmp_path / "r.parquet"
    if make == "empty":
        pd.DataFrame({"status": pd.Series([], dtype=str)}).to_parquet(path)
    elif make == "missing_column":
        pd.DataFrame({"grade": ["severe"]}).to_parquet(path)
    elif make == "garbage":
        path.write_text("not parquet")
    run = popsim(*args, *([str(path)] if make else []), cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], run.stderr
