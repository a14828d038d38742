"""Reliability: a refused request leaves nothing behind, one writer per output, a damaged
partial run is named, impossible states fail their member, and no input gives a traceback."""

import json
import os
import signal
import socket
import stat
import subprocess
import sys
import time
import warnings

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from helpers import run_cli

from popsim.cohorts.spec import parse_spec
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.sampling import sample_members
from popsim.virtual_cohort.starts import build_members
from popsim.errors import InputError, PopsimWarning
from popsim.io.guard import OutputLock, check_unlocked, lock_path
from popsim.io.chunks import parts_directory
from popsim.virtual_cohort.run import run_to_parquet


def refused(tmp_path, *args):
    """Run ``popsim ARGS`` in tmp_path; assert one error line, exit 2 and no file created."""
    before = sorted(os.listdir(tmp_path))
    code, out, err = run_cli(args, cwd=tmp_path)
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert len(lines) == 1 and lines[0].startswith("popsim: error: "), err
    assert sorted(os.listdir(tmp_path)) == before, "a refused run left files behind"
    return lines[0]


@pytest.mark.parametrize("args, names", [
    (["cohort", "--n", "20", "--set", "theta_max_ao=20"], "theta_max_ao"),
    (["cohort", "--n", "20", "--valve", "M1", "--set", "ar_max_ao=0.05"], "ar_max_ao"),
    (["simulate", "--case", "3", "--set", "theta_max_ao=80"], "theta_max_ao"),  # 27, row 15
    (["simulate", "--valve", "M1", "--set", "ar_max_ao=0.5"], "ar_max_ao"),
    (["cohort", "--n", "20", "--set", "d_base_ao=10"], "d_base_ao"),
    (["sweep", "--areas", "4.5", "--n", "5"], "--areas"),
    (["cohort", "--n", "1000000000000"], "--n"),
    (["cohort", "--max-beats", "99999999999999999999"], "--max-beats"),
    (["cohort", "--rtol", "1e300"], "--rtol"),
    (["sweep", "--areas", "0.4:2:100000000000"], "--areas"),
    (["simulate", "--beats", "99999999999999"], "--beats"),
    (["simulate", "--area", "1e-300"], "--area"),
    (["sensitivity", "--area", "0"], "--area"),
    (["plot", "gradient-area"], "RESULTS"),
    (["plot", "nothing"], "KIND"),
])
def test_a_refused_request_names_its_field_and_writes_nothing(tmp_path, args, names):
    if args[0] in ("cohort", "sweep"):
        args = [*args, "--out", "x.parquet"]
    assert names in refused(tmp_path, *args)


@pytest.mark.parametrize("args", [
    ["cohort", "--n", "5", "--device", "cuda", "--out", "x.parquet"],
    ["sweep", "--areas", "0.8", "--n", "5", "--device", "cuda", "--out", "x.parquet"],
    ["sensitivity", "--grade", "severe", "--samples", "4", "--device", "cuda"],
])
def test_cuda_without_a_gpu_is_one_line_before_any_work(tmp_path, args):
    from popsim.devices import cuda_unavailable
    if cuda_unavailable() is None:
        pytest.skip("a GPU is here")
    line = refused(tmp_path, *args)
    assert "--device must be cpu here" in line, line


def test_cuda_with_dask_is_refused(tmp_path):
    line = refused(tmp_path, "cohort", "--n", "5", "--device", "cuda", "--scheduler", "dask",
                   "--out", "x.parquet")
    assert "--device must be cpu with the dask scheduler" in line


@pytest.mark.parametrize("entry, field", [
    ("[parameters.theta_max_ao]\ndistribution = 'uniform'\nlow = 40\nhigh = 50", "theta_max_ao"),
    ("[parameters.lv_es]\ndistribution = 'normal'\nmean = 2.5\nsd = inf", "lv_es.sd"),
    ("[parameters.lv_es]\ndistribution = 'normal'\nmean = 2.5\nsd = 1e-9\nlow = 2.5\n"
     "high = 2.5", "lv_es"),
    ("[parameters.d_sinus_ao]\ndistribution = 'uniform'\nlow = 0.5\nhigh = 0.5\n"
     "relative_to = 'd_base_ao'", "d_sinus_ao"),
    ("[parameters.t1_fraction]\ndistribution = 'uniform'\nlow = 0.5\nhigh = 0.6\n"
     "[parameters.t2_fraction]\ndistribution = 'uniform'\nlow = 0.3\nhigh = 0.4", "t1_fraction"),
    ("[parameters.theta_min_ao]\ndistribution = 'uniform'\nlow = 60\nhigh = 89", "theta_min_ao"),
    ("cohort = 5", "[cohort]"),
    ("parameters = 5", "[parameters]"),
    ("", "--spec"),
])
def test_a_bad_definition_is_refused_before_anything_is_written(tmp_path, entry, field):
    (tmp_path / "spec.toml").write_text(entry)
    line = refused(tmp_path, "cohort", "--n", "20", "--spec", "spec.toml", "--out", "x.parquet")
    assert field in line


