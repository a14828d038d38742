"""Cohorts: definitions, sampling, determinism, Parquet output, resume, failures, bad input."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numba
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from helpers import run_popsim

from popsim.cohorts.sampler import sample
from popsim.cohorts.spec import DEFAULT_SPEC, NOMINAL_SPEC, load_spec, parse_spec
from popsim.kernels import layout as L
from popsim.virtual_cohort.batches import run_chunk
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.sampling import sample_members
from popsim.virtual_cohort.starts import (
    MIN_PILOTS, QUADRATIC_MIN_PILOTS, build_members, circulating_volume, design_matrix,
    pilot_count, start_volume,
)
from popsim.solver import run_cohort
from popsim.errors import InputError
from popsim.model.parameters import PARAMETER_INDEX, PARAMETER_NAMES, default_vector
from popsim.virtual_cohort.rows import chunk_table
from popsim.virtual_cohort.run import run_to_parquet
from popsim.model.body import BODY_SIZE_NAMES
from popsim.patient.echo import ECHO_COLUMNS, FLOW_GRADIENT_CLASSES
from popsim.model.tables import SUMMARY_NAMES



popsim = run_popsim


@pytest.fixture(scope="module")
def small_cohort(tmp_path_factory):
    out = tmp_path_factory.mktemp("cohort") / "severe.parquet"
    request = CohortRequest(n=24, grade="severe", chunk_size=10, seed=3)
    run_to_parquet(request, out)
    return request, out


def test_schema_and_metadata(small_cohort):
    request, out = small_cohort
    frame = pd.read_parquet(out)
    assert len(frame) == 24 and list(frame.member_id) == list(range(24))
    for column in ("member_id", "grade", "valve_model", "sex", "status", "status_detail",
                   "n_beats", "converged", *PARAMETER_NAMES, *SUMMARY_NAMES):
        assert column in frame.columns, column
    assert set(frame.grade) == {"severe"} and set(frame.valve_model) == {"M3"}
    assert set(frame.sex) <= {"female", "male"}
    assert set(frame.status) <= {"ok", "not_converged", "failed"}
    assert frame.ao_open_area_cm2.between(0.6, 1.0).all()
    meta = pq.read_schema(out).metadata
    units = json.loads(meta[b"popsim.units"])
    assert units["d_base_ao"] == "mm" and units["ao_mean_gradient_mmhg"] == "mmHg"
    assert meta[b"popsim.popsim_version"] and meta[b"popsim.cpu"]
    assert meta[b"popsim.seed"] == b"3"
    assert b"[parameters.d_base_ao]" in meta[b"popsim.cohort_definition"]
    assert pq.ParquetFile(out).num_row_groups == 3  # one per chunk
    assert not out.with_name(out.name + ".parts").exists()


def test_same_seed_same_rows_whatever_threads_and_chunks(tmp_path):
    base = dict(n=12, grade="moderate", seed=11, valve="M2")
    before = numba.get_num_threads()
    frames = []
    try:
        for threads, chunk in ((1, 12), (2, 5), (2, 12)):
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            out = tmp_path / f"t{threads}c{chunk}.parquet"
            run_to_parquet(CohortRequest(chunk_size=chunk, **base), out)
            frames.append(pd.read_parquet(out))
    finally:
        numba.set_num_threads(before)
    for other in frames[1:]:
        pd.testing.assert_frame_equal(frames[0], other, check_exact=True)
    different = CohortRequest(n=12, grade="moderate", seed=12, valve="M2")
    assert not np.array_equal(build_members(different).params,
                              build_members(CohortRequest(**base)).params)


@pytest.mark.slow
def test_killed_run_resumes_to_exactly_the_uninterrupted_rows(tmp_path):
    # 20 chunks of M3 members: seconds of work after the first two are saved, so the kill
    # lands mid-run even on a slow machine
    args = ["cohort", "--n", "100", "--grade", "mild", "--valve", "M3", "--chunk-size", "5",
            "--seed", "5", "--quiet"]
    whole = popsim(*args, "--out", str(tmp_path / "whole.parquet"))
    assert whole.returncode == 0, whole.stderr
    out = tmp_path / "killed.parquet"
    parts = tmp_path / "killed.parquet.parts"
    proc = subprocess.Popen([sys.executable, "-m", "popsim", *args, "--out",
                             str(out)], env=dict(os.environ),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(list(parts.glob("chunk-*.parquet"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    saved = len(list(parts.glob("chunk-*.parquet")))
    assert 2 <= saved < 20 and not out.exists()
    refused = popsim(*args, "--out", str(out))  # without --resume: refused, nothing lost
    assert refused.returncode == 2 and "--resume" in refused.stderr
    resumed = popsim(*args, "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    a, b = pd.read_parquet(tmp_path / "whole.parquet"), pd.read_parquet(out)
    assert not b.member_id.duplicated().any()
    pd.testing.assert_frame_equal(a, b, check_exact=True)


def test_resume_refuses_a_different_request(tmp_path):
    out = tmp_path / "x.parquet"
    parts = out.with_name(out.name + ".parts")
    store_request = CohortRequest(n=4, grade="mild", chunk_size=2, seed=1, valve="M1")
    from popsim.io.chunks import ChunkStore
    ChunkStore(out, store_request.fingerprint(), resume=False)
    assert parts.exists()
    other = CohortRequest(n=4, grade="mild", chunk_size=2, seed=2, valve="M1")
    with pytest.raises(InputError, match="seed"):
        ChunkStore(out, other.fingerprint(), resume=True)


def assert_member_reproduces_its_row(out, index):
    """simulate --member gives the row's beats, summaries, body size and echo columns exactly."""
    run = popsim("simulate", "--member", f"{out}:{index}", "--json")
    assert run.returncode == 0, run.stderr
    record = json.loads(run.stdout)
    row = pd.read_parquet(out).iloc[index]
    assert record["beats"] == row.n_beats
    for name in (*SUMMARY_NAMES, *BODY_SIZE_NAMES, *ECHO_COLUMNS):
        if isinstance(row[name], float) and math.isnan(row[name]):
            assert record[name] is None, name
        else:
            assert record[name] == row[name], name


