"""The parameter matrix of many members (popsim/model/matrix.py) and the aortic opening
(popsim/model/cases.py): one assembly and one law, whichever caller builds its members."""

import math

import numpy as np
import pytest

from popsim.cohorts.spec import load_spec
from popsim.errors import InputError
from popsim.model.cases import (
    CASES, area_ratio_of_angle, base_area_cm2, check_opening_area, open_to_area, set_aortic_opening,
    set_case_opening, set_opening_ratio,
)
from popsim.model.matrix import (
    apply_timing_law, check_members, parameter_matrix, valid_members,
)
from popsim.model.parameters import (
    PARAMETER_INDEX, PARAMETER_TABLE, RELATIONS, check_vector, default_vector,
)

INDEX = PARAMETER_INDEX


def test_sets_win_over_values_and_the_rest_is_nominal():
    params = parameter_matrix(3, {"lv_es": np.array([1.0, 2.0, 3.0]), "heart_period": 0.9},
                              {"lv_es": 2.5})
    nominal = default_vector()
    assert params.shape == (len(PARAMETER_TABLE), 3)
    assert np.all(params[INDEX["lv_es"]] == 2.5)
    assert np.all(params[INDEX["heart_period"]] == 0.9)
    untouched = [i for i in range(len(nominal)) if i not in (INDEX["lv_es"], INDEX["heart_period"])]
    assert np.array_equal(params[untouched], np.tile(nominal[untouched, None], (1, 3)))


def test_valid_members_agrees_with_the_one_member_check():
    """Each member is valid exactly where check_vector accepts its column: the ranges and the
    relations are one table for both."""
    rng = np.random.default_rng(4)
    n = 400
    params = parameter_matrix(n)
    for name in ("t1_fraction", "t2_fraction", "theta_min_ao", "theta_max_mi", "d_sinus_ao",
                 "d_base_po", "lv_es", "heart_period"):
        params[INDEX[name]] *= rng.uniform(0.3, 1.7, n)
    params[INDEX["c_sat"], :10] = -1.0
    valid = valid_members(params)
    accepted = []
    for column in params.T:
        try:
            check_vector(column)
            accepted.append(True)
        except InputError:
            accepted.append(False)
    assert 0 < valid.sum() < n
    assert valid.tolist() == accepted


@pytest.mark.parametrize("relation", RELATIONS, ids=lambda r: r.name)
def test_check_members_names_a_broken_relation(relation):
    params = parameter_matrix(4)
    other = params[INDEX[relation.other], 2]
    params[INDEX[relation.name], 2] = other * (1.01 if relation.below else 0.99)
    assert not valid_members(params)[2]
    with pytest.raises(InputError) as error:
        check_members(params)
    assert error.value.field == relation.name


def test_the_timing_law_flags_what_it_cannot_place_unless_set_fixes_it():
    timing = load_spec().timing
    periods = {"heart_period": np.array([1.0, 0.8, 0.2])}
    male = np.array([True, False, True])
    params = parameter_matrix(3, periods)
    law = apply_timing_law(params, timing, male)
    assert np.array_equal(params[INDEX["t1_fraction"]], law.t1)
    assert np.array_equal(params[INDEX["t2_fraction"]], law.t2)
    assert law.outside.tolist() == [False, False, True]  # 300 beats/min: T1 before the beat
    worst, text = law.failure(params[INDEX["heart_period"]])
    assert worst == 2 and "300 beats/min" in text
    fixed = parameter_matrix(3, periods, {"t1_fraction": 0.01})
    law = apply_timing_law(fixed, timing, male, sets={"t1_fraction": 0.01})
    assert np.all(fixed[INDEX["t1_fraction"]] == 0.01) and not law.outside.any()
    assert np.array_equal(fixed[INDEX["t2_fraction"]], law.t2)


def test_one_area_to_angle_law_for_one_member_and_for_many():
    params = parameter_matrix(5, {"d_base_ao": np.linspace(19.0, 27.0, 5)})
    area = 0.9
    open_to_area(params, area, "area")
    for j, column in enumerate(params.T):
        vector = column.copy()
        set_aortic_opening(vector, area)
        assert vector[INDEX["ar_max_ao"]] == column[INDEX["ar_max_ao"]]
        assert vector[INDEX["theta_max_ao"]] == column[INDEX["theta_max_ao"]]
        opened = base_area_cm2(column[INDEX["d_base_ao"]]) * column[INDEX["ar_max_ao"]]
        assert opened == pytest.approx(area, rel=1e-12)
        # the stop angle opens the leaflets to the same ratio (eq. ar_theta, inverted)
        assert area_ratio_of_angle(column[INDEX["theta_max_ao"]],
                                   column[INDEX["theta_reference"]]) == pytest.approx(
            column[INDEX["ar_max_ao"]], rel=1e-12)


def test_a_case_opens_every_member_as_the_paper_table():
    params = parameter_matrix(3)
    set_case_opening(params, 4)
    _, _, ar_max, theta_max = CASES[4]
    assert np.all(params[INDEX["ar_max_ao"]] == ar_max)
    assert np.all(params[INDEX["theta_max_ao"]] == theta_max)
    with pytest.raises(InputError, match="case"):
        set_case_opening(params, 6)


def test_an_area_beyond_an_annulus_or_the_range_is_refused_by_name():
    params = parameter_matrix(2, {"d_base_ao": np.array([27.0, 18.0])})
    smallest = base_area_cm2(18.0)
    with pytest.raises(InputError) as error:
        open_to_area(params, smallest * 1.01, "areas")
    assert error.value.field == "areas" and "18.0 mm" in str(error.value)
    for bad in (5.5, 0.0, -1.0, math.nan):
        with pytest.raises(InputError, match=r"\(0, 5\] cm2"):
            check_opening_area(bad, "area")
    assert check_opening_area(5.0, "area") == 5.0
    assert check_opening_area(1e-3, "area") == 1e-3


def test_an_opening_ratio_sets_both_the_orifice_and_the_leaflet_stop():
    params = parameter_matrix(2, {"theta_reference": np.array([75.0, 70.0])})
    set_opening_ratio(params, np.array([1.0, 1.0]))
    assert np.all(params[INDEX["ar_max_ao"]] == 1.0)
    assert params[INDEX["theta_max_ao"]] == pytest.approx([75.0, 70.0], abs=1e-9)
