"""Statistics and figures of a table whose grades and classes are ordered categoricals with NaN
where a member has none (as popsim.read gives them) equal those of the same table as text,
with '' for none (files written before, and pandas.read_parquet of today's files)."""

import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from popsim.analysis.summaries import as_text, describe, shares
from popsim.io.read import restore_categories
from popsim.model.clinical import FLOW_GRADIENT_CLASSES
from popsim.plots import figures as plots

CLASSES = ["high-gradient", "high-gradient", "high-gradient",
           "paradoxical low-flow low-gradient", "", "high-gradient", "", "",
           "normal-flow low-gradient", ""]


@pytest.fixture
def text():
    rng = np.random.default_rng(2)
    n = len(CLASSES)
    areas = np.r_[rng.uniform(0.5, 0.95, 6), rng.uniform(1.1, 1.9, 2), 0.9, 1.6]
    return pd.DataFrame({
        "grade": ["severe"] * 6 + ["mild"] * 2 + ["severe", "mild"],
        "status": ["ok"] * 5 + ["failed"] + ["ok"] * 4,
        "area_cm2": areas, "ao_mean_gradient_mmhg": 12.0 / areas ** 2,
        "ao_peak_velocity_m_s": np.sqrt(5.0 / areas ** 2), "stroke_volume_ml": np.full(n, 70.0),
        "cardiac_output_l_min": np.full(n, 5.0),
        "grade_by_area": np.where(areas < 1.0, "severe", np.where(areas <= 1.5, "moderate",
                                                                   "mild")),
        "flow_gradient_class": CLASSES,
    })


@pytest.fixture
def categorical(text):
    frame = restore_categories(text.copy())
    assert isinstance(frame.flow_gradient_class.dtype, pd.CategoricalDtype)
    assert frame.flow_gradient_class.isna().sum() == CLASSES.count("")
    return frame


def test_as_text_gives_none_as_empty(categorical, text):
    assert list(as_text(categorical.flow_gradient_class)) == CLASSES
    assert list(as_text(text.flow_gradient_class)) == CLASSES


def test_shares_and_summaries_are_the_texts(categorical, text):
    assert list(shares(categorical.flow_gradient_class, "flow_gradient_class", "class")) == \
        list(shares(text.flow_gradient_class, "flow_gradient_class", "class"))
    quantities = ("ao_mean_gradient_mmhg",)
    pd.testing.assert_frame_equal(describe(categorical, quantities=quantities),
                                  describe(text, quantities=quantities))


def test_grouped_by_a_class_the_members_without_one_keep_their_group(categorical, text):
    quantities = ("ao_mean_gradient_mmhg",)
    by_class = describe(categorical, "flow_gradient_class", quantities)
    by_text = describe(text, "flow_gradient_class", quantities)
    key = ["group", "quantity"]
    pd.testing.assert_frame_equal(by_class.sort_values(key).reset_index(drop=True),
                                  by_text.sort_values(key).reset_index(drop=True))
    groups = list(dict.fromkeys(by_class.group))  # the declared order, no class last
    assert groups == [c for c in FLOW_GRADIENT_CLASSES if c in groups] + [""]


def _pixels(fig) -> np.ndarray:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())


def test_figures_draw_a_categorical_as_its_text(categorical, text):
    for draw in (lambda f: plots.gradient_vs_area(f, color_by="flow_gradient_class"),
                 lambda f: plots.distributions(f, by="flow_gradient_class"),
                 lambda f: plots.distributions(f, by="grade_by_area")):
        assert np.array_equal(_pixels(draw(categorical)), _pixels(draw(text)))
    legend = [t.get_text() for t in plots.gradient_vs_area(
        categorical, color_by="flow_gradient_class").axes[0].get_legend().get_texts()]
    assert "no class (not severe by area)" in legend and "nan" not in legend