def test_a_binary_definition_is_one_line(tmp_path):
    (tmp_path / "spec.toml").write_bytes(bytes(range(256)))
    assert "--spec" in refused(tmp_path, "cohort", "--spec", "spec.toml", "--out", "x.parquet")


def test_unusable_output_paths_are_refused_before_the_work(tmp_path):
    (tmp_path / "d.parquet").mkdir()
    assert "directory" in refused(tmp_path, "cohort", "--n", "2", "--out", "d.parquet")
    (tmp_path / "notes.parquet").write_text("my notes")
    assert "not Parquet" in refused(tmp_path, "cohort", "--n", "2", "--out", "notes.parquet")
    (tmp_path / "file").write_text("")
    assert "--json" in refused(tmp_path, "bench", "--quick", "--json", "file/b.json")
    assert "--out" in refused(tmp_path, "analyze", "x.parquet", "--out", "file/s.parquet")
    assert "--out" in refused(tmp_path, "sensitivity", "--grade", "severe", "--out", "s.txt")
    assert "--out" in refused(tmp_path, "plot", "waveforms", "--out", "file/w.png")
    assert "--waveform" in refused(tmp_path, "simulate", "--waveform", "file/w.parquet")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write a read-only directory")
def test_a_read_only_directory_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        assert "not writable" in refused(tmp_path, "bench", "--quick", "--json", "ro/b.json")
    finally:
        folder.chmod(stat.S_IRWXU)


def test_a_nominal_patient_that_fails_leaves_its_members_to_fail_on_their_own(tmp_path):
    out = tmp_path / "x.parquet"
    code, _, err = run_cli(["cohort", "--n", "6", "--grade", "none", "--set", "lv_es=1000",
                            "--max-beats", "3", "--quiet", "--out", str(out)], cwd=tmp_path)
    assert code == 0, err
    assert "popsim: warning: the nominal patient of none did not run" in err
    rows = pd.read_parquet(out)
    assert len(rows) == 6 and (rows.status != "ok").all()
    assert (rows.status_detail != "").all()
    assert sorted(os.listdir(tmp_path)) == ["x.parquet"]


@pytest.mark.parametrize("name, value", [("p_start", -1e4), ("lv_p0", -500.0)])
def test_impossible_states_fail_their_member_with_the_reason(name, value):
    from popsim.solver import run_cohort
    from popsim.model.parameters import PARAMETER_INDEX, default_vector
    from popsim.solver import SolverSettings, status_detail
    from popsim.model.valve_models import valve_model_code
    vector = default_vector()
    vector[PARAMETER_INDEX[name]] = value
    out = run_cohort(vector[:, None], valve_model_code("M3"), SolverSettings(), 3, 3, 0.0)
    assert status_detail(out["status"][0]).startswith("negative chamber volume")
    assert np.isnan(out["summaries"][0]).all()


def test_member_rows_are_checked_as_a_cohort_checks_its_members(tmp_path):
    out = tmp_path / "c.parquet"
    run_to_parquet(CohortRequest(n=2, grade="severe", start="paper", max_beats=2), out)
    table = pq.read_table(out)
    frame = table.to_pandas()
    frame.loc[0, "lv_es"] = -1.0
    frame["valve_model"] = frame["valve_model"].astype(str)  # a category popsim does not have
    frame.loc[1, "valve_model"] = "M9"
    bad = tmp_path / "bad.parquet"
    pq.write_table(pq.read_table(out).from_pandas(frame).replace_schema_metadata(
        table.schema.metadata), bad)
    assert "lv_es" in refused(tmp_path, "simulate", "--member", "bad.parquet:0")
    assert "M9" in refused(tmp_path, "simulate", "--member", "bad.parquet:1")
    pq.write_table(table.drop(["lv_ed"]), tmp_path / "short.parquet")
    assert "lv_ed" in refused(tmp_path, "simulate", "--member", "short.parquet:0")


