"""What a research user meets: the Python API, tables ready for statistics, the column
dictionary, the tutorial, one patient at steady state."""

import io
import json
import os
import re

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers import ROOT, run_cli

import popsim
from popsim.io.columns import (
    GRADE_CATEGORIES, STATUS_CATEGORIES, categorical_columns, cohort_columns,
    column_dictionary,
)
from popsim.progress import Progress


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    """Every grade through the API, written to a file as well."""
    out = tmp_path_factory.mktemp("graded") / "graded.parquet"
    frame = popsim.cohort(n=12, grade="all", seed=5, out=out)
    return frame, out


@pytest.fixture(scope="module")
def swept():
    return popsim.sweep(areas=[0.7, 0.1 + 0.2, 1.3], n=6, seed=4)


def test_column_dictionary_is_current():
    path = ROOT / "docs" / "columns.md"
    assert path.read_text() == column_dictionary(), \
        "docs/columns.md is stale: python -m popsim.io.columns > docs/columns.md"


def test_every_column_is_declared_once_with_its_unit_on_the_field(graded):
    frame, out = graded
    schema = pq.read_schema(out)
    assert schema.names == [c.name for c in cohort_columns()]
    for column in cohort_columns():
        meta = schema.field(column.name).metadata
        assert meta[b"unit"].decode() == column.unit, column.name
        assert meta[b"meaning"].decode() == column.meaning, column.name
    units = json.loads(schema.metadata[b"popsim.units"])  # the schema-level map stays
    assert units == {c.name: c.unit for c in cohort_columns()}


def test_categorical_columns_sort_in_clinical_order(graded):
    frame, out = graded
    for reader in (pd.read_parquet, popsim.read):
        table = reader(out)
        for name, categories in categorical_columns().items():
            dtype = table[name].dtype
            assert isinstance(dtype, pd.CategoricalDtype) and dtype.ordered, name
            assert tuple(dtype.categories) == categories, name
    medians = frame[frame.status == "ok"].groupby("grade", observed=True) \
        .ao_mean_gradient_mmhg.median()
    assert list(medians.index) == list(GRADE_CATEGORIES)
    assert medians.is_monotonic_increasing  # the gradient rises with the grade
    assert list(frame.sort_values("grade").grade.unique()) == list(GRADE_CATEGORIES)
    assert set(frame.status.cat.categories) == set(STATUS_CATEGORIES)


def test_angles_are_degrees_or_say_their_unit(graded):
    frame, _ = graded
    units = frame.attrs["units"]
    for name, unit in units.items():
        if "theta" in name:
            assert unit == "deg" or name.endswith("_rad"), (name, unit)
    assert "initial_state_theta_ao_rad" in frame and "start_theta_ao" not in frame
    starts = [c for c in frame if c.startswith("initial_state_")]
    assert starts and all(c not in popsim.model.parameters.PARAMETERS for c in starts)


def test_provenance_names_the_libraries_the_cpu_and_the_commit(graded):
    meta = graded[0].attrs["popsim"]
    for key in ("popsim_version", "python", "numba", "numpy", "pyarrow", "cpu", "git_commit",
                "seed", "request"):
        assert key in meta, key
    import numba
    assert meta["numba"] == numba.__version__ and meta["numpy"] == np.__version__
    assert meta["seed"] == "5" and meta["request"]["fingerprint"]["n"] == 12
    if (ROOT / ".git").exists():
        assert re.fullmatch(r"[0-9a-f]{40}\+?", meta["git_commit"]), meta["git_commit"]


def test_api_names_are_functions_whatever_was_imported():
    import popsim.virtual_cohort.sampling  # noqa: F401  (a submodule must not shadow popsim.cohort)
    import popsim.io.read  # noqa: F401
    import popsim.api.analysis  # noqa: F401
    for name in ("cohort", "sweep", "read", "analyze", "export", "parameters", "plot"):
        assert callable(getattr(popsim, name)), name


def test_api_frame_is_the_file(graded):
    frame, out = graded
    pd.testing.assert_frame_equal(frame, popsim.read(out))
    assert len(frame) == 12 * len(GRADE_CATEGORIES)


def test_sweep_areas_are_exact_and_patients_are_paired(swept):
    assert sorted(swept.area_cm2.unique()) == sorted([0.7, 0.1 + 0.2, 1.3])
    assert swept.patient_id.nunique() == 6
    for _, patient in swept.groupby("patient_id"):
        assert len(patient) == 3
        for name in ("heart_period", "d_base_ao", "lv_es", "height_cm"):
            assert patient[name].nunique() == 1, name  # the same patient at each area
    # grade keeps grade values: the grade of the area each row runs at, in clinical order
    assert list(swept.grade.cat.categories) == list(GRADE_CATEGORIES)
    assert swept.groupby("area_cm2").grade.unique().map(list).to_dict() == {
        0.1 + 0.2: ["critical"], 0.7: ["severe"], 1.3: ["moderate"]}
    from popsim.analysis.summaries import grouping, is_sweep
    assert grouping(swept) == "area_cm2"
    unlabelled = swept.copy()
    unlabelled.attrs = {}  # a sweep without its file's request: known from its paired rows
    assert is_sweep(unlabelled) and not is_sweep(unlabelled[unlabelled.area_cm2 == 0.7])


