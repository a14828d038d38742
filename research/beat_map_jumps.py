"""How near the cycle a jump after k beats lands: the beat map of default severe M3 members
followed one beat at a time from their fitted starts, and the jumps the kernel could take
judged against each member's own cycle (docs/performance.md, "Fewer beats: what was tried").

    python research/beat_map_jumps.py [--n 600] [--beats 14] [--seed 1]

Prints, for each way to jump, the median and 90th percentile of the jumped state's RMS
relative error (states scaled by the cohort's median magnitude) against the state after
--beats beats, beside the plain beat's error at the same beat:

- minimal polynomial extrapolation (kernels/cycle.py) over several windows of beat starts,
  with and without the start itself;
- one population map for all members: (I - M)^-1 of the beat map's differences fitted on a
  quarter of the members, whole or restricted to its leading directions.
"""

from __future__ import annotations

import argparse

import numpy as np

from popsim.kernels import layout as L
from popsim.solver import run_cohort
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.starts import build_members


def beat_starts(n: int, beats: int, seed: int) -> np.ndarray:
    """States at beat starts [beat, member, circulation state], one kernel call per beat."""
    request = CohortRequest(n=n, grade="severe", seed=seed)
    members = build_members(request)
    state = members.starts.copy()
    starts = [state[:, :L.N_CIRCULATION_STATES].copy()]
    for _ in range(beats):
        out = run_cohort(members.params, request.valve_code, request.settings, 1, 1, 0.0,
                         state)
        state = out["ends"].copy()
        starts.append(state[:, :L.N_CIRCULATION_STATES].copy())
    return np.array(starts)


def mpe(window: np.ndarray) -> np.ndarray:
    """Minimal polynomial extrapolation over beat starts window[m + 2, state]."""
    u = window[1:] - window[:-1]
    m = window.shape[0] - 2
    gram = u @ u.T
    c = np.append(np.linalg.solve(gram[:m, :m], -gram[:m, m]) if m else np.zeros(0), 1.0)
    return (c @ window[1:]) / c.sum()


def population_jump(scaled: np.ndarray, learn: np.ndarray, rank: int | None) -> np.ndarray:
    """G with s* ~ s_k+1 + G u_k for every member: the beat map's differences u_k+1 = M u_k
    fitted on the learning members over beats 1-6, in its leading ``rank`` directions (all
    where None)."""
    u = scaled[1:] - scaled[:-1]
    rows = u[1:7, learn].reshape(-1, u.shape[2])
    basis = np.linalg.svd(rows, full_matrices=False)[2][:rank].T if rank else \
        np.eye(u.shape[2])
    a = u[1:7, learn] @ basis
    fit = np.linalg.lstsq(a[:-1].reshape(-1, basis.shape[1]),
                          a[1:].reshape(-1, basis.shape[1]), rcond=None)[0].T
    return basis @ fit @ np.linalg.inv(np.eye(basis.shape[1]) - fit) @ basis.T


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=600)
    parser.add_argument("--beats", type=int, default=14)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    starts = beat_starts(args.n, args.beats, args.seed)
    cycle = starts[-1]
    scale = np.median(np.abs(cycle), axis=0)
    scaled = starts / scale

    def error(states: np.ndarray) -> np.ndarray:
        return np.sqrt((((states - cycle) / scale) ** 2).mean(axis=1))

    def line(label: str, at_beat: int, jumped: np.ndarray) -> None:
        e = error(jumped)
        print(f"{label:44s} after beat {at_beat}: median {np.median(e):.1e}, "
              f"p90 {np.quantile(e, 0.9):.1e}; plain beat {np.median(error(starts[at_beat])):.1e}")

    print("plain beats, median error:", ", ".join(
        f"{k}: {np.median(error(starts[k])):.1e}" for k in range(0, 8)))
    for first, modes in ((1, 2), (0, 2), (1, 1), (0, 1), (0, 3), (2, 1), (1, 3), (2, 2)):
        last = first + modes + 1
        jumped = np.array([mpe(starts[first:last + 1, i]) for i in range(args.n)])
        line(f"MPE, {modes} modes, starts {first}..{last}", last, jumped)
    learn = np.arange(args.n) < args.n // 4
    for rank in (None, 1, 2, 3):
        jump = population_jump(scaled, learn, rank)
        for k in (0, 1, 2):
            jumped = (scaled[k + 1] + (jump @ (scaled[k + 1] - scaled[k]).T).T) * scale
            line(f"population map, rank {rank or 'all'}", k + 1, jumped)


if __name__ == "__main__":
    main()
