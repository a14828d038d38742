"""The step-size controller: 0.9 err^(-1/(q+1)), clipped, with no growth right after a
rejection."""

import pytest

from kernels.stepper import MAX_GROWTH, MAX_SHRINK, SAFETY, controller_factor, step_factor


@pytest.mark.parametrize("order", [2, 3, 4, 5])
@pytest.mark.parametrize("err", [1e-6, 0.03, 0.5, 1.0, 2.0, 40.0])
def test_controller_factor_is_the_inverse_root_of_the_error(order, err):
    assert controller_factor(err, order) == pytest.approx(SAFETY * err ** (-1.0 / (order + 1)),
                                                          rel=1e-14)


def test_step_factor_is_clipped_and_does_not_grow_after_a_rejection():
    assert step_factor(1e-12, 4, False) == MAX_GROWTH
    assert step_factor(0.0, 4, False) == MAX_GROWTH
    assert step_factor(1e6, 4, False) == MAX_SHRINK
    assert step_factor(1e-12, 4, True) == 1.0
    assert step_factor(0.5, 4, False) == pytest.approx(SAFETY * 0.5 ** -0.2)