def test_simulate_json_is_json_for_a_failed_member(tmp_path):
    code, out, err = run_cli(["simulate", "--set", "p_start=-10000", "--json"], cwd=tmp_path)
    assert code == 0, err
    record = json.loads(out)  # no Infinity or NaN: json's strict parser would refuse them
    assert record["status"] == "failed" and record["beat_to_beat_change"] is None
    code, out, err = run_cli(["simulate", "--set", "p_start=-10000", "--beats", "10"],
                             cwd=tmp_path)
    assert "beat 0 of 10" in out


def test_a_second_writer_is_refused_and_a_stale_lock_taken_over(tmp_path):
    out = tmp_path / "same.parquet"
    with OutputLock(out):
        with pytest.raises(InputError, match=f"pid {os.getpid()}"):
            check_unlocked(out)
        line = refused(tmp_path, "cohort", "--n", "2", "--out", "same.parquet")
        assert "being written by popsim" in line and "same.parquet.lock" in line
    assert not lock_path(out).exists()
    # a lock left by a process that is gone: named, and taken over
    lock_path(out).write_text(json.dumps({"pid": 2**22 + 12345, "host": socket.gethostname(),
                                          "started": "then"}))
    with pytest.warns(PopsimWarning, match="stale lock"):
        run_to_parquet(CohortRequest(n=2, grade="severe", start="paper", max_beats=2), out)
    assert out.exists() and not lock_path(out).exists()


def interrupted_run(tmp_path, chunks_kept):
    """A finished run of 3 chunks turned back into an interrupted one with ``chunks_kept``."""
    request = CohortRequest(n=6, grade="severe", start="paper", max_beats=2, chunk_size=2)
    out = tmp_path / "r.parquet"
    run_to_parquet(request, out)
    whole = pd.read_parquet(out)
    parts = parts_directory(out)
    parts.mkdir()
    from popsim.io.chunks import ChunkStore
    ChunkStore(out, request.fingerprint(), resume=True)  # writes the manifest
    for index in range(chunks_kept):
        lo, hi = 2 * index, 2 * index + 2
        pq.write_table(pq.read_table(out).slice(lo, hi - lo), parts / f"chunk-{index:06d}.parquet")
    out.unlink()
    return request, out, whole


def test_resume_without_its_manifest_is_refused(tmp_path):
    request, out, _ = interrupted_run(tmp_path, 2)
    (parts_directory(out) / "manifest.json").unlink()
    line = refused(tmp_path, "cohort", "--n", "6", "--start", "paper", "--max-beats", "2",
                   "--chunk-size", "2", "--out", "r.parquet", "--resume")
    assert "no manifest.json" in line
    (parts_directory(out) / "manifest.json").write_text("{not json")
    assert "damaged" in refused(tmp_path, "cohort", "--n", "6", "--start", "paper",
                                "--max-beats", "2", "--chunk-size", "2", "--out", "r.parquet",
                                "--resume")


def test_a_truncated_chunk_is_named_and_computed_again(tmp_path):
    request, out, whole = interrupted_run(tmp_path, 2)
    chunk = parts_directory(out) / "chunk-000001.parquet"
    chunk.write_bytes(chunk.read_bytes()[:100])
    with pytest.warns(PopsimWarning, match="chunk-000001.parquet"):
        run_to_parquet(request, out, resume=True)
    pd.testing.assert_frame_equal(pd.read_parquet(out), whole)


def test_a_run_refused_after_an_interruption_with_nothing_saved_does_not_block(tmp_path):
    request, out, whole = interrupted_run(tmp_path, 0)
    run_to_parquet(CohortRequest(n=6, grade="severe", start="paper", max_beats=2,
                                 chunk_size=2, seed=1), out)  # another request, no --resume
    assert not parts_directory(out).exists()


STEADY = dict(n=2, grade="severe", start="limit-cycle", max_beats=20)  # members that end ok


