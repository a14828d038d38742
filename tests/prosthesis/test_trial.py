"""popsim implant: each member sized, its effective area drawn (seeded), its own heart run
with the prosthesis; rows paired with the cohort; not-sized members kept; interrupt, resume,
locks and bad input as for a cohort."""

import numpy as np
import pandas as pd
import pytest

import popsim
from popsim.errors import InputError
from popsim.io.guard import OutputLock
from popsim.prosthesis import trial as trial_module
from popsim.prosthesis.sizing import ppm_grade
from popsim.prosthesis.request import load_trial_request
from popsim.prosthesis.trial import prepare_trial, run_trial
from popsim.virtual_cohort.saved_member import simulate_member_row

from tests.helpers import run_cli
from tests.prosthesis.test_catalogue import FAMILY

N = 24


@pytest.fixture(scope="module")
def cohort_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("implant") / "pre.parquet"
    popsim.cohort(n=N, grade="severe", spec="valve_replacement_candidates", seed=5, out=path)
    return path


@pytest.fixture(scope="module")
def trial(cohort_file):
    out = cohort_file.with_name("trial.parquet")
    run_trial(load_trial_request(cohort_file, ["sapien3", "evolut_pro"], seed=3,
                                 chunk_size=10), out)
    return out


def test_one_row_per_member_and_prosthesis_paired_with_the_cohort(cohort_file, trial):
    pre, rows = popsim.read(cohort_file), popsim.read(trial)
    assert len(rows) == 2 * N
    assert list(rows["prosthesis"].cat.categories) == ["sapien3", "evolut_pro"]
    for name, family in rows.groupby("prosthesis", observed=True):
        np.testing.assert_array_equal(family["member_id"], pre["member_id"])
        np.testing.assert_array_equal(family["pre_doppler_mean_gradient_mmhg"],
                                      pre["doppler_mean_gradient_mmhg"])
        np.testing.assert_array_equal(family["d_base_ao"], pre["d_base_ao"])
    ok = rows[rows["status"].astype(str) == "ok"]
    assert len(ok) >= N  # nearly every member is sized and runs
    # the valve opens to the drawn effective area, on the member's own annulus
    np.testing.assert_allclose(ok["area_cm2"], ok["eoa_cm2"], rtol=1e-9)
    np.testing.assert_allclose(ok["eoa_index_cm2_m2"], ok["eoa_cm2"] / ok["bsa_m2"])
    np.testing.assert_array_equal(ok["ppm"].astype(str),
                                  ppm_grade(ok["eoa_index_cm2_m2"], ok["bmi_kg_m2"]))
    np.testing.assert_allclose(ok["change_doppler_mean_gradient_mmhg"],
                               ok["doppler_mean_gradient_mmhg"]
                               - ok["pre_doppler_mean_gradient_mmhg"])
    # a replaced severe valve leaves a far lower gradient and unloads the ventricle
    assert (ok["change_doppler_mean_gradient_mmhg"] < 0).mean() > 0.9
    assert ok["change_lv_systolic_pressure_mmhg"].median() < -5


def test_the_same_seed_gives_the_same_rows_and_another_seed_other_areas(cohort_file, trial,
                                                                         tmp_path):
    again = tmp_path / "again.parquet"
    run_trial(load_trial_request(cohort_file, ["sapien3", "evolut_pro"], seed=3,
                                 chunk_size=7), again)
    first, second = popsim.read(trial), popsim.read(again)
    pd.testing.assert_frame_equal(first, second)
    other = popsim.implant(cohort_file, ["sapien3"], seed=4)
    same_family = first[first["prosthesis"] == "sapien3"].reset_index(drop=True)
    assert not np.allclose(other["eoa_cm2"], same_family["eoa_cm2"], equal_nan=True)
    # a family's rows do not depend on which others the trial has
    alone = popsim.implant(cohort_file, "sapien3", seed=3)
    np.testing.assert_array_equal(alone["doppler_mean_gradient_mmhg"],
                                  same_family["doppler_mean_gradient_mmhg"])


def test_a_trial_row_re_simulates_exactly(trial):
    rows = popsim.read(trial)
    for row in (0, len(rows) - 1):
        result = simulate_member_row(f"{trial}:{row}")
        assert result.summary["doppler_mean_gradient_mmhg"] == \
            rows["doppler_mean_gradient_mmhg"][row]
        assert result.summary["stroke_volume_ml"] == rows["stroke_volume_ml"][row]


def test_members_no_size_fits_are_rows_of_status_not_sized(cohort_file, tmp_path):
    narrow = tmp_path / "narrow.toml"  # a family for annuli of 20-24 mm only
    narrow.write_text(FAMILY)
    rows = popsim.implant(cohort_file, narrow)
    assert len(rows) == N
    d = rows["d_base_ao"].to_numpy()
    outside = (d < 20.0) | (d > 24.0)
    assert outside.any() and (~outside).any()
    status = rows["status"].astype(str).to_numpy()
    assert (status[outside] == "not_sized").all()
    assert (status[~outside] != "not_sized").all()
    assert rows["status_detail"][outside].str.contains("annulus diameter").all()
    assert rows.loc[outside, "doppler_mean_gradient_mmhg"].isna().all()
    assert rows.loc[outside, "size_mm"].isna().all()


