"""Heart chambers: time-varying elastance (paper section 2.1, Table heart_table_a).

Times are beat-local, t in [0, T]; the kernels restart the clock at every beat boundary.
"""

import math

from numba import njit

from popsim.kernels.jit import ERROR_MODEL

from popsim.kernels.layout import (
    ATRIAL_DELAY, HEART_PERIOD, LA_EMAX, LA_EMIN, LV_ED, LV_ES, RA_EMAX, RA_EMIN, RV_ED, RV_ES,
    T1, T2, TA,
)


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def ventricular_activation(t, t1, t2):
    """f_v(t), eq. heart_act_func_v [-]: 1 - cos(pi t/T1) on [0,T1), 1 + cos(pi (t-T1)/(T2-T1))
    on [T1,T2), 0 after."""
    if t < t1:
        return 1.0 - math.cos(math.pi * t / t1)
    if t < t2:
        return 1.0 + math.cos(math.pi * (t - t1) / (t2 - t1))
    return 0.0


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def atrial_activation(t, ta, period):
    """f_a(t), eq. heart_act_func_a [-]: 0 on [0,Ta), 1 - cos(2 pi (t-Ta)/(T-Ta)) on [Ta,T)."""
    if t < ta:
        return 0.0
    return 1.0 - math.cos(2.0 * math.pi * (t - ta) / (period - ta))


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def ventricular_elastance(e_systolic, e_diastolic, activation):
    """e(t) = Ed + (Es - Ed)/2 f_v(t), eq. heart_ventricle_elastance [mmHg/mL]."""
    return e_diastolic + 0.5 * (e_systolic - e_diastolic) * activation


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def atrial_elastance(e_max, e_min, activation):
    """e(t) = Emin + (Emax - Emin)/2 f_a(t - D), eq. heart_atrium_elastance [mmHg/mL]."""
    return e_min + 0.5 * (e_max - e_min) * activation


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def chamber_pressure(p0, elastance, volume, v0):
    """P = P0 + e(t) (V - V0), eq. heart_pressure [mmHg]."""
    return p0 + elastance * (volume - v0)


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def elastances(t, p, const):
    """(e_LA, e_LV, e_RA, e_RV) at beat-local time t [mmHg/mL]."""
    period = p[HEART_PERIOD]
    fv = ventricular_activation(t, const[T1], const[T2])
    ta_local = t - p[ATRIAL_DELAY]
    if ta_local < 0.0:
        ta_local += period
    fa = atrial_activation(ta_local, const[TA], period)
    return (
        atrial_elastance(p[LA_EMAX], p[LA_EMIN], fa),
        ventricular_elastance(p[LV_ES], p[LV_ED], fv),
        atrial_elastance(p[RA_EMAX], p[RA_EMIN], fa),
        ventricular_elastance(p[RV_ES], p[RV_ED], fv),
    )
