"""The clinical grades and flow-gradient classes a pandas user meets: ordered categoricals of the
categories popsim.model.clinical declares once, in files as written and in files that hold
them as text, with NaN where a member has none."""

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import popsim
from popsim.io.columns import GRADE_CATEGORIES, categorical_columns, column_index
from popsim.io.read import restore_categories
from popsim.model.clinical import ECHO_CATEGORIES, ECHO_GRADE_LEVELS, FLOW_GRADIENT_CLASSES
from popsim.patient import echo

GRADES_BY = ("grade_by_area", "grade_by_mean_gradient", "grade_by_peak_velocity")


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    """Every grade (so some valves are not severe by area and have no class), as the API
    returns it, and its file."""
    out = tmp_path_factory.mktemp("categories") / "graded.parquet"
    return popsim.cohort(n=4, grade="all", seed=3, out=out), out


def test_the_categories_are_declared_once():
    assert echo.LEVELS is ECHO_GRADE_LEVELS and echo.FLOW_GRADIENT_CLASSES is \
        FLOW_GRADIENT_CLASSES
    columns = categorical_columns(nullable=True)
    for name, categories in ECHO_CATEGORIES.items():
        assert columns[name] == categories and column_index()[name].categories == categories
        assert column_index()[name].nullable
    # the guideline grades in the order of the cohort's grades: none < mild < ... < critical
    assert [GRADE_CATEGORIES.index(level) for level in ECHO_GRADE_LEVELS] == sorted(
        GRADE_CATEGORIES.index(level) for level in ECHO_GRADE_LEVELS)
    assert FLOW_GRADIENT_CLASSES == ("high-gradient", "classical low-flow low-gradient",
                                     "paradoxical low-flow low-gradient",
                                     "normal-flow low-gradient")  # ACC/AHA D1, D2, D3, then NFLG
    assert not set(ECHO_CATEGORIES) & set(categorical_columns()), \
        "a column with empty rows among those every row has a category of"


def test_grades_and_classes_read_as_ordered_categoricals(graded):
    frame, out = graded
    raw = pd.read_parquet(out)
    for table in (frame, popsim.read(out)):
        for name, categories in ECHO_CATEGORIES.items():
            dtype = table[name].dtype
            assert isinstance(dtype, pd.CategoricalDtype) and dtype.ordered, name
            assert tuple(dtype.categories) == categories, name
            text = raw[name].astype(object).where(raw[name].notna(), "").astype(str)
            assert (table[name].isna() == (text == "")).all(), name  # NaN: no grade or class
            assert (table[name].astype(object)[text != ""] == text[text != ""]).all(), name
    assert frame.flow_gradient_class.isna().any() and frame.flow_gradient_class.notna().any()
    ok = frame[frame.status == "ok"]
    assert ok.grade_by_area.notna().all()
    # ordered: comparisons and sorting follow the grades, not the alphabet
    worse = ok[ok.grade_by_area >= "moderate"]
    assert set(worse.grade_by_area.astype(str)) <= {"moderate", "severe"}
    ranks = ok.sort_values("grade_by_area").grade_by_area.cat.codes.to_numpy()
    assert (np.diff(ranks) >= 0).all()
    by_area = ok.groupby("grade_by_area", observed=True).ao_open_area_cm2.median()
    assert by_area.is_monotonic_decreasing  # mild valves open widest


def test_a_file_holding_them_as_text_reads_with_the_categories(graded, tmp_path):
    frame, _ = graded
    plain = frame.copy()
    for name in categorical_columns(nullable=True):
        plain[name] = plain[name].astype(object).where(plain[name].notna(), "").astype(str)
    old = tmp_path / "old.parquet"
    pq.write_table(pa.Table.from_pandas(plain, preserve_index=False), old)
    csv = tmp_path / "old.csv"
    plain.to_csv(csv, index=False)
    for path in (old, csv):
        again = popsim.read(path)
        for name, categories in ECHO_CATEGORIES.items():
            assert isinstance(again[name].dtype, pd.CategoricalDtype), (path.suffix, name)
            assert again[name].dtype.ordered and tuple(again[name].cat.categories) == \
                categories
            assert again[name].isna().equals(frame[name].isna()), (path.suffix, name)


def test_a_value_outside_the_categories_is_left_as_text():
    frame = pd.DataFrame({"flow_gradient_class": ["high-gradient", "", "low"],
                          "grade_by_area": ["mild", "severe", "moderate"]})
    out = restore_categories(frame.copy())
    assert not isinstance(out.flow_gradient_class.dtype, pd.CategoricalDtype)
    assert list(out.flow_gradient_class) == ["high-gradient", "", "low"]
    assert list(out.grade_by_area.cat.categories) == list(ECHO_GRADE_LEVELS)
