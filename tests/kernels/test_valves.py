"""Valve laws: M1, M2 and M3 against hand computations from the paper's formulas."""

import math

import numpy as np
import pytest

from popsim.kernels import layout as L
from popsim.kernels.colebrook import friction_factor
from popsim.kernels.constants import member_constants_py
from popsim.kernels.rhs import update_leaflet_geometry
from popsim.kernels.valves import (
    PASCAL_PER_MMHG, area_ratio, bidirectional_orifice_flow, contraction_loss, expansion_loss,
    friction_length, nozzle_flow, orifice_flow,
)
from popsim.model.cases import angle_of_area_ratio, area_ratio_of_angle, patient_vector

NORM = 1.0 / (1.0 - math.cos(math.radians(75.0))) ** 2


def m3_geometry(valve, theta_deg):
    """Cache row of valve ``valve`` at ``theta_deg`` under M3 for the paper's patient."""
    c = member_constants_py(patient_vector(1), L.M3)
    cache = np.full((4, L.N_CACHE), np.nan)
    update_leaflet_geometry(valve, math.radians(theta_deg), L.M3, c, cache)
    return c, cache[valve]


def test_area_ratio_is_one_at_the_healthy_opening_and_inverts():
    assert area_ratio(math.radians(75.0), NORM) == pytest.approx(1.0, rel=1e-14)
    for ar in (0.0899, 0.1333, 0.222, 0.333):
        assert area_ratio_of_angle(angle_of_area_ratio(ar)) == pytest.approx(ar, rel=1e-12)


def test_case_angles_give_the_table_area_ratios(paper_tables):
    # Table cases lists both theta_max (for M2, M3) and Ar_max (for M1). They agree within
    # 0.5%, except case 5: 38.8 deg gives Ar 0.0886, 1.4% below the printed 0.0899 (more than
    # the 0.05 deg rounding of the angle explains; the paper does not say which came first).
    for case, _, _, ar_max, theta_max in paper_tables["stenosis_cases"]["rows"]:
        tolerance = 0.015 if case == 5 else 0.005
        assert area_ratio_of_angle(theta_max) == pytest.approx(ar_max, rel=tolerance), case


def test_m1_is_a_diode_orifice():
    assert orifice_flow(350.0, 1.0, 4.0) == pytest.approx(700.0)
    assert orifice_flow(350.0, 1.0, -4.0) == 0.0
    assert orifice_flow(350.0, 0.222, 0.0) == 0.0


def test_m2_orifice_flows_both_ways():
    assert bidirectional_orifice_flow(400.0, 0.5, 9.0) == pytest.approx(600.0)
    assert bidirectional_orifice_flow(400.0, 0.5, -9.0) == pytest.approx(-600.0)


def test_total_loss_of_a_fully_open_aortic_valve():
    # theta = 75 deg: beta = 1, so K_c = 0 and K_t = K_se + f H / d_base (MODEL.md, issue)
    _, row = m3_geometry(L.AO, 75.0)
    h, d, d_sinus = 17.5e-3, 24.7e-3, 30.4e-3
    k_se = (1 - (d / d_sinus) ** 2) ** 2
    assert row[L.CACHE_K_CONTRACTION] == pytest.approx(0.0, abs=1e-15)
    assert row[L.CACHE_K_EXPANSION] == pytest.approx(k_se, rel=1e-13)
    assert row[L.CACHE_FRICTION_LENGTH] == pytest.approx(h / d, rel=1e-13)
    for f in (0.01, 0.03):
        k_t = row[L.CACHE_K_GEOMETRIC] + f * row[L.CACHE_FRICTION_LENGTH]
        assert k_t == pytest.approx(k_se + f * h / d, rel=1e-13)