def test_member_reproduces_its_row(small_cohort):
    _, out = small_cohort
    assert_member_reproduces_its_row(out, 5)
    frame = pd.read_parquet(out)
    assert frame.bsa_m2.between(1.2, 2.8).all() and frame.height_cm.notna().all()


def test_members_of_the_papers_cases_reproduce_their_rows(tmp_path):
    out = tmp_path / "case.parquet"
    run_to_parquet(CohortRequest(n=3, grade=None, case=4, seed=2), out)
    frame = pd.read_parquet(out)
    assert (frame.ao_open_area_cm2 <= 1.0).all()  # case 4 opens every annulus to A_r 0.133
    assert frame.flow_gradient_class.isin(FLOW_GRADIENT_CLASSES).all()
    assert_member_reproduces_its_row(out, 2)


def test_a_failing_member_is_flagged_and_the_rest_unaffected():
    request = CohortRequest(n=6, grade="severe", seed=2, valve="M2")
    members = build_members(request)
    good = run_chunk(request, members, 0, 6)
    members.params[L.C_AS, 3] = 1e-9  # an impossibly stiff sinus
    request_fast_fail = CohortRequest(n=6, grade="severe", seed=2, valve="M2",
                                      settings=request.settings.__class__(
                                          rtol=request.settings.rtol,
                                          atol=request.settings.atol,
                                          max_steps_per_beat=20_000))
    bad = run_chunk(request_fast_fail, members, 0, 6)
    table = chunk_table(request, members, 0, 6, bad).to_pandas()
    assert table.status[3] == "failed" and table.status_detail[3]
    assert table.drop(index=3).status.isin(["ok", "not_converged"]).all()
    keep = [0, 1, 2, 4, 5]
    np.testing.assert_array_equal(bad["summaries"][keep], good["summaries"][keep])


def test_sampled_parameters_follow_their_definitions():
    spec = load_spec(NOMINAL_SPEC)  # its distributions are the ones written out below
    n = 20_000
    male, values = sample(spec, n, np.random.default_rng(0), default_vector())
    assert abs(male.mean() - spec.male_fraction) < 4 * math.sqrt(0.25 / n)
    d = values["d_base_ao"]
    for sex, mean, sd in ((True, 25.7, 2.7), (False, 22.9, 2.2)):
        x = d[male == sex]
        # truncated at [17, 32]: at most 1 sd beyond either end, so the moments barely move
        assert x.mean() == pytest.approx(mean, abs=4 * sd / math.sqrt(x.size) + 0.05)
        assert x.std() == pytest.approx(sd, rel=0.05)
        assert x.min() >= 17.0 and x.max() <= 32.0
    ratio = values["d_sinus_ao"] / d
    assert ratio.mean() == pytest.approx(1.23, abs=0.005) and ratio.min() >= 1.08
    np.testing.assert_allclose(values["h_cusp_mi"] / values["d_base_mi"], 0.71)
    t = values["t_cusp_ao"]
    assert t.min() >= 0.3 and t.max() <= 3.0 and t.mean() == pytest.approx(1.0, abs=0.1)
    r = values["r_sar"]
    assert r.min() >= 0.27 and r.max() <= 0.86
    assert r.mean() == pytest.approx((0.27 + 0.86) / 2, abs=0.01)


