"""The jump to the limit cycle (kernels/cycle.py, extrapolate_to_cycle): minimal polynomial
extrapolation over beat starts, on linear beat maps whose fixed point is known."""

import numpy as np
import pytest

from popsim.kernels import layout as L
from popsim.kernels.cycle import EXTRAPOLATION_MODES, extrapolate_to_cycle

N = L.N_CIRCULATION_STATES


def beat_starts(map_matrix, fixed_point, first, count):
    """s_k+1 - s* = M (s_k - s*), k = 0 .. count - 1."""
    starts = [first]
    for _ in range(count - 1):
        starts.append(fixed_point + map_matrix @ (starts[-1] - fixed_point))
    return np.array(starts)


def slow_pair_map(rng, modulus=0.57, angle=0.6, extra=()):
    """A beat map whose slow part is a complex pair (as on the nominal severe M3 patient),
    plus real eigenvalues ``extra``; the rest contracts to zero in one beat."""
    block = np.zeros((N, N))
    block[0:2, 0:2] = modulus * np.array([[np.cos(angle), -np.sin(angle)],
                                          [np.sin(angle), np.cos(angle)]])
    for i, value in enumerate(extra):
        block[2 + i, 2 + i] = value
    basis = np.linalg.qr(rng.normal(size=(N, N)))[0]
    return basis @ block @ basis.T


def run(history):
    m = history.shape[0] - 2
    y = np.full(L.N_STATES, -1.0)
    y[:N] = history[-1]
    taken = extrapolate_to_cycle(np.ascontiguousarray(history), np.empty((m + 1, m + 1)),
                                 np.empty(m + 1), y)
    return taken, y


def test_two_modes_removes_a_complex_pair_exactly():
    rng = np.random.default_rng(1)
    fixed = rng.uniform(10, 100, N)
    first = fixed + rng.normal(scale=5.0, size=N)
    # the first beat wipes the fast modes; the history starts after it
    history = beat_starts(slow_pair_map(rng), fixed, first, 5)[1:]
    assert history.shape[0] == 2 + 2
    taken, y = run(history)
    assert taken
    error_before = np.abs(history[-1] - fixed).max()
    assert np.abs(y[:N] - fixed).max() < 1e-9 * error_before * 1e3
    assert np.all(y[N:] == -1.0)  # leaflet states are left as they are


def test_one_mode_cannot_remove_the_pair_that_two_modes_do():
    rng = np.random.default_rng(2)
    fixed = rng.uniform(10, 100, N)
    history = beat_starts(slow_pair_map(rng), fixed, fixed + rng.normal(size=N), 5)[1:]
    errors = {}
    for m in (1, 2):
        taken, y = run(history[-(m + 2):])
        errors[m] = np.abs(y[:N] - fixed).max() if taken else np.abs(history[-1] - fixed).max()
    assert errors[2] < 1e-6 * errors[1]


def test_jump_keeps_every_linear_invariant_of_the_history():
    """The weights sum to one, so a quantity the beats conserve (the blood volume) is kept,
    also where the fit is not exact (a third, faster mode that two modes leave over)."""
    rng = np.random.default_rng(3)
    fixed = rng.uniform(10, 100, N)
    weights = rng.uniform(0.5, 2.0, N)
    # modes orthogonal to the weights: w . s is the same at every beat start
    basis = np.linalg.qr(np.column_stack([weights, rng.normal(size=(N, N - 1))]))[0]
    block = np.zeros((N, N))
    block[1:3, 1:3] = 0.57 * np.array([[np.cos(0.6), -np.sin(0.6)], [np.sin(0.6), np.cos(0.6)]])
    block[3, 3] = 0.1
    map_matrix = basis @ block @ basis.T
    first = fixed + basis[:, 1:4] @ rng.normal(size=3)
    history = beat_starts(map_matrix, fixed, first, 5)[1:]
    taken, y = run(history)
    assert taken
    assert np.abs(y[:N] - fixed).max() < 0.1 * np.abs(history[-1] - fixed).max()
    assert weights @ y[:N] == pytest.approx(weights @ history[-1], rel=1e-13)


def test_no_jump_where_a_start_transient_leaves_more_modes_than_the_fit_has():
    """Why the kernel leaves the start (and a jumped state) out of the history: the first
    beat also clears the fast modes, and the differences then span more directions than
    EXTRAPOLATION_MODES can annihilate."""
    rng = np.random.default_rng(5)
    fixed = rng.uniform(10, 100, N)
    map_matrix = slow_pair_map(rng)  # fast modes vanish in one beat
    history = beat_starts(map_matrix, fixed, fixed + rng.normal(scale=5.0, size=N),
                          EXTRAPOLATION_MODES + 3)
    assert not run(history[:-1])[0]      # from the start: rejected
    taken, y = run(history[1:])          # from the end of the first beat: exact
    assert taken and np.abs(y[:N] - fixed).max() < 1e-8


def test_no_jump_where_the_beats_show_no_linear_convergence():
    rng = np.random.default_rng(4)
    history = rng.normal(size=(EXTRAPOLATION_MODES + 2, N))  # noise: no mode explains it
    taken, y = run(history)
    assert not taken
    np.testing.assert_array_equal(y[:N], history[-1])


def test_no_jump_from_identical_starts():
    history = np.tile(np.linspace(1, 2, N), (EXTRAPOLATION_MODES + 2, 1))
    taken, y = run(history)
    assert not taken
    np.testing.assert_array_equal(y[:N], history[-1])