def test_read_restores_categories_of_a_plain_string_file(tmp_path, graded):
    frame, _ = graded
    plain = frame.copy()
    for name in categorical_columns():
        plain[name] = plain[name].astype(str)
    path = tmp_path / "old.parquet"
    pq.write_table(pa.Table.from_pandas(plain, preserve_index=False), path)
    again = popsim.read(path)
    assert again.grade.dtype.ordered and list(again.grade.cat.categories) == list(
        GRADE_CATEGORIES)
    assert again.attrs["units"]["stroke_volume_ml"] == "mL"  # from popsim's own table


def test_api_refuses_bad_input_before_any_work(tmp_path):
    with pytest.raises(popsim.InputError, match="n"):
        popsim.cohort(n=0)
    with pytest.raises(popsim.InputError, match="out"):
        popsim.cohort(n=5, out=tmp_path / "x.csv")
    with pytest.raises(popsim.InputError, match="areas"):
        popsim.sweep(areas=[0.5, 9.0], n=2)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_the_tutorial_runs(tmp_path):
    text = (ROOT / "docs" / "tutorial.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 5
    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        namespace = {}
        for block in blocks:
            exec(compile(block, "docs/tutorial.md", "exec"), namespace)
    finally:
        os.chdir(here)
    assert (tmp_path / "all.parquet").is_file()
    assert (tmp_path / "gradient-area.pdf").read_bytes()[:4] == b"%PDF"


# ---------------------------------------------------------------- one patient at steady state

def test_simulate_steady_runs_to_the_tolerance():
    protocol = popsim.simulate("M3", 4)
    steady = popsim.simulate("M3", 4, steady=True)
    assert protocol.beats == 10 and not protocol.at_steady_state  # the paper's 10 beats
    assert steady.status == "ok" and steady.at_steady_state
    assert steady.beat_to_beat_change < 1e-3 < protocol.beat_to_beat_change
    assert 10 < steady.beats <= 100


def test_simulate_command_says_whether_it_is_steady(tmp_path):
    code, out, err = run_cli(["simulate", "--case", "4"], tmp_path)
    assert code == 0, err
    assert "not yet at steady state (--steady runs to it)" in out
    code, out, err = run_cli(["simulate", "--case", "4", "--steady", "--json"], tmp_path)
    record = json.loads(out)
    assert record["at_steady_state"] is True and record["beat_to_beat_change"] < 1e-3
    code, out, err = run_cli(["simulate", "--steady", "--steady-tol", "2"], tmp_path)
    assert code == 2 and "--steady-tol" in err


# ---------------------------------------------------------------- progress

def test_progress_plain_lines_have_rate_and_time_left():
    lines = []
    progress = Progress(100, tty=False, write=lines.append, every_s=0.0)
    with progress.stage("starts", 2, "groups") as advance:
        advance(1)
        advance(1)
    progress.begin(0)
    progress.update(40)
    progress.update(60, final=True)
    assert any(line.startswith("starts: 2/2 groups") for line in lines)
    assert re.search(r"members: 40/100 members, [\d.e+]+ members/s, .* left", lines[-2])
    assert "done in" in lines[-1] and "leftt" not in "".join(lines)


def test_progress_on_a_terminal_is_a_rich_bar():
    stream = io.StringIO()
    progress = Progress(50, tty=True, stream=stream)
    progress.begin(0)
    progress.update(50, final=True)
    text = stream.getvalue()
    assert "members" in text and "50/50" in text and "\x1b[" in text  # drawn with ANSI codes


def test_quiet_progress_writes_nothing():
    lines = []
    progress = Progress(10, quiet=True, write=lines.append)
    with progress.stage("starts", 1) as advance:
        advance(1)
    progress.begin(0)
    progress.update(10, final=True)
    assert lines == []


def test_sobol_table_records_what_it_was_computed_for(tmp_path):
    code, out, err = run_cli(["sensitivity", "--grade", "severe", "--samples", "2",
                              "--parameters", "lv_es,heart_period", "--out", "s.csv"], tmp_path)
    assert code == 0, err
    assert err.splitlines()[0].startswith("popsim sensitivity: area 0.8 cm2 (the middle of the "
                                          "severe band), valve M3, N = 2 base samples")
    assert "= 8 runs" in err
    table = pd.read_csv(tmp_path / "s.csv")
    assert set(table.parameter) == {"lv_es", "heart_period"}
    assert (table.base_samples == 2).all() and (table.runs == 8).all() and (table.seed == 0).all()
    assert (table.area_cm2 == 0.8).all() and (table.valve_model == "M3").all()
    assert (table.low < table.high).all() and table.label.str.len().gt(5).all()


def test_analyze_writes_csv_when_asked(tmp_path, graded):
    _, out = graded
    code, stdout, err = run_cli(["analyze", str(out), "--out", "summary.csv"], tmp_path)
    assert code == 0, err
    raw = (tmp_path / "summary.csv").read_bytes()
    assert not raw.startswith(b"PAR1")
    table = pd.read_csv(tmp_path / "summary.csv")
    assert {"group", "quantity", "median"} <= set(table.columns)
    assert table.group.iloc[0] == "none"  # grades in clinical order


def test_numpy_integers_are_integers(tmp_path):
    """n, seed and chunk_size as numpy integers: accepted, and the file is
    the one plain integers give."""
    out = tmp_path / "x.parquet"
    frame = popsim.cohort(n=np.int64(4), grade="severe", valve="M1", seed=np.int32(2),
                          chunk_size=np.int64(2), max_beats=np.int64(4), out=out)
    plain = popsim.cohort(n=4, grade="severe", valve="M1", seed=2, chunk_size=2, max_beats=4)
    assert frame.drop(columns="member_id").equals(plain.drop(columns="member_id"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.parquet"]