def test_a_drawn_area_past_the_annulus_is_a_row_not_run_and_not_re_simulated(cohort_file,
                                                                           tmp_path):
    wide = tmp_path / "wide.toml"  # 3.6 cm2 in annuli of 20-24 mm (3.1-4.5 cm2)
    wide.write_text(FAMILY.replace("eoa_mean = 1.5", "eoa_mean = 3.6").replace(
        "eoa_mean = 1.8", "eoa_mean = 3.6"))
    out = tmp_path / "t.parquet"
    run_trial(load_trial_request(cohort_file, [], catalogues=[wide]), out)
    rows = popsim.read(out)
    status = rows["status"].astype(str)
    past = status == "not_run"
    assert past.any()
    assert rows.loc[past, "status_detail"].str.contains("cannot open past its base").all()
    assert rows.loc[past, "eoa_cm2"].notna().all() and rows.loc[past, "size_mm"].notna().all()
    assert rows.loc[past, "doppler_mean_gradient_mmhg"].isna().all()
    for state in ("not_run", "not_sized"):
        row = int(np.flatnonzero(status == state)[0])
        with pytest.raises(InputError, match=f"a row that ran .*{state}"):
            simulate_member_row(f"{out}:{row}")
    code, _, err = run_cli(["implant", cohort_file, "--catalogue", "nothing.toml"], tmp_path)
    assert code == 2 and "--catalogue" in err


def test_the_trial_columns_carry_their_categories_and_units(trial):
    rows = popsim.read(trial)
    for name in ("prosthesis", "prosthesis_kind", "ppm", "ppm_predicted", "pre_status",
                 "status"):
        assert isinstance(rows[name].dtype, pd.CategoricalDtype), name
    assert "not_sized" in rows["status"].cat.categories
    assert rows.attrs["units"]["eoa_index_cm2_m2"] == "cm2/m2"
    assert rows.attrs["units"]["change_lv_systolic_pressure_mmhg"] == "mmHg"
    meta = rows.attrs["popsim"]
    assert meta["trial_seed"] == "3" and meta["seed"] == "5"  # the trial's, the cohort's


def test_an_interrupted_trial_resumes_to_the_same_rows(cohort_file, trial, tmp_path,
                                                       monkeypatch):
    out = tmp_path / "cut.parquet"
    request = load_trial_request(cohort_file, ["sapien3", "evolut_pro"], seed=3, chunk_size=10)
    real = trial_module.chunk_result
    calls = []

    def cut(*args):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(trial_module, "chunk_result", cut)
    with pytest.raises(KeyboardInterrupt):
        run_trial(request, out)
    monkeypatch.setattr(trial_module, "chunk_result", real)
    assert not out.exists() and len(list(out.with_name(out.name + ".parts").glob("chunk-*"))) == 2
    with pytest.raises(InputError, match="resume"):
        prepare_trial(request, out, resume=False)
    other = load_trial_request(cohort_file, ["sapien3", "evolut_pro"], seed=9, chunk_size=10)
    with pytest.raises(InputError, match="same request"):
        prepare_trial(other, out, resume=True)
    run_trial(request, out, resume=True)
    pd.testing.assert_frame_equal(popsim.read(out), popsim.read(trial))


def test_a_locked_output_is_refused_before_any_work(cohort_file, tmp_path):
    out = tmp_path / "locked.parquet"
    request = load_trial_request(cohort_file, ["sapien3"])
    with OutputLock(out, "another popsim"):
        with pytest.raises(InputError, match="out"):
            prepare_trial(request, out, resume=False)