def test_files_follow_the_umask(tmp_path):
    previous = os.umask(0o022)
    try:
        out = tmp_path / "c.parquet"
        run_to_parquet(CohortRequest(**STEADY), out)
        code, _, err = run_cli(["analyze", "c.parquet"], cwd=tmp_path)
        assert code == 0, err
        for path in (out, tmp_path / "c-summary.parquet"):
            assert stat.S_IMODE(path.stat().st_mode) == 0o644, path
    finally:
        os.umask(previous)


def test_analyze_writes_csv_by_its_suffix(tmp_path):
    run_to_parquet(CohortRequest(**STEADY), tmp_path / "c.parquet")
    code, _, err = run_cli(["analyze", "c.parquet", "--out", "s.csv"], cwd=tmp_path)
    assert code == 0, err
    assert (tmp_path / "s.csv").read_text().startswith('"group_by","group"')


def test_plots_refuse_a_table_without_ok_members(tmp_path):
    run_to_parquet(CohortRequest(n=2, grade="severe", start="paper", max_beats=2,
                                 sets={"p_start": -1e4}), tmp_path / "c.parquet")
    for kind in ("gradient-area", "distributions"):
        assert "none ok" in refused(tmp_path, "plot", kind, "c.parquet")


def test_sampling_refuses_before_the_starts_are_computed():
    with pytest.raises(InputError, match="theta_min_ao"):
        sample_members(CohortRequest(n=4, grade="critical", spec=parse_spec(
            "[parameters.theta_min_ao]\ndistribution = 'uniform'\nlow = 60\nhigh = 89")))


def test_an_unexpected_error_is_one_line_with_the_traceback_on_ask(tmp_path, monkeypatch):
    import popsim.analysis.summaries
    run_to_parquet(CohortRequest(**STEADY), tmp_path / "c.parquet")

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")
    monkeypatch.setattr(popsim.analysis.summaries, "describe", broken)
    code, _, err = run_cli(["analyze", "c.parquet"], cwd=tmp_path)
    assert code == 1 and err.strip().count("\n") == 0
    assert "internal error, ZeroDivisionError: a bug" in err and "POPSIM_DEBUG=1" in err
    with pytest.raises(ZeroDivisionError):
        run_cli(["--debug", "analyze", "c.parquet"], cwd=tmp_path)


