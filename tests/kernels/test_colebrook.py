"""Friction factor and the valve-3 Reynolds solve against high-precision solutions."""

import math

import mpmath
import pytest

from popsim.kernels.colebrook import (
    REYNOLDS_LAMINAR_LIMIT, X_LAMINAR_LIMIT, colebrook_friction_factor, colebrook_reynolds,
    friction_factor, solve_reynolds,
)

mpmath.mp.dps = 40


def colebrook_exact(re):
    """Smooth Colebrook-White solved to 40 digits."""
    re = mpmath.mpf(re)
    g = lambda x: x + 2 * mpmath.log10(mpmath.mpf("2.51") * x / re)  # noqa: E731
    x = mpmath.findroot(g, 8)
    return 1 / x**2


@pytest.mark.parametrize("re", [1.1e3, 4e3, 2.3e4, 1e5, 1e6, 1e7])
def test_colebrook_against_high_precision(re):
    assert colebrook_friction_factor(re) == pytest.approx(float(colebrook_exact(re)), rel=1e-13)


def test_explicit_inverse_of_colebrook():
    for x in (4.5, 6.0, 8.0, 11.0):
        re = colebrook_reynolds(x)
        assert 1.0 / math.sqrt(colebrook_friction_factor(re)) == pytest.approx(x, rel=1e-13)


def test_laminar_and_turbulent_laws_meet_at_the_limit():
    assert REYNOLDS_LAMINAR_LIMIT == pytest.approx(1035.2, abs=0.1)  # MODEL.md: Re* ~ 1035.2
    assert 64.0 / REYNOLDS_LAMINAR_LIMIT == pytest.approx(
        float(colebrook_exact(REYNOLDS_LAMINAR_LIMIT)), rel=1e-12)
    assert X_LAMINAR_LIMIT ** 2 * 64 == pytest.approx(REYNOLDS_LAMINAR_LIMIT, rel=1e-14)
    below = friction_factor(REYNOLDS_LAMINAR_LIMIT * (1 - 1e-9))
    above = friction_factor(REYNOLDS_LAMINAR_LIMIT * (1 + 1e-9))
    assert below == pytest.approx(above, rel=1e-8)


def reynolds_exact(k, length, target):
    """Re solving (k + f(Re) L) Re^2 = target with f = 64/Re below Re*, Colebrook above."""
    k, length, target = map(mpmath.mpf, (k, length, target))

    def f_of(re):
        if re < REYNOLDS_LAMINAR_LIMIT:
            return 64 / re
        return colebrook_exact(re)

    residual = lambda re: (k + f_of(re) * length) * re**2 - target  # noqa: E731
    lo, hi = mpmath.mpf("1e-30"), mpmath.mpf("1e9")
    for _ in range(300):  # bisection: the left side is increasing in Re
        mid = (lo + hi) / 2
        if residual(mid) > 0:
            hi = mid
        else:
            lo = mid
    return (lo + hi) / 2


@pytest.mark.parametrize("k, length", [(0.1155, 0.7085), (1.0, 0.75), (0.02, 3.1)])
@pytest.mark.parametrize("target", [1e-3, 1e2, 5e5, 1.2e6, 6.6e7, 3e9])
@pytest.mark.parametrize("x_guess", [0.0, 5.0, 12.0])
def test_reynolds_solve_against_high_precision(k, length, target, x_guess):
    log_q_guess = math.log(k * x_guess**2 + length)
    re, x, _ = solve_reynolds(k, length, target, x_guess, log_q_guess)
    assert re == pytest.approx(float(reynolds_exact(k, length, target)), rel=1e-11)
    assert (k + length / x**2) * re**2 == pytest.approx(target, rel=1e-11)


@pytest.mark.parametrize("relative_change", [1e-8, 1e-6, 1e-4])
def test_warm_started_chain_stays_exact(relative_change):
    """The right-hand side's use: each call warm-started from the last, the target moving a
    little per call. Calls whose Newton step is small stop after it and carry ln q on by its
    series; neither the solution nor that ln q may drift over a member's worth of calls."""
    k, length = 0.1155, 0.7085
    target = 6.6e7
    x, log_q = 0.0, 0.0
    for i in range(100_000):
        target *= 1.0 + relative_change * math.cos(i / 997.0)
        re, x, log_q = solve_reynolds(k, length, target, x, log_q)
        if i % 25_000 == 24_999:
            assert re == pytest.approx(float(reynolds_exact(k, length, target)), rel=1e-11)
    assert log_q == pytest.approx(math.log(k * x * x + length), abs=1e-12)