def test_grade_areas_and_blood_volume_of_the_starts():
    request = CohortRequest(n=50, grade="all", seed=4, valve="M3")
    members = build_members(request)
    area = members.params[PARAMETER_INDEX["ar_max_ao"]] * math.pi * (
        0.1 * members.params[PARAMETER_INDEX["d_base_ao"]]) ** 2 / 4
    for grade, (low, high) in {"mild": (1.5, 2.0), "moderate": (1.0, 1.5),
                               "severe": (0.6, 1.0), "critical": (0.3, 0.6)}.items():
        chosen = area[members.group == grade]
        assert chosen.size == 50 and chosen.min() >= low and chosen.max() < high
    assert np.allclose(members.params[PARAMETER_INDEX["ar_max_ao"]][members.group == "none"], 1)
    theta = np.radians(members.params[PARAMETER_INDEX["theta_max_ao"]])
    ar = ((1 - np.cos(theta)) / (1 - np.cos(np.radians(75)))) ** 2
    np.testing.assert_allclose(ar, members.params[PARAMETER_INDEX["ar_max_ao"]], rtol=1e-12)
    np.testing.assert_allclose(circulating_volume(members.starts, members.params),
                               start_volume(members.params), rtol=1e-12)


def test_limit_cycle_start_needs_fewer_beats_than_the_papers():
    beats = {}
    for start in ("paper", "limit-cycle"):
        request = CohortRequest(n=12, grade="severe", seed=9, valve="M2", start=start)
        beats[start] = run_chunk(request, build_members(request), 0, 12)["beats"].mean()
    assert beats["limit-cycle"] < beats["paper"]


@pytest.fixture(scope="module")
def fitted_and_nominal():
    """The same 96 severe M3 members (24 pilots) from the fitted and the limit-cycle start."""
    out = {}
    for start in ("fitted", "limit-cycle"):
        request = CohortRequest(n=96, grade="severe", seed=4, valve="M3", start=start)
        members = build_members(request)
        out[start] = (request, members, run_chunk(request, members, 0, request.size))
    return out


@pytest.mark.slow
def test_fitted_start_is_nearer_each_members_limit_cycle():
    """On the paper's timing fractions. Under the default timing law the pulmonary sinus flow
    at a beat start lies in the ringing after the pulmonary valve closes, late in a longer
    systole, which the fit does not follow (median error 0.48 of its scale against 0.03; the
    other states as here); the beats it saves are the same (docs/activation_timing.md)."""
    text = DEFAULT_SPEC.read_text()
    spec = parse_spec(text[:text.index("[timing.")])
    starts, request, members = {}, None, None
    for start in ("fitted", "limit-cycle"):
        request = CohortRequest(n=96, grade="severe", seed=4, valve="M3", start=start,
                                spec=spec)
        members = build_members(request)
        starts[start] = members.starts
    cycle = run_cohort(members.params, request.valve_code, request.settings, 40, 40, 1e-9,
                       members.starts)["ends"][:, :L.N_CIRCULATION_STATES]
    scale = np.abs(cycle).mean(axis=0)
    distance = {start: np.abs(states[:, :L.N_CIRCULATION_STATES] - cycle) / scale
                for start, states in starts.items()}
    # the fitted start is nearer for most members and, over the cohort, several times nearer
    assert np.mean(distance["fitted"].max(axis=1) < distance["limit-cycle"].max(axis=1)) > 0.8
    assert np.median(distance["fitted"]) < 0.5 * np.median(distance["limit-cycle"])


def test_fitted_start_keeps_blood_volume_and_stops_and_saves_beats(fitted_and_nominal):
    request, members, rows = fitted_and_nominal["fitted"]
    np.testing.assert_allclose(circulating_volume(members.starts, members.params),
                               start_volume(members.params), rtol=1e-12)
    for v in range(L.N_VALVES):
        theta = members.starts[:, L.THETA_AO + 2 * v]
        assert np.all(theta >= np.radians(members.params[L.THETA_MIN_AO + v]))
        assert np.all(theta <= np.radians(members.params[L.THETA_MAX_AO + v]))
    nominal_rows = fitted_and_nominal["limit-cycle"][2]
    assert np.all(rows["status"] == L.STATUS_OK)
    assert rows["beats"].mean() < nominal_rows["beats"].mean() - 1.0
    # both converge to the same cycle: summaries agree to the steady tolerance's order
    rel = np.abs(rows["summaries"] - nominal_rows["summaries"]) / np.abs(nominal_rows["summaries"])
    assert np.nanmedian(rel) < request.steady_tol