@pytest.mark.parametrize("args, field", [
    (["--prosthesis", "sapien4"], "prosthesis"),
    ([], "prosthesis"),
    (["--prosthesis", "sapien3", "--prosthesis", "sapien3"], "prosthesis"),
    (["--prosthesis", "sapien3", "--seed", "-1"], "seed"),
    (["--prosthesis", "sapien3", "--chunk-size", "0"], "chunk-size"),
    (["--catalogue", "broken.toml"], "sizes"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(cohort_file, tmp_path, args, field):
    (tmp_path / "broken.toml").write_text(FAMILY.replace("eoa_mean = 1.5\n", ""))
    code, out, err = run_cli(["implant", cohort_file, *args, "--out", "t.parquet"], tmp_path)
    assert code == 2, err
    assert field in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t.parquet").exists()
    assert not (tmp_path / "t.parquet.parts").exists()


def test_a_table_without_the_columns_a_trial_needs_is_refused(cohort_file, tmp_path):
    frame = popsim.read(cohort_file).drop(columns=["bmi_kg_m2"])
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pa.Table.from_pandas(frame, preserve_index=False)
    original = pq.read_schema(cohort_file).metadata
    pq.write_table(table.replace_schema_metadata(original), tmp_path / "thin.parquet")
    code, _, err = run_cli(["implant", "thin.parquet", "--prosthesis", "sapien3"], tmp_path)
    assert code == 2 and "bmi_kg_m2" in err
    code, _, err = run_cli(["implant", trial_path := "nothing.parquet", "--prosthesis",
                            "sapien3"], tmp_path)
    assert code == 2 and trial_path in err


def test_analyze_reports_each_prosthesis_and_size(trial, tmp_path):
    code, out, err = run_cli(["analyze", trial, "--out", tmp_path / "s.csv"], tmp_path)
    assert code == 0, err
    summary = pd.read_csv(tmp_path / "s.csv")
    code, _, err = run_cli(["analyze", trial, "--by", "sex", "--out", tmp_path / "x.csv"],
                           tmp_path)
    assert code == 2 and "--by" in err and not (tmp_path / "x.csv").exists()
    assert set(summary["prosthesis"]) == {"sapien3", "evolut_pro"}
    every = summary[summary["size"] == "all"]
    assert (every["n"] == N).all()
    shares = every[["ppm_none", "ppm_moderate", "ppm_severe"]].sum(axis=1)
    np.testing.assert_allclose(shares, 1.0)
    rows = popsim.read(trial)
    ok = rows[(rows["status"].astype(str) == "ok") & (rows["prosthesis"] == "sapien3")]
    assert every.set_index("prosthesis").loc["sapien3", "mean_gradient_median"] == \
        pytest.approx(ok["doppler_mean_gradient_mmhg"].median())


@pytest.mark.parametrize("kind, extra", [("trial", []), ("trial", ["--by", "bsa_m2"]),
                                         ("before-after", [])])
def test_the_trial_figures_draw_each_prosthesis(trial, tmp_path, kind, extra):
    code, out, err = run_cli(["plot", kind, trial, *extra, "--out", "f.png"], tmp_path)
    assert code == 0, err
    assert (tmp_path / "f.png").stat().st_size > 10_000
    from popsim.plots.trial import before_after, residual_gradient
    figure = (residual_gradient if kind == "trial" else before_after)(popsim.read(trial))
    titles = [ax.get_title() for ax in figure.axes if ax.get_title()]
    assert [t.split(":")[0] for t in titles] == ["sapien3", "evolut_pro"]


def test_a_trial_figure_of_a_cohort_table_is_refused(cohort_file, trial, tmp_path):
    code, _, err = run_cli(["plot", "trial", cohort_file, "--out", "f.png"], tmp_path)
    assert code == 2 and "trial table" in err and not (tmp_path / "f.png").exists()
    code, _, err = run_cli(["plot", "trial", trial, "--by", "grade", "--out", "f.png"],
                           tmp_path)
    assert code == 2 and "by must be" in err


def test_the_output_is_never_the_cohort_it_reads(cohort_file, tmp_path):
    import shutil
    shutil.copy(cohort_file, tmp_path / "pre.parquet")
    before = (tmp_path / "pre.parquet").read_bytes()
    code, _, err = run_cli(["implant", "pre.parquet", "--prosthesis", "sapien3", "--out",
                            "./pre.parquet"], tmp_path)
    assert code == 2 and "input" in err
    assert (tmp_path / "pre.parquet").read_bytes() == before


TRIAL_RUN = """
import sys
import popsim
from popsim.cli import main
popsim.simulate(case=2, beats=2)  # the kernels compiled or loaded before the clock starts
print("ready", flush=True)
main(sys.argv[1:])
"""


@pytest.mark.slow
def test_ctrl_c_keeps_the_finished_chunks_and_resume_completes_the_trial(tmp_path):
    import signal
    import subprocess
    import sys
    import time
    popsim.cohort(n=160, grade="severe", seed=2, out=tmp_path / "pre.parquet")
    args = ["implant", "pre.parquet", "--prosthesis", "sapien3", "--prosthesis",
            "perimount_magna", "--chunk-size", "16", "--threads", "1", "--out", "t.parquet"]
    proc = subprocess.Popen([sys.executable, "-c", TRIAL_RUN, *args], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    parts = tmp_path / "t.parquet.parts"
    deadline = time.monotonic() + 120
    while len(list(parts.glob("chunk-*"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err and not (tmp_path / "t.parquet").exists()
    assert not (tmp_path / "t.parquet.lock").exists()
    saved = len(list(parts.glob("chunk-*")))
    assert 2 <= saved < 20
    code, _, err = run_cli([*args, "--resume", "--quiet"], tmp_path)
    assert code == 0, err
    code, _, err = run_cli([*args[:-1], "fresh.parquet", "--quiet"], tmp_path)
    assert code == 0, err
    pd.testing.assert_frame_equal(popsim.read(tmp_path / "t.parquet"),
                                  popsim.read(tmp_path / "fresh.parquet"))