def test_loss_terms_of_a_stenosed_aortic_valve_by_hand():
    theta = 43.2
    _, row = m3_geometry(L.AO, theta)
    ar = ((1 - math.cos(math.radians(theta))) / (1 - math.cos(math.radians(75)))) ** 2
    beta = math.sqrt(ar)
    alpha = 90.0 - theta  # degrees
    lam = 1 + 0.622 * (alpha / 180) ** 0.8 * (1 - 0.215 * beta**2 - 0.785 * beta**5)
    k_c = 0.0696 * math.sin(math.radians(alpha)) * (1 - beta**5) * lam**2 + (lam - 1) ** 2
    d = 24.7e-3
    d_vc = d * beta
    fric = (1 - beta**4) / (8 * math.sin(math.radians(alpha) / 2)) \
        + beta**4 * 17.5e-3 / (0.5 * (d + d_vc))
    k_se = (1 - (d_vc / 30.4e-3) ** 2) ** 2
    assert row[L.CACHE_AREA_RATIO] == pytest.approx(ar, rel=1e-13)
    assert row[L.CACHE_D_VC] == pytest.approx(d_vc, rel=1e-13)
    assert row[L.CACHE_K_CONTRACTION] == pytest.approx(k_c, rel=1e-12)
    assert row[L.CACHE_FRICTION_LENGTH] == pytest.approx(fric, rel=1e-12)
    assert row[L.CACHE_K_EXPANSION] == pytest.approx(k_se, rel=1e-12)
    assert contraction_loss(math.radians(alpha), beta) == pytest.approx(k_c, rel=1e-12)
    assert friction_length(math.radians(alpha), beta, 17.5e-3, d, d_vc) == pytest.approx(fric)
    assert expansion_loss(d_vc, 30.4e-3) == pytest.approx(k_se)


def test_atrioventricular_total_loss_is_friction_plus_one():
    _, row = m3_geometry(L.MI, 60.0)
    assert row[L.CACHE_K_GEOMETRIC] == 1.0


def test_nozzle_flow_satisfies_the_loss_equation():
    # dP = K_t rho v^2 / 2 with v = Q / (A_base Ar) and K_t at the solved Reynolds number
    c, row = m3_geometry(L.AO, 49.4)
    rho, mu = 995.0, 0.0035
    for dp in (0.01, 1.0, 40.0):
        q, re, _, _ = nozzle_flow(dp, row[L.CACHE_D_VC], row[L.CACHE_K_GEOMETRIC],
                                  row[L.CACHE_FRICTION_LENGTH], c[L.REYNOLDS_TARGET_COEFF],
                                  c[L.FLOW_PER_REYNOLDS], 0.0, 0.0)
        v = q * 1e-6 / (c[L.AREA_BASE_AO] * row[L.CACHE_AREA_RATIO])
        assert re == pytest.approx(rho * v * row[L.CACHE_D_VC] / mu, rel=1e-12)
        k_t = row[L.CACHE_K_GEOMETRIC] + friction_factor(re) * row[L.CACHE_FRICTION_LENGTH]
        assert k_t * rho * v**2 / 2 == pytest.approx(dp * PASCAL_PER_MMHG, rel=1e-10)


@pytest.mark.parametrize("valve, theta", [(L.AO, 75.0), (L.AO, 38.8), (L.MI, 75.0),
                                          (L.PO, 20.0), (L.TI, 5.0)])
def test_nozzle_flow_rises_strictly_with_pressure_and_vanishes_with_it(valve, theta):
    c, row = m3_geometry(valve, theta)
    dps = np.concatenate([-np.logspace(2, -8, 60), [0.0], np.logspace(-8, 2, 60)])
    flows = []
    x, log_q = 0.0, 0.0
    for dp in dps:  # warm-started from the previous solution, as in the right-hand side
        q, _, x, log_q = nozzle_flow(dp, row[L.CACHE_D_VC], row[L.CACHE_K_GEOMETRIC],
                                     row[L.CACHE_FRICTION_LENGTH], c[L.REYNOLDS_TARGET_COEFF],
                                     c[L.FLOW_PER_REYNOLDS], x, log_q)
        flows.append(q)
    flows = np.array(flows)
    assert np.all(np.diff(flows) > 0)
    assert flows[60] == 0.0
    # near zero the laminar branch makes the flow linear in dP: ten times less dP, ten times
    # less flow, down to 1e-8 mmHg
    assert flows[61] / flows[62] == pytest.approx(10 ** (-10 / 59), rel=1e-3)
    assert flows[59] == pytest.approx(-flows[61], rel=1e-12)


def test_leaflet_inertia_and_gain_by_hand():
    c = member_constants_py(patient_vector(1), L.M3)
    d, h, t = 24.7e-3, 17.5e-3, 0.61e-3
    m = math.pi * d * h * t * 1060.0
    inertia = m / 12 * (h**2 - t**2) + m * (h / 2) ** 2
    gain = (400 / 3) * (math.pi * d**2 / 4) * (h / 2) / inertia
    assert c[L.LEAFLET_GAIN_AO] == pytest.approx(gain, rel=1e-13)
    assert c[L.LEAFLET_GAIN_AO] == pytest.approx(6238, rel=1e-3)
    assert member_constants_py(patient_vector(1), L.M2)[L.LEAFLET_GAIN_AO] == 5500.0