def test_fitted_start_falls_back_to_the_nominal_cycle_for_small_groups():
    n = 4 * MIN_PILOTS - 1
    assert pilot_count(n) < MIN_PILOTS
    starts = {start: build_members(CohortRequest(n=n, grade="severe", seed=2, valve="M2",
                                                 start=start)).starts
              for start in ("fitted", "limit-cycle")}
    np.testing.assert_array_equal(starts["fitted"], starts["limit-cycle"])


BAD_SPECS = {
    "unknown parameter": ("[parameters.d_bse_ao]\ndistribution = 'uniform'\nlow = 1\n"
                          "high = 2\n", "parameters.d_bse_ao"),
    "negative diameter": ("[parameters.d_base_ao]\ndistribution = 'uniform'\nlow = -3\n"
                          "high = 20\n", "parameters.d_base_ao.low"),
    "low above high": ("[parameters.c_sat]\ndistribution = 'uniform'\nlow = 2\nhigh = 1\n",
                       "parameters.c_sat.low"),
    "unknown distribution": ("[parameters.c_sat]\ndistribution = 'gamma'\n",
                             "parameters.c_sat.distribution"),
    "not toml": ("[parameters.c_sat\n", "spec"),
    "unknown body size": ("[body.waist_cm]\ndistribution = 'uniform'\nlow = 1\nhigh = 2\n",
                          "body.waist_cm"),
    "height out of range": ("[body.height_cm]\ndistribution = 'uniform'\nlow = 20\n"
                            "high = 200\n[body.weight_kg]\ndistribution = 'uniform'\n"
                            "low = 50\nhigh = 90\n", "body.height_cm.low"),
    "height alone": ("[body.height_cm]\ndistribution = 'uniform'\nlow = 150\nhigh = 190\n",
                     "body"),
    "weight and bmi": ("[body.height_cm]\ndistribution = 'uniform'\nlow = 150\nhigh = 190\n"
                       "[body.weight_kg]\ndistribution = 'uniform'\nlow = 50\nhigh = 90\n"
                       "[body.bmi_kg_m2]\ndistribution = 'uniform'\nlow = 20\nhigh = 30\n",
                       "body"),
}


@pytest.mark.parametrize("case", BAD_SPECS)
def test_bad_definitions_name_the_field(case):
    text, field = BAD_SPECS[case]
    with pytest.raises(InputError) as err:
        parse_spec(text)
    assert err.value.field == field


