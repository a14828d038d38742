"""The main job's cost at several commits, interleaved (ratios, not seconds: the machine is
shared and noisy). Every change to the kernels or the cohort driver runs it before it lands:

    python benchmarks/compare_commits.py HEAD WORKTREE --n 1000 --rounds 2

checks each commit out into a temporary git worktree (for the name WORKTREE, the installed
popsim: with ``pip install -e .`` the working tree, uncommitted changes included), compiles
its kernels once outside the timing, then runs
``popsim cohort --n N --grade severe --seed 1 --quiet`` at each commit in turn, ROUNDS times,
and prints per run the wall time, members per second, and per member the steps,
right-hand-side evaluations and beats, then each commit's median wall time over the first's.
The wall time of one member, kernels compiled, is printed first: the start-up (imports, the
definition, the file) that every run pays once.

Every commit simulates the same population: where a commit ships
cohorts/nominal_adult_aortic_stenosis.toml (the default before the fitted one), it is passed
as ``--spec``; before that file existed it was the default. Commits from before the package
layout of 6fefa4d run their top-level cli.py. ``--threads`` sets NUMBA_NUM_THREADS for all.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

REPOSITORY = Path(__file__).resolve().parents[1]
WORKTREE = "WORKTREE"
NOMINAL_DEFINITION = Path("cohorts/nominal_adult_aortic_stenosis.toml")
# Folders that the installed package maps into popsim (pyproject's package-dir); a bare
# checkout on PYTHONPATH needs them as links inside popsim/.
MAPPED_FOLDERS = ("kernels", "cohorts")


def git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(REPOSITORY), *args], check=True,
                          capture_output=True, text=True).stdout.strip()


@contextlib.contextmanager
def checkout(revision: str, folder: Path):
    """A tree of the commit (or the working tree itself) runnable from PYTHONPATH."""
    if revision == WORKTREE:
        yield None  # the installed popsim: pip install -e . makes it the working tree
        return
    tree = folder / revision.replace("/", "_")
    git("worktree", "add", "--detach", "--quiet", str(tree), revision)
    try:
        yield _linked(tree, tree)
    finally:
        git("worktree", "remove", "--force", str(tree))


def _linked(source: Path, tree: Path) -> Path:
    """Links popsim/kernels and popsim/cohorts where the package maps them (after 6fefa4d)."""
    if (source / "popsim" / "__main__.py").exists():
        for name in MAPPED_FOLDERS:
            link = source / "popsim" / name
            if not link.exists() and (source / name).is_dir():
                link.symlink_to(Path("..") / name)
    return tree


def command(tree: Path | None, n: int, out: Path) -> list[str]:
    if tree is None or (tree / "popsim" / "__main__.py").exists():
        program = [sys.executable, "-m", "popsim"]
    else:
        program = [sys.executable, str(tree / "cli.py")]
    arguments = ["cohort", "--n", str(n), "--grade", "severe", "--seed", "1", "--quiet",
                 "--out", str(out)]
    definition = (tree or REPOSITORY) / NOMINAL_DEFINITION
    if definition.exists():
        arguments += ["--spec", str(definition)]
    return program + arguments


def run(tree: Path | None, n: int, out: Path, threads: int | None) -> float:
    environment = dict(os.environ)
    if tree is not None:
        environment["PYTHONPATH"] = str(tree.resolve())
    if threads:
        environment["NUMBA_NUM_THREADS"] = str(threads)
    out.unlink(missing_ok=True)  # the round before's: popsim replaces no result unasked
    start = time.perf_counter()
    subprocess.run(command(tree, n, out), check=True, env=environment, cwd=tree or REPOSITORY,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def per_member(out: Path) -> tuple[float, float, float]:
    table = pq.read_table(out)
    names = table.schema.names

    def mean(name: str) -> float:
        return float(table.column(name).to_numpy().mean()) if name in names else float("nan")

    return mean("steps"), mean("rhs_evaluations"), mean("n_beats")


def label(revision: str) -> str:
    if revision == WORKTREE:
        return revision
    return f"{revision} ({git('rev-parse', '--short', revision)})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("revisions", nargs="+", help=f"commits, or {WORKTREE}")
    parser.add_argument("--n", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    walls: dict[str, list[float]] = {r: [] for r in args.revisions}
    with tempfile.TemporaryDirectory() as scratch, contextlib.ExitStack() as stack:
        folder = Path(scratch)
        trees = {r: stack.enter_context(checkout(r, folder)) for r in args.revisions}
        for revision, tree in trees.items():
            compile_start = time.perf_counter()
            run(tree, 4, folder / "warm.parquet", args.threads)
            compiled = time.perf_counter() - compile_start
            startup = run(tree, 1, folder / "warm.parquet", args.threads)
            print(f"{label(revision)}: compiled (or loaded) in {compiled:.0f} s; one member "
                  f"with kernels compiled, start-up included: {startup:.1f} s", flush=True)
        print(f"{'commit':<24} {'wall s':>7} {'members/s':>9} {'steps':>7} {'RHS':>7} "
              f"{'beats':>5}")
        for r in range(args.rounds):
            for revision, tree in trees.items():
                out = folder / f"{r}-{revision.replace('/', '_')}.parquet"
                wall = run(tree, args.n, out, args.threads)
                walls[revision].append(wall)
                steps, rhs, beats = per_member(out)
                print(f"{label(revision):<24} {wall:7.1f} {args.n / wall:9.1f} {steps:7.0f} "
                      f"{rhs:7.0f} {beats:5.2f}", flush=True)
    first = statistics.median(walls[args.revisions[0]])
    for revision in args.revisions[1:]:
        ratio = statistics.median(walls[revision]) / first
        print(f"median wall time, {label(revision)} / {label(args.revisions[0])}: {ratio:.3f}")


if __name__ == "__main__":
    main()
