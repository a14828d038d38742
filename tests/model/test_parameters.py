"""Parameters as data: every input has a value, unit, source and range, in the kernels' order."""

import math

import numpy as np
import pytest

from popsim.kernels import layout
from popsim.errors import InputError
from popsim.model.cases import CASES, patient_vector, set_aortic_opening
from popsim.model.parameters import (
    PARAMETER_INDEX, PARAMETER_TABLE, PARAMETERS, check_vector, default_vector,
)


def test_table_order_is_the_kernel_index():
    assert len(PARAMETER_TABLE) == layout.N_PARAMS
    for i, param in enumerate(PARAMETER_TABLE):
        assert getattr(layout, param.name.upper()) == i, param.name


def test_every_parameter_has_unit_source_and_a_valid_default():
    for param in PARAMETER_TABLE:
        assert param.unit and param.source and param.description, param.name
        param.check(param.value)


def test_values_of_the_paper(paper_tables):
    v = default_vector()
    expected = {"lv_es": 2.5, "rv_es": 1.15, "r_sar": 0.5, "c_svn": 22.0, "l_ps": 5.2e-5,
                "d_base_ao": 24.7, "h_cusp_mi": 19.17, "t_cusp_po": 0.4, "d_sinus_po": 30.6,
                "blood_viscosity": 0.0035, "v_lv_start": 800.0, "cq_mi": 400.0, "kp_ti": 5500.0,
                "la_emax": 0.25, "la_emin": 0.15}
    for name, value in expected.items():
        assert v[PARAMETER_INDEX[name]] == value, name
    printed = default_vector("as_printed")
    assert printed[PARAMETER_INDEX["la_emin"]] == printed[PARAMETER_INDEX["la_emax"]] == 0.25
    assert printed[PARAMETER_INDEX["ra_emin"]] == printed[PARAMETER_INDEX["ra_emax"]] == 0.15


def test_cases_set_both_the_m1_ratio_and_the_stop_angle():
    for case, (_, _, ar_max, theta_max) in CASES.items():
        v = patient_vector(case)
        assert v[PARAMETER_INDEX["ar_max_ao"]] == ar_max
        assert v[PARAMETER_INDEX["theta_max_ao"]] == theta_max


def test_area_sets_the_opening():
    v = default_vector()
    set_aortic_opening(v, 1.0)
    a_base = math.pi * 2.47**2 / 4
    assert v[PARAMETER_INDEX["ar_max_ao"]] == pytest.approx(1.0 / a_base)
    theta = math.radians(v[PARAMETER_INDEX["theta_max_ao"]])
    ar = ((1 - math.cos(theta)) / (1 - math.cos(math.radians(75)))) ** 2
    assert ar == pytest.approx(1.0 / a_base, rel=1e-12)


@pytest.mark.parametrize("name, value", [("heart_period", 0.0), ("c_as", -1.0),
                                         ("theta_max_ao", 95.0), ("ar_max_ao", 1.5),
                                         ("lv_es", math.nan)])
def test_out_of_range_values_name_the_field(name, value):
    v = default_vector()
    v[PARAMETER_INDEX[name]] = value
    with pytest.raises(InputError) as err:
        check_vector(v)
    assert err.value.field == name and PARAMETERS[name].unit in str(err.value)


def test_relations_between_parameters_are_checked():
    v = default_vector()
    v[PARAMETER_INDEX["theta_min_po"]] = 80.0
    with pytest.raises(InputError, match="theta_min_po"):
        check_vector(v)
    with pytest.raises(InputError, match="area"):
        patient_vector(1, area_cm2=6.0)
    with pytest.raises(InputError, match="parameter_set"):
        default_vector("nope")
    assert np.all(np.isfinite(patient_vector(5)))
