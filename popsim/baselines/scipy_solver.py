"""scipy's solve_ivp on popsim's model: the path a Python user would take with popsim's physics.

The right-hand side is the kernels' own, compiled with Numba and called as a plain function of
(t, y); the leaflet stops are terminal events with restarts, and every beat end and activation
kink is a restart too. ``popsim bench`` compares popsim's kernel against it (scipy is not a
dependency of popsim: ``pip install scipy``).
"""

import numpy as np
from numba import njit

from popsim.baselines import BEATS
from popsim.kernels import layout as L
from popsim.kernels.constants import member_constants_py
from popsim.kernels.events import RELEASE_HYSTERESIS, initial_holds
from popsim.kernels.integrate import beat_breakpoints, initial_state
from popsim.kernels.rhs import rhs, valve_pressure_differences
from popsim.kernels.stepper import evaluate_rhs

STOP_OFFSET = 1e-12  # rad


@njit(cache=True)
def rhs_vector(t_local, y, p, c, held, valve_model, cache):
    """dy/dt at beat-local time t_local as a new array."""
    dydt = np.empty((1, L.N_STATES))
    aux = np.empty((1, L.N_AUX))
    rhs(t_local, y, dydt, aux, 0, p, c, held, valve_model, cache)
    return dydt[0]


@njit(cache=True)
def pressure_differences(t_local, y, p, c):
    """dP of AO, MI, PO, TI at beat-local time t_local [mmHg]."""
    aux = np.empty((1, L.N_AUX))
    valve_pressure_differences(t_local, y, p, c, aux, 0)
    return aux[0, L.AUX_DP:L.AUX_DP + L.N_VALVES].copy()


def member_start(vector, code):
    """(parameters, member constants, start state, holds, valve cache) of one member at the
    paper's start, its leaflets held where they start on a stop (as the kernels start)."""
    p = np.ascontiguousarray(vector)
    c = member_constants_py(p, code)
    y = np.empty(L.N_STATES)
    initial_state(p, c, y)
    held = np.zeros(L.N_VALVES, dtype=np.int64)
    cache = np.full((L.N_VALVES, L.N_CACHE), np.nan)
    cache[:, L.CACHE_X] = 0.0
    if L.HAS_LEAFLETS[code]:
        k = np.zeros((1, L.N_STATES))
        aux = np.zeros((1, L.N_AUX))
        evaluate_rhs(0.0, y, k, aux, 0, p, c, held, code, cache)
        initial_holds(y, aux, c, held)
    return p, c, y, held, cache


def leaflet_events(p, c, held, code):
    """solve_ivp's terminal events for the leaflets as they are held now, and what each
    means, (valve, "open" | "closed" | "release"): a free leaflet reaching a stop, a held one
    whose pressure difference turns against it."""
    events, meaning = [], []
    if not L.HAS_LEAFLETS[code]:
        return events, meaning
    for v in range(L.N_VALVES):
        i = L.THETA_AO + 2 * v
        if held[v] == L.FREE:
            for stop_index, direction, kind in ((L.STOP_OPEN_AO, 1, "open"),
                                                (L.STOP_CLOSED_AO, -1, "closed")):
                # detected a hair past the stop, so that a leaflet that starts on it (just
                # released) does not fire at once, again and again
                def g(t, s, i=i, stop=c[stop_index + v] + direction * STOP_OFFSET):
                    return s[i] - stop
                g.terminal, g.direction = True, direction
                events.append(g)
                meaning.append((v, kind))
        else:
            sign = 1.0 if held[v] == L.HELD_OPEN else -1.0

            def g(t, s, v=v, sign=sign):
                return sign * pressure_differences(t, s, p, c)[v] + RELEASE_HYSTERESIS
            g.terminal, g.direction = True, -1
            events.append(g)
            meaning.append((v, "release"))
    return events, meaning


def apply_leaflet_event(v, kind, t, y, p, c, held) -> None:
    """A leaflet event at time t, in place: a release frees the leaflet; an impact puts it on
    its stop at rest, held there while the pressure difference pushes it on."""
    if kind == "release":
        held[v] = L.FREE
        return
    i = L.THETA_AO + 2 * v
    y[i] = c[(L.STOP_OPEN_AO if kind == "open" else L.STOP_CLOSED_AO) + v]
    y[i + 1] = 0.0
    dp = pressure_differences(t, y, p, c)[v]
    pushes = dp >= -RELEASE_HYSTERESIS if kind == "open" else dp <= RELEASE_HYSTERESIS
    held[v] = (L.HELD_OPEN if kind == "open" else L.HELD_CLOSED) if pushes else L.FREE


def scipy_member(vector, code, method, rtol):
    """Ten beats with solve_ivp; returns (final state, evaluations, steps)."""
    from scipy.integrate import solve_ivp

    p, c, y, held, cache = member_start(vector, code)
    breakpoints = beat_breakpoints(p, c)
    evaluations = steps = 0

    def f(t, state):
        return rhs_vector(t, state, p, c, held, code, cache)

    for _ in range(BEATS):
        t0 = 0.0
        for t_break in breakpoints:
            while t0 < t_break:
                events, meaning = leaflet_events(p, c, held, code)
                sol = solve_ivp(f, (t0, t_break), y, method=method, rtol=rtol,
                                atol=rtol / 100, events=events or None)
                evaluations += sol.nfev
                steps += len(sol.t) - 1
                y = sol.y[:, -1].copy()
                t0 = float(sol.t[-1])
                if sol.status != 1:
                    t0 = t_break
                    continue
                fired = [j for j, times in enumerate(sol.t_events) if len(times)]
                apply_leaflet_event(*meaning[fired[0]], t0, y, p, c, held)
    return y, evaluations, steps
