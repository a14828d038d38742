"""The jump to the limit cycle: minimal polynomial extrapolation over the last beat starts
(MODEL.md, Numerics; docs/performance.md). The beat loop (kernels/integrate.py) calls it once
enough beat starts are kept and the beat-to-beat change is still well above the tolerance."""

from popsim.kernels import layout as L
from popsim.kernels.jit import hot_kernel

EXTRAPOLATION_MODES = 2  # slow modes of the beat map that the jump to the cycle removes
EXTRAPOLATION_MAX_RESIDUAL = 0.5
EXTRAPOLATION_MAX_JUMP = 20.0
# Jump only while the last beat-to-beat change exceeds this many steady_tol: a jump costs two
# beats before the next verdict, and from a change of 2 tol the slow modes (0.57 to 0.7 per
# beat) get below tol in about two beats anyway (docs/performance.md).
EXTRAPOLATION_MIN_CHANGE = 2.0


@hot_kernel
def record_beat_start(y, history, n_history):
    """Keep the circulation states at the last history.shape[0] beat starts; returns how many
    are kept."""
    n_rows = history.shape[0]
    if n_history == n_rows:
        for r in range(n_rows - 1):
            for j in range(L.N_CIRCULATION_STATES):
                history[r, j] = history[r + 1, j]
        n_history = n_rows - 1
    for j in range(L.N_CIRCULATION_STATES):
        history[n_history, j] = y[j]
    return n_history + 1


@hot_kernel
def solve_small(gram, rhs, n):
    """Solve gram[:n, :n] x = rhs[:n] in place (Gaussian elimination with partial pivoting,
    n <= EXTRAPOLATION_MODES); returns False when the matrix is singular to working precision."""
    for col in range(n):
        pivot = col
        for r in range(col + 1, n):
            if abs(gram[r, col]) > abs(gram[pivot, col]):
                pivot = r
        if not abs(gram[pivot, col]) > 1e-14 * abs(gram[0, 0]):
            return False
        if pivot != col:
            for j in range(n):
                gram[col, j], gram[pivot, j] = gram[pivot, j], gram[col, j]
            rhs[col], rhs[pivot] = rhs[pivot], rhs[col]
        for r in range(col + 1, n):
            f = gram[r, col] / gram[col, col]
            for j in range(col, n):
                gram[r, j] -= f * gram[col, j]
            rhs[r] -= f * rhs[col]
    for col in range(n - 1, -1, -1):
        s = rhs[col]
        for j in range(col + 1, n):
            s -= gram[col, j] * rhs[j]
        rhs[col] = s / gram[col, col]
    return True


@hot_kernel
def extrapolate_to_cycle(history, gram, coefficients, y):
    """Jump the beat-start state to the limit cycle by minimal polynomial extrapolation (MPE;
    Cabay & Jackson 1976, Sidi 2017) over the last m + 2 = history.shape[0] beat starts s_0..s_m+1.

    Near the cycle the beat map is linear, s_k+1 - s* = M (s_k - s*); its slow eigenvalues
    (on the severe M3 nominal patient a complex pair of modulus 0.57, then 0.15) set how many
    beats the start needs. With differences u_j = s_j+1 - s_j, the coefficients c (c_m = 1)
    minimising |sum_j c_j u_j| annihilate the m slowest modes, and s* = sum_j g_j s_j+1 with
    g = c / sum(c). The differences are in the states' own units (mL, mmHg, mL/s), so the
    large venous volumes and pressures that carry the slow modes weigh most. The weights sum
    to one, so the jump keeps the blood volume. The jump is taken only where the fit explains
    the differences (residual below EXTRAPOLATION_MAX_RESIDUAL of |u_m|) and moves the state by
    at most EXTRAPOLATION_MAX_JUMP |u_m|; returns whether it was taken. y's circulation
    states must hold the last start, s_m+1 (they are written in place and restored on a
    refusal)."""
    m = history.shape[0] - 2
    n = L.N_CIRCULATION_STATES
    for i in range(m + 1):
        for j in range(i, m + 1):
            s = 0.0
            for q in range(n):
                s += (history[i + 1, q] - history[i, q]) * (history[j + 1, q] - history[j, q])
            gram[i, j] = s
            gram[j, i] = s
    last = gram[m, m]
    if not last > 0.0:
        return False
    for i in range(m):
        coefficients[i] = -gram[i, m]
    if not solve_small(gram, coefficients, m):
        return False
    coefficients[m] = 1.0
    total = 0.0
    for i in range(m + 1):
        total += coefficients[i]
    if not abs(total) > 1e-12:
        return False
    # the fit's residual |sum_j c_j u_j|^2 and the jump from the last start, both against |u_m|
    residual = 0.0
    jump = 0.0
    for q in range(n):
        r = 0.0
        target = 0.0
        for i in range(m + 1):
            r += coefficients[i] * (history[i + 1, q] - history[i, q])
            target += coefficients[i] * history[i + 1, q]
        residual += r * r
        y[q] = target / total
        d = y[q] - history[m + 1, q]
        jump += d * d
    if not (residual <= EXTRAPOLATION_MAX_RESIDUAL ** 2 * last
            and jump <= EXTRAPOLATION_MAX_JUMP ** 2 * last):
        for q in range(n):
            y[q] = history[m + 1, q]  # the last start, which y held
        return False
    return True