def test_library_warnings_stay_off_the_command_line(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        code, out, err = run_cli(["simulate", "--beats", "2", "--set", "lv_es=1e6"],
                                 cwd=tmp_path)
    assert "RuntimeWarning" not in err


def test_build_members_is_sample_then_start():
    request = CohortRequest(n=40, grade="severe", seed=3)
    built = build_members(request)
    sampled = sample_members(request)
    np.testing.assert_array_equal(built.params, sampled.params)
    assert np.isnan(sampled.starts).all() and np.isfinite(built.starts).all()


def test_popsim_parameters_lists_every_name_an_error_points_to(tmp_path):
    from popsim.model.parameters import PARAMETER_TABLE
    code, out, _ = run_cli(["parameters", "--json"], cwd=tmp_path)
    assert code == 0
    listed = [row["name"] for row in json.loads(out)]
    assert listed == [p.name for p in PARAMETER_TABLE]
    assert "popsim parameters" in refused(tmp_path, "cohort", "--set", "foo=1", "--out",
                                          "x.parquet")


def test_relative_to_must_name_a_parameter():
    """Found by the long fuzz run: a list as relative_to raised TypeError."""
    with pytest.raises(InputError, match="relative_to"):
        parse_spec("[parameters.h_cusp_mi]\ndistribution = 'uniform'\nrelative_to = []\n"
                   "low = 0.71\nhigh = 0.71")


# ------------------------------------------------ outputs, weights, metadata, messages


@pytest.mark.parametrize("areas", ["0.6,0.6", "0.6:0.6:3", "0.8,1.0,0.8"])
def test_a_sweep_with_an_area_twice_is_refused(tmp_path, areas):
    """Each area is a group named by it: an area given twice is refused in one line, before
    anything is written."""
    line = refused(tmp_path, "sweep", "--areas", areas, "--n", "4")
    assert "--areas" in line and "given twice" in line
    with pytest.raises(InputError, match="given twice"):
        CohortRequest(areas=(0.6, 0.6), n=4)


def test_the_kernel_cache_needs_no_home_directory(monkeypatch, tmp_path):
    """No HOME and a user without a home directory: the cache goes to XDG_CACHE_HOME when set,
    else to the temporary folder."""
    import pathlib

    import popsim.kernels as kernels

    def no_home():
        raise RuntimeError("Could not determine home directory")

    monkeypatch.setattr(pathlib.Path, "home", staticmethod(no_home))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert kernels._cache_dir().startswith(str(tmp_path / "xdg" / "popsim"))
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert kernels.user_cache_home() is None
    monkeypatch.setattr(kernels.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    assert kernels._cache_dir().startswith(str(tmp_path / "tmp" / "popsim-cache"))


@pytest.fixture(scope="module")
def small_severe_cohort(tmp_path_factory):
    import popsim
    folder = tmp_path_factory.mktemp("small")
    popsim.cohort(n=24, grade="severe", seed=2, out=folder / "c.parquet")
    return folder / "c.parquet"


# targets without a [population.selection]: a shipped table's selection keeps too few of 24
# members (a refusal of its own, tests/analysis/test_calibration.py)
PLAIN_TARGETS = """[population]
name = "plain"
n = 400
source = "a test"

[targets.heart_rate_bpm]
mean = 70.0
sd = 10.0
unit = "1/min"
source = "a test"
"""


@pytest.mark.parametrize("args", [
    ["analyze", "c.parquet", "--out", "c.parquet"],
    ["whatif", "c.parquet", "--out", "./c.parquet"],
    ["calibrate", "population", "c.parquet", "--out", "c.parquet"],
    ["simulate", "--member", "c.parquet:0", "--waveform", "c.parquet"],
])
def test_an_output_that_is_an_input_is_refused(tmp_path, small_severe_cohort, args):
    """Writing one of the command's inputs would replace what it reads: refused in one line,
    before any work, the input untouched."""
    import shutil
    shutil.copy(small_severe_cohort, tmp_path / "c.parquet")
    before = (tmp_path / "c.parquet").read_bytes()
    line = refused(tmp_path, *args)
    assert "other than the command's input" in line
    assert (tmp_path / "c.parquet").read_bytes() == before


def test_calibrating_a_calibrated_table_replaces_its_weights(tmp_path, small_severe_cohort):
    """A second calibration writes one weight column, readable."""
    import shutil

    import popsim
    shutil.copy(small_severe_cohort, tmp_path / "c.parquet")
    (tmp_path / "targets.toml").write_text(PLAIN_TARGETS)
    for source in ("c.parquet", "c-calibrated.parquet"):
        code, out, err = run_cli(["calibrate", "population", source, "--targets",
                                  "targets.toml"], cwd=tmp_path)
        assert code == 0, err
    twice = pq.read_table(tmp_path / "c-calibrated-calibrated.parquet")
    assert twice.schema.names.count("weight") == 1
    once = popsim.read(tmp_path / "c-calibrated.parquet")
    frame = popsim.read(tmp_path / "c-calibrated-calibrated.parquet")
    assert len(frame) == len(once) == 24
    np.testing.assert_allclose(frame["weight"], once["weight"])


def test_messages_name_the_option_the_user_gave(tmp_path):
    """A COUNT of 0 states COUNT's range; sensitivity's --area is named --area, not the
    sweep's --areas; a --set heart_period the timing law cannot time names heart_period
   ."""
    line = refused(tmp_path, "sweep", "--areas", "0.6:1.0:0", "--n", "4")
    assert "COUNT an integer in [1, " in line
    code, out, err = run_cli(["sensitivity", "--area", "4.9", "--samples", "2"], cwd=tmp_path)
    assert code == 2
    assert err.strip().splitlines()[-1].startswith("popsim: error: --area must be at most")
    # a heart period the timing law cannot time is blamed, not the fraction the law gives
    line = refused(tmp_path, "cohort", "--n", "4", "--set", "heart_period=0.25")
    assert line.startswith("popsim: error: heart_period must be a period at which") \
        and "240 beats/min" in line and "(got 0.25)" in line
    code, _, err = run_cli(["cohort", "--n", "4", "--quiet", "--set", "heart_period=0.25",
                            "--set", "t1_fraction=0.3", "--set", "t2_fraction=0.45"],
                           cwd=tmp_path)
    assert code == 0, err  # with the fractions fixed by hand the law is not used


def _with_metadata(source, target, change):
    """A copy of a popsim file with its schema metadata changed by ``change(dict)``."""
    table = pq.read_table(source)
    meta = dict(table.schema.metadata)
    change(meta)
    pq.write_table(table.replace_schema_metadata(meta), target)


def test_damaged_metadata_is_named_and_the_data_still_read(tmp_path, small_severe_cohort):
    """A metadata entry or a unit that is not UTF-8: a warning names it, the rows read as
    they are, analyze runs."""
    import popsim

    def damage(meta):
        meta[b"popsim.seed"] = b"\xff"

    _with_metadata(small_severe_cohort, tmp_path / "d.parquet", damage)
    with pytest.warns(PopsimWarning, match="'seed' is not UTF-8"):
        frame = popsim.read(tmp_path / "d.parquet")
    assert len(frame) == 24 and "seed" not in frame.attrs["popsim"]
    table = pq.read_table(small_severe_cohort)
    name = "ao_mean_gradient_mmhg"
    field = table.schema.field(name)
    table = table.set_column(table.schema.get_field_index(name),
                             field.with_metadata({b"unit": b"\xff"}), table.column(name))
    pq.write_table(table, tmp_path / "u.parquet")
    with pytest.warns(PopsimWarning, match=f"unit of column '{name}'"):
        frame = popsim.read(tmp_path / "u.parquet")
    assert frame.attrs["units"][name] == "mmHg"  # popsim's own unit for it
    code, out, err = run_cli(["analyze", "d.parquet"], cwd=tmp_path)
    assert code == 0, err
    assert "popsim: warning:" in err and "Traceback" not in err


def test_a_member_files_settings_are_checked_as_a_new_requests(tmp_path, small_severe_cohort):
    """A cohort file whose request says max_steps_per_beat = 1e30: simulate --member refuses
    it in one line naming the setting and its range."""
    from popsim.solver import SolverSettings

    def huge(meta):
        request = json.loads(meta[b"popsim.request"])
        request["fingerprint"]["settings"]["max_steps_per_beat"] = 1e30
        meta[b"popsim.request"] = json.dumps(request).encode()

    _with_metadata(small_severe_cohort, tmp_path / "m.parquet", huge)
    line = refused(tmp_path, "simulate", "--member", "m.parquet:0")
    assert "max_steps_per_beat must be an integer in [1, 100,000,000]" in line
    for bad in (1e30, 0, True, 2.5, 10**9):
        with pytest.raises(InputError, match="max_steps_per_beat"):
            SolverSettings(max_steps_per_beat=bad)
    assert SolverSettings(max_steps_per_beat=np.int64(1000)).max_steps_per_beat == 1000


def test_whatif_names_its_posterior_argument(tmp_path):
    """whatif's positional argument is POSTERIOR, and errors say so."""
    line = refused(tmp_path, "whatif", "missing.parquet", "--area", "1.0")
    assert "argument POSTERIOR" in line


def test_an_ascii_terminal_gets_escapes_not_a_crash(tmp_path, small_severe_cohort):
    """LC_ALL=C without UTF-8 mode: the plus-minus signs of calibrate population's report come
    out as escapes, exit 0."""
    import shutil
    import subprocess
    import sys
    shutil.copy(small_severe_cohort, tmp_path / "c.parquet")
    (tmp_path / "targets.toml").write_text(PLAIN_TARGETS)
    env = dict(os.environ, LC_ALL="C", LANG="C", PYTHONUTF8="0", PYTHONCOERCECLOCALE="0")
    env.pop("PYTHONIOENCODING", None)
    result = subprocess.run([sys.executable, "-m", "popsim", "calibrate", "population",
                             "c.parquet", "--targets", "targets.toml"], cwd=tmp_path, env=env,
                            capture_output=True, timeout=600)
    assert result.returncode == 0, result.stderr.decode(errors="replace")
    assert result.stdout.isascii() and b"\\xb1" in result.stdout
    # a name outside ASCII: refused up front in one printable line, nothing created
    before = sorted(os.listdir(tmp_path))
    result = subprocess.run([sys.executable, "-m", "popsim", "cohort", "--n", "2", "--out",
                             os.fsdecode("\u00fc.parquet".encode())], cwd=tmp_path, env=env,
                            capture_output=True, timeout=600)
    lines = result.stderr.decode("ascii").strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, lines
    assert "--out must be a path this process can spell in UTF-8" in lines[0]
    assert sorted(os.listdir(tmp_path)) == before


def test_long_file_names_work_up_to_the_limit_and_are_refused_past_it(tmp_path,
                                                                       small_severe_cohort):
    """The temporary name is cut to fit, so any name that leaves room for NAME.lock (and a
    cohort's NAME.parts) is written; a longer one is refused up front, naming the limit
   ."""
    from popsim.io.guard import name_max
    limit = name_max(tmp_path)
    longest = "E" * (limit - len(".lock") - len(".csv")) + ".csv"
    code, _, err = run_cli(["export", small_severe_cohort, "--out", longest], cwd=tmp_path)
    assert code == 0, err
    assert sorted(os.listdir(tmp_path)) == [longest]
    line = refused(tmp_path, "export", small_severe_cohort, "--out", "E" + longest)
    assert f"a file name of at most {limit - len('.lock')} bytes" in line
    line = refused(tmp_path, "cohort", "--n", "2", "--out",
                   "E" * (limit - len(".parts") - len(".parquet") + 1) + ".parquet")
    assert f"a file name of at most {limit - len('.parts')} bytes" in line


def test_a_parameter_fixed_by_set_is_not_varied_by_sensitivity(tmp_path):
    """sensitivity --set NAME=VALUE leaves NAME out of the Saltelli design; asking to vary it
    too is refused in one line."""
    from popsim.cohorts.spec import load_spec
    from popsim.analysis.sobol import problem_from_spec

    spec = load_spec(None)
    assert "heart_period" in problem_from_spec(spec)["names"]
    assert "heart_period" not in problem_from_spec(spec, None, ("heart_period",))["names"]
    line = refused(tmp_path, "sensitivity", "--area", "0.8", "--samples", "2", "--parameters",
                   "lv_es,heart_period", "--set", "heart_period=0.8")
    assert "--parameters must be parameters not fixed by --set" in line


@pytest.mark.parametrize("name, value", [("lv_es", -1.0), ("heart_period", np.nan),
                                         ("heart_period", 0.01)])
def test_whatif_checks_its_rows_as_simulate_member_does(tmp_path, small_severe_cohort, name,
                                                         value):
    """An edited posterior with an impossible parameter is refused in one line, not run to
    empty predictions."""
    frame = pq.read_table(small_severe_cohort).to_pandas()
    frame.loc[frame.index[0], name] = value
    frame.to_parquet(tmp_path / "p.parquet")
    line = refused(tmp_path, "whatif", "p.parquet", "--area", "1.0")
    assert "argument POSTERIOR must be rows a cohort could have made" in line and name in line


def _weighted_copy(source, target, weights):
    import pyarrow as pa
    table = pq.read_table(source)
    pq.write_table(table.append_column("weight", pa.array(weights, pa.float64())), target)


def test_a_group_without_weight_is_reported_and_bad_weights_refused(tmp_path,
                                                                    small_severe_cohort):
    """Weight 0 for a whole group: analyze, plot and the API say so instead of failing;
    a negative, NaN or infinite weight is refused in one line."""
    from popsim.analysis.summaries import describe
    from popsim.analysis.statistics import weighted_quantiles

    assert np.isnan(weighted_quantiles([1.0, 2.0], [0.0, 0.0], [0.5])).all()
    _weighted_copy(small_severe_cohort, tmp_path / "z.parquet", np.zeros(24))
    code, out, err = run_cli(["analyze", "z.parquet"], cwd=tmp_path)
    assert code == 0, err
    assert "severe: no weight" in out
    import popsim
    summary = describe(popsim.read(tmp_path / "z.parquet"))
    assert summary["median"].isna().all()
    code, out, err = run_cli(["plot", "distributions", "z.parquet", "--out", "z.png"],
                             cwd=tmp_path)
    assert code == 0, err
    for bad in (np.inf, -1.0, np.nan):
        weights = np.ones(24)
        weights[3] = bad
        _weighted_copy(small_severe_cohort, tmp_path / "b.parquet", weights)
        line = refused(tmp_path, "analyze", "b.parquet")
        assert "weight must be finite and at least 0 for every member" in line


@pytest.mark.parametrize("args", [
    ["analyze", "c.parquet", "--out", "held.parquet"],
    ["export", "c.parquet", "--out", "held.csv"],
    ["plot", "distributions", "c.parquet", "--out", "held.png"],
    ["calibrate", "population", "c.parquet", "--out", "held.parquet"],
])
def test_every_writing_command_refuses_a_held_output(tmp_path, small_severe_cohort, args):
    """While another popsim process writes an output (its lock), analyze, export, plot and
    calibrate refuse it in one line naming the holder."""
    import shutil
    shutil.copy(small_severe_cohort, tmp_path / "c.parquet")
    held = tmp_path / args[args.index("--out") + 1]
    with OutputLock(held, "popsim cohort --out held"):
        line = refused(tmp_path, *args)
    assert "free of other writers" in line and f"pid {os.getpid()}" in line
    assert not held.exists()


# ------------------------------------------------ interrupts
INTERRUPTED_RUN = """
import sys
import popsim
from popsim.cli import main
popsim.simulate(case=2, beats=2)  # the kernels compiled or loaded before the clock starts
print("ready", flush=True)
main(sys.argv[1:])
"""


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_a_long_kernel_call_at_once_with_130(tmp_path, signum):
    # 10,000 beats: half a minute in one kernel call, so only an interrupt that does not wait
    # for the call to return ends it within seconds
    proc = subprocess.Popen([sys.executable, "-c", INTERRUPTED_RUN, "simulate", "--case", "2",
                             "--beats", "10000"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(1.0)
    sent = time.monotonic()
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert time.monotonic() - sent < 5.0
    assert err.strip().splitlines() == ["popsim: error: interrupted"]
    assert os.listdir(tmp_path) == []


def test_every_command_reports_an_interrupt_with_130(tmp_path, monkeypatch):
    # typer hands a KeyboardInterrupt back as the exit code 130 instead of raising it
    import popsim.patient.simulate

    def interrupted(**_):
        raise KeyboardInterrupt
    monkeypatch.setattr(popsim.patient.simulate, "simulate", interrupted)
    code, _, err = run_cli(["simulate", "--case", "2"], cwd=tmp_path)
    assert code == 130 and err.strip() == "popsim: error: interrupted"


def test_a_kernel_call_off_the_main_thread_runs_there(monkeypatch):
    import threading

    from popsim.solver import call_interruptibly
    seen = []
    worker = threading.Thread(target=lambda: seen.append(
        call_interruptibly(lambda: threading.current_thread().name)))
    worker.start()
    worker.join()
    assert seen == [worker.name]
    assert call_interruptibly(lambda a, b: a + b, 2, 3) == 5
    with pytest.raises(ZeroDivisionError):
        call_interruptibly(lambda: 1 / 0)


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc, a folder that takes no file")
def test_an_unwritable_home_adds_no_lines_before_the_error(tmp_path, small_severe_cohort):
    """A home where matplotlib cannot make its folder, and an --out where no file can be
    created: popsim's one line and nothing else."""
    (tmp_path / "home").write_text("a file where a folder should be")
    env = dict(os.environ, HOME=str(tmp_path / "home" / "sub"))
    for name in ("MPLCONFIGDIR", "XDG_CONFIG_HOME"):
        env.pop(name, None)
    result = subprocess.run([sys.executable, "-m", "popsim", "plot", "distributions",
                             str(small_severe_cohort), "--out", "/proc/popsim-test.png"],
                            cwd=tmp_path, env=env, capture_output=True, text=True,
                            timeout=600)
    lines = result.stderr.strip().splitlines()
    # exit 2 where access() refuses /proc up front (not root), 1 where only creating fails
    assert result.returncode in (1, 2) and len(lines) == 1, lines
    assert lines[0].startswith("popsim: error: ") and "/proc" in lines[0]


@pytest.mark.slow  # compiles the kernels into an empty cache on purpose
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_compile_ends_the_run(tmp_path, signum):
    """A signal while Numba compiles used to land inside LLVM's callbacks, where Python printed
    it and the run went on; and the run said finished chunks were kept when
    there were none."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    proc = subprocess.Popen([sys.executable, "-m", "popsim", "cohort", "--n", "20", "--grade",
                             "mild", "--out", "c.parquet"], cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert "compiling the kernels" in proc.stderr.readline() + proc.stderr.readline()
    time.sleep(3.0)
    sent = time.monotonic()
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert time.monotonic() - sent < 10.0
    assert "interrupted before any of the chunks was finished: nothing was saved" in err
    assert "Exception ignored" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache"]