@pytest.mark.parametrize("args, option", [
    (["--n", "0"], "--n"), (["--grade", "terrible"], "--grade"), (["--valve", "M9"], "--valve"),
    (["--set", "d_base_ao=-4"], "d_base_ao"), (["--spec", "missing.toml"], "--spec"),
    (["--threads", "0"], "--threads"), (["--case", "9"], "--case"),
])
def test_bad_cohort_input_is_one_line_and_writes_nothing(tmp_path, args, option):
    run = popsim("cohort", *args, "--quiet", cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and option in lines[0], run.stderr
    assert list(tmp_path.iterdir()) == []


def test_bad_spec_file_through_the_command_line(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(BAD_SPECS["negative diameter"][0])
    run = popsim("cohort", "--spec", str(spec), "--n", "5", "--quiet", cwd=tmp_path)
    assert run.returncode == 2 and "parameters.d_base_ao.low" in run.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_fitted_starts_do_not_depend_on_threads():
    """The pilots run in the prange driver: their end states, and so every fitted start, are
    the same bit for bit on one thread and on all."""
    request = CohortRequest(n=4 * MIN_PILOTS, grade="moderate", seed=6, valve="M1")
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = build_members(request).starts
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = build_members(request).starts
    finally:
        numba.set_num_threads(before)
    assert pilot_count(request.n) == MIN_PILOTS
    np.testing.assert_array_equal(one, many)
    limit_cycle = build_members(CohortRequest(n=request.n, grade="moderate", seed=6,
                                              valve="M1", start="limit-cycle")).starts
    assert not np.array_equal(one, limit_cycle)  # the fitted path ran


def test_design_matrix_fits_a_quadratic_exactly():
    rng = np.random.default_rng(8)
    z = rng.normal(size=(200, 4))
    truth = 1.0 + z @ [0.5, -1.0, 2.0, 0.0] + 0.3 * z[:, 0] * z[:, 2] - 0.7 * z[:, 3] ** 2
    design = design_matrix(z, quadratic=True)
    assert design.shape == (200, 1 + 4 + 4 * 5 // 2)
    coefficients = np.linalg.lstsq(design, truth, rcond=None)[0]
    np.testing.assert_allclose(design @ coefficients, truth, atol=1e-10)
    linear = design_matrix(z, quadratic=False)
    assert linear.shape == (200, 5)
    assert np.abs(linear @ np.linalg.lstsq(linear, truth, rcond=None)[0] - truth).max() > 0.1


@pytest.mark.slow
def test_quadratic_fitted_start_saves_beats_on_a_large_group():
    n = 4 * QUADRATIC_MIN_PILOTS
    beats = {}
    for start in ("fitted", "limit-cycle"):
        request = CohortRequest(n=n, grade="severe", seed=3, valve="M1", start=start)
        rows = run_chunk(request, build_members(request), 0, n)
        assert np.all(rows["status"] == L.STATUS_OK)
        beats[start] = rows["beats"].mean()
    assert pilot_count(n) >= QUADRATIC_MIN_PILOTS
    assert beats["fitted"] < beats["limit-cycle"] - 2.0


# ---------------------------------------------------------------- chunks and compiling


def test_on_a_gpu_the_next_chunk_is_launched_before_the_last_one_is_collected(monkeypatch):
    """Slots refilled across chunks: chunk i + 1's kernel is queued while chunk i runs, and
    the rows still come back chunk by chunk, in order, each reported once."""
    import types

    import popsim.virtual_cohort.pipeline as virtual_cohort

    events = []

    def fake_launch(params, valve_code, settings, beats_min, beats_max, steady_tol, starts):
        first = int(params[0, 0])
        events.append(f"launch {first}")

        def collect():
            events.append(f"collect {first}")
            return {"first": first}
        return collect

    monkeypatch.setattr(virtual_cohort, "launch_cohort", fake_launch)
    request = types.SimpleNamespace(settings=types.SimpleNamespace(device="cuda"), valve_code=0,
                                    min_beats=2, max_beats=4, steady_tol=1e-3)
    members = types.SimpleNamespace(params=np.arange(6.0)[None, :], starts=np.zeros((6, 1)))
    bounds = {0: (0, 2), 1: (2, 4), 3: (4, 6)}  # chunk 2 saved by an earlier run
    reported = []
    results = list(virtual_cohort.run_chunks(request, members, bounds, reported.append))
    assert [index for index, _ in results] == [0, 1, 3]
    assert [rows["first"] for _, rows in results] == [0, 2, 4]
    assert events == ["launch 0", "launch 2", "collect 0", "launch 4", "collect 2",
                      "collect 4"]
    assert reported == [2, 2, 2]


def test_compiling_the_kernels_is_said_once_with_its_time(monkeypatch):
    """A compile that outlasts COMPILE_NOTICE_AFTER_S is announced, then timed; kernels this
    process has already are not compiled again and nothing is said."""
    import popsim.solver as solver
    from popsim.solver import SolverSettings, compile_kernels

    compile_kernels(SolverSettings())  # compiled or loaded from the disk cache, once
    said = []
    assert compile_kernels(SolverSettings(), said.append) == 0.0
    assert said == []

    class SlowKernel:
        overloads = {}

        def compile(self, signature):
            time.sleep(0.3)
            self.overloads[signature] = True

    monkeypatch.setattr(solver, "simulate_member", SlowKernel())
    monkeypatch.setattr(solver, "COMPILE_NOTICE_AFTER_S", 0.05)
    seconds = compile_kernels(SolverSettings(), said.append)
    assert seconds >= 0.3
    assert said == [solver.COMPILE_NOTICES["cpu"], f"kernels compiled in {seconds:.0f} s"]
    said.clear()
    assert compile_kernels(SolverSettings(), said.append) == 0.0
    assert said == []


def test_the_memory_check_covers_the_fitted_starts_peak():
    """The fitted start's per-member temporaries (a row of the quadratic design matrix, the
    features, the predicted and conformed states, beside the parameters) fit in MEMBER_BYTES
    with room to spare."""
    from popsim.kernels import layout
    from popsim.virtual_cohort.request import MEMBER_BYTES

    members = sample_members(CohortRequest(n=64, grade="severe", seed=0))
    params = members.params
    varying = int((params.std(axis=1) > 1e-12 * np.abs(params).mean(axis=1)).sum())
    columns = 1 + varying + varying * (varying + 1) // 2
    doubles = columns + varying + 2 * layout.N_STATES + layout.N_PARAMS
    assert MEMBER_BYTES >= 1.2 * 8 * doubles, (varying, columns)
