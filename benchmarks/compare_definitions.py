"""The main job's cost under two cohort definitions, interleaved (ratios, not seconds: the
machine is shared):

    python benchmarks/compare_definitions.py cohorts/nominal_adult_aortic_stenosis.toml \
        cohorts/adult_aortic_stenosis.toml --n 1000 --rounds 2

runs ``popsim cohort --n N --grade severe --seed 1 --quiet --spec DEFINITION`` for each
definition in turn, ROUNDS times (kernels compiled first, outside the timing), and prints per
run the wall time, members per second, steps, right-hand-side evaluations and beats per member,
then the ratio of the second definition's median wall time to the first's.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import popsim


def run(spec: str, n: int, out: Path) -> float:
    out.unlink(missing_ok=True)  # the round before's: popsim replaces no result unasked
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "popsim", "cohort", "--n", str(n), "--grade",
                    "severe", "--seed", "1", "--quiet", "--spec", spec, "--out", str(out)],
                   check=True)
    return time.perf_counter() - start


def per_member(out: Path) -> tuple[float, float, float]:
    frame = popsim.read(out)
    return frame.steps.mean(), frame.rhs_evaluations.mean(), frame.n_beats.mean()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first")
    parser.add_argument("second")
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    walls: dict[str, list[float]] = {args.first: [], args.second: []}
    with tempfile.TemporaryDirectory() as folder:
        run(args.first, 8, Path(folder) / "warm.parquet")  # compiles (or loads) the kernels
        print(f"{'definition':<48} {'wall s':>7} {'members/s':>9} {'steps':>7} {'RHS':>7} "
              f"{'beats':>5}")
        for r in range(args.rounds):
            for spec in (args.first, args.second):
                out = Path(folder) / f"{r}-{Path(spec).stem}.parquet"
                wall = run(spec, args.n, out)
                walls[spec].append(wall)
                steps, rhs, beats = per_member(out)
                print(f"{Path(spec).name:<48} {wall:7.1f} {args.n / wall:9.1f} {steps:7.0f} "
                      f"{rhs:7.0f} {beats:5.2f}", flush=True)
    ratio = statistics.median(walls[args.second]) / statistics.median(walls[args.first])
    print(f"median wall time, {Path(args.second).name} / {Path(args.first).name}: {ratio:.3f}")


if __name__ == "__main__":
    main()
