"""popsim calibrate definition as a run: its inputs checked before any work, each iteration's
definition and cohorts kept in OUT.iterations/ (so an interrupted run resumes), the fitted
definition written atomically, the progress and the summary in words. The numerics are
calibration/definition.py's."""

from __future__ import annotations

import json
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from popsim.calibration.definition import (
    Iteration, Stage, best_iteration, calibrate_definition, check_fit_names, fittable,
)
from popsim.calibration.observables import OBSERVABLE_INDEX
from popsim.calibration.population import minimum_members
from popsim.calibration.targets import TargetSet, load_targets
from popsim.calibration.toml_text import text_digest
from popsim.cohorts.grades import check_grade
from popsim.cohorts.spec import CohortSpec, parse_spec
from popsim.errors import InputError, PopsimWarning
from popsim.io.chunks import file_digest, parts_directory
from popsim.io.files import atomic_path, load_json
from popsim.io.guard import OutputLock, check_not_an_input, check_output_path, check_unlocked
from popsim.model.defaults import ACCEPT_SHARE
from popsim.solver import SolverSettings
from popsim.progress import Progress
from popsim.io.read import read
from popsim.virtual_cohort.run import run_to_parquet
from popsim.virtual_cohort.request import CohortRequest

MAX_ITERATIONS = 20


def fitting_targets(targets: TargetSet) -> TargetSet:
    """A targets file less what the definition is not fitted to (Observable.fits_definition:
    the gradient and jet velocity the model predicts, the area the grade sets)."""
    left_out = [t.observable for t in targets.targets
                if not OBSERVABLE_INDEX[t.observable].fits_definition]
    kept = targets.without(left_out)
    if not kept.targets:
        raise InputError("targets", "a file with targets the definition is fitted to (not "
                         "only " + ", ".join(left_out) + ")", targets.name)
    return kept


def iterations_folder(out: Path) -> Path:
    """Where a calibration writing ``out`` keeps its finished iterations."""
    return out.with_name(out.name + ".iterations")


SETTINGS_FILE = "settings.json"  # in OUT.iterations/: what the run began with


def check_iterations_folder(out: Path, resume: bool) -> None:
    """OUT.iterations/ free for a new run, a folder (not a file) for a resumed one."""
    folder = iterations_folder(out)
    if folder.exists() and not folder.is_dir():
        raise InputError("out", f"a path whose {folder.name} is free (it is a file)", str(out))
    if folder.exists() and not resume:
        raise InputError("out", f"a path whose {folder.name}/ does not exist yet (it holds "
                         "an earlier run: --resume continues it)", str(out))


def check_options(iterations: int, accept: float, members: int | None, seed: int) -> None:
    if not 1 <= iterations <= MAX_ITERATIONS:
        raise InputError("iterations", f"an integer in [1, {MAX_ITERATIONS}]", iterations)
    if not 0.0 < accept <= 1.0:
        raise InputError("accept", "a share in (0, 1]", accept)
    if members is not None and members < 1:
        raise InputError("members", "an integer >= 1", members)
    if not 0 <= seed < 2 ** 63 - MAX_ITERATIONS:
        raise InputError("seed", "an integer in [0, 2^63 - 20)", seed)


@dataclass(frozen=True)
class WideCohort:
    """One wide cohort file and the request that made it (its grade, valve, solver)."""
    path: Path
    frame: pd.DataFrame
    fingerprint: dict

    @classmethod
    def read(cls, path: Path) -> "WideCohort":
        frame = read(path, "results")
        about = frame.attrs.get("popsim", {})
        fingerprint = (about.get("request") or {}).get("fingerprint") \
            if isinstance(about.get("request"), dict) else None
        if not fingerprint or "cohort_definition" not in about:
            raise InputError("results", "a popsim cohort file (its request metadata is missing)",
                             str(path))
        if fingerprint.get("grade") is None:
            raise InputError("results", "a cohort of grades (not a paper case or a sweep)",
                             str(path))
        return cls(Path(path), frame, fingerprint)

    @property
    def definition(self) -> str:
        return self.frame.attrs["popsim"]["cohort_definition"]

    def request(self, spec: CohortSpec, n: int, seed: int) -> CohortRequest:
        """The wide request with another definition, size and seed."""
        f = self.fingerprint
        return CohortRequest(n=n, grade=f["grade"], valve=f["valve"], seed=seed, spec=spec,
                             sets=f["sets"], settings=SolverSettings(**f["settings"]),
                             steady_tol=f["steady_tol"], min_beats=f["min_beats"],
                             max_beats=f["max_beats"], start=f["start"],
                             chunk_size=f["chunk_size"])


@dataclass
class DefinitionRun:
    wides: list[WideCohort]
    spec: CohortSpec
    target_sets: list[TargetSet]
    names: list[str]
    out: Path
    iterations: int
    members: int | None
    seed: int
    resume: bool
    quiet: bool
    accept: float = ACCEPT_SHARE
    couple_body: bool = False
    command: str | None = None  # what made the file (None: this process's command line)

    @classmethod
    def prepare(cls, paths, targets, out: Path, fit: str | None, iterations: int,  # noqa: PLR0913
                members: int | None, seed: int, resume: bool, quiet: bool,
                accept: float = ACCEPT_SHARE, couple_body: bool = False,
                overwrite: bool = False, command: str | None = None) -> "DefinitionRun":
        """Every check that can refuse the run, before any work: an output that is one of
        the inputs (a targets file, say) or an existing definition without ``overwrite``,
        another writer, the options, the wide files (one definition, one valve model), the
        members the targets need, and on --resume the settings the run began with.
        ``command``: what the written definition says made it (default: the command line,
        less --resume)."""
        out = Path(out)
        check_not_an_input(out, [*map(Path, paths), *map(Path, targets)])
        check_unlocked(out)
        check_iterations_folder(out, resume)
        check_output_path(out, "out", (".toml",), overwrite=overwrite or resume)
        check_options(iterations, accept, members, seed)
        wides = [WideCohort.read(Path(p)) for p in paths]
        if len({w.definition for w in wides}) > 1:
            raise InputError("results", "cohorts drawn from one definition")
        valves = sorted({w.fingerprint["valve"] for w in wides})
        if len(valves) > 1:
            raise InputError("results", "cohorts of one valve model (the definition is fitted "
                             "for one; these are of " + " and ".join(valves) + ")")
        spec = parse_spec(wides[0].definition, "the wide cohort's definition")
        names = fittable(spec) if fit is None else [n.strip() for n in fit.split(",")]
        target_sets = [fitting_targets(load_targets(t)) for t in targets]
        run = cls(wides, spec, target_sets, check_fit_names(spec, names), out, iterations,
                  members, seed, resume, quiet, accept, couple_body, command)
        run.check_members()
        run.check_settings()
        return run

    def settings(self) -> dict:
        """What decides the iterations' cohorts and fits: a resume must match it."""
        return {"wide": [file_digest(w.path)[:16] for w in self.wides],
                "targets": [text_digest(t.text) for t in self.target_sets],
                "fit": self.names, "members": self.members, "seed": self.seed,
                "accept": self.accept, "couple_body": self.couple_body}

    def check_settings(self) -> None:
        """On --resume, the settings recorded by the run it continues (SETTINGS_FILE)."""
        recorded = self.folder / SETTINGS_FILE
        if not self.resume or not recorded.exists():
            return
        try:
            before = load_json(recorded.read_text())
        except (OSError, ValueError):
            before = None
        now = json.loads(json.dumps(self.settings()))
        if not isinstance(before, dict):
            raise InputError("resume", f"a run whose {recorded} is readable (remove "
                             f"{self.folder} to start again)")
        changed = [key for key in now if before.get(key) != now[key]]
        if changed:
            raise InputError("resume", "given with the settings of the run it continues (" +
                             ", ".join(f"{k}: {before.get(k)!r} then, {now[k]!r} now"
                                       if k in ("members", "seed", "accept", "couple_body",
                                                "fit") else f"{k} differ"
                                       for k in changed) + f"; or remove {self.folder})")

    def group_sizes(self) -> list[int]:
        """Members per grade of each wide file's iteration cohort: the wide file's own, or
        --members shared among the files in proportion to their sizes (all their grades)."""
        sizes = [w.fingerprint["n"] * len(check_grade(w.fingerprint["grade"]))
                 for w in self.wides]
        if self.members is None:
            return [w.fingerprint["n"] for w in self.wides]
        return [max(1, round(self.members * size / sum(sizes)
                             / len(check_grade(w.fingerprint["grade"]))))
                for w, size in zip(self.wides, sizes)]

    def check_members(self) -> None:
        """--members of at least what the targets' fit needs (minimum_members), before any
        cohort runs."""
        needed = minimum_members(self.target_sets)
        total = sum(n * len(check_grade(w.fingerprint["grade"]))
                    for n, w in zip(self.group_sizes(), self.wides))
        if self.members is not None and total < needed:
            raise InputError("members", f"an integer >= {needed} (the targets fit "
                             f"{(needed - 2) // 2} observables: two members each and two more)",
                             self.members)

    @property
    def folder(self) -> Path:
        return iterations_folder(self.out)

    @property
    def about(self) -> str:
        files = ", ".join(f"{w.path.name} ({len(w.frame)} members of grade "
                          f"{w.fingerprint['grade']}, seed {w.fingerprint['seed']})"
                          for w in self.wides)
        targets = "; ".join(f"{t.name} ({text_digest(t.text)})" for t in self.target_sets)
        return (f"wide cohort {files}, valve {self.wides[0].fingerprint['valve']}; "
                f"maximum-entropy weights to targets {targets}; iteration cohorts of seed "
                f"{self.seed} + iteration")

    def simulate(self, text: str, k: int) -> pd.DataFrame:
        """Iteration k's cohort: each wide request again, from the definition ``text``."""
        self.folder.mkdir(parents=True, exist_ok=True)
        if not (self.folder / SETTINGS_FILE).exists():
            with atomic_path(self.folder / SETTINGS_FILE) as tmp:
                tmp.write_text(json.dumps(self.settings(), indent=1))
        with atomic_path(self.folder / f"definition-{k}.toml") as tmp:
            tmp.write_text(text)
        spec = parse_spec(text, f"iteration {k}'s definition")
        frames = []
        for i, (wide, n) in enumerate(zip(self.wides, self.group_sizes())):
            request = wide.request(spec, n, self.seed + k)
            path = self.folder / f"cohort-{k}-{i}-{wide.fingerprint['grade']}.parquet"
            kept = saved_cohort(path, text, n)
            if kept is not None:
                frames.append(kept)
                continue
            progress = Progress(request.size, quiet=self.quiet)
            try:
                run_to_parquet(request, path, resume=parts_directory(path).exists(),
                               progress=progress)
            finally:
                progress.close()
            frames.append(read(path, "results"))
        return pd.concat(frames, ignore_index=True)

    def iterate(self) -> "FittedRun":
        """Run the iterations and write the best definition (each step said on standard
        error unless ``quiet``). The run holds OUT's lock throughout, so a second run on the
        same --out is refused by name."""
        def report(stage: Stage) -> None:
            if not self.quiet:
                print(f"calibrate definition: {stage_line(stage)}", file=sys.stderr)

        table = pd.concat([w.frame for w in self.wides], ignore_index=True)
        command = self.command if self.command is not None else \
            " ".join(["popsim", *(a for a in sys.argv[1:] if a != "--resume")])
        with OutputLock(self.out, command):
            history = calibrate_definition(self.spec, table, self.target_sets, self.names,
                                           self.simulate, self.iterations, self.about, report,
                                           self.accept, self.couple_body)
            best = best_iteration(history)
            text = (f"# Made by: {command}\n# (iteration {best.number} of {len(history)}: its "
                    f"cohort needs weights of effective size {best.share:.0%} of its members "
                    f"to meet the targets)\n{best.text}")
            with atomic_path(self.out) as tmp:
                tmp.write_text(text)
        return FittedRun(history, best, text, describe_run(history, best, self.out))


@dataclass(frozen=True)
class FittedRun:
    history: list[Iteration]
    best: Iteration            # the iteration whose definition was written
    text: str                  # the definition file as written
    report: str                # describe_run's summary


def stage_line(stage: Stage) -> str:
    """A stage of the iterations as the run says it."""
    size, members = stage.effective_size, stage.members
    if stage.number == 0:
        return (f"wide cohort: effective sample size {size:.0f} of {members} members the "
                "targets describe")
    if size is None:
        return f"iteration {stage.number}: definition {text_digest(stage.text)} fitted; " \
               "drawing its cohort"
    return (f"iteration {stage.number}: its cohort needs weights of effective size "
            f"{size:.0f} of {members} members ({size / max(members, 1):.0%})")


def saved_cohort(path: Path, text: str, n: int) -> pd.DataFrame | None:
    """An iteration's cohort saved by an earlier run of this one, if it is whole and was
    drawn from ``text`` with n members per grade; a damaged one is removed (computed again,
    with a warning)."""
    if not path.exists():
        return None
    try:
        frame = read(path, "results")
    except InputError as err:
        warnings.warn(f"{path.name} of an earlier run is damaged and is computed again "
                      f"({err.allowed})", PopsimWarning, stacklevel=2)
        path.unlink()
        return None
    request = frame.attrs["popsim"].get("request")
    same_size = isinstance(request, dict) and \
        (request.get("fingerprint") or {}).get("n") == n
    if frame.attrs["popsim"].get("cohort_definition") == text and same_size:
        return frame
    return None


def cohort_distance(report: pd.DataFrame) -> pd.Series:
    """|unweighted cohort mean - target| in target SDs (absolute for shares and r)."""
    gap = (report["cohort_mean"] - report["target_mean"]).abs()
    return gap / report["target_sd"].where(report["target_sd"].notna(), 1.0)


def describe_run(history: list[Iteration], best: Iteration, out: Path) -> str:
    """Per iteration: the effective size its cohort needs, and its unweighted distances."""
    lines = [f"{'iteration':>9} {'effective size':>15} {'largest distance':>17}  definition"]
    for it in history:
        distance = cohort_distance(it.report).max()
        lines.append(f"{it.number:>9} {it.effective_size:>8.0f} of {it.members:<5} "
                     f"{distance:>10.3f}        {text_digest(it.text)}")
    lines += ["", f"iteration {best.number}'s cohort, unweighted (distance: |mean - target| "
              "/ target SD):"]
    report = best.report.assign(distance=cohort_distance(best.report))
    for population, rows in report.groupby("population", sort=False):
        lines.append(population)
        for r in rows.itertuples():
            spread = f" ± {r.target_sd:<6.3g}" if np.isfinite(r.target_sd) else " " * 9
            cohort = f" ± {r.cohort_sd:<6.3g}" if np.isfinite(r.cohort_sd) else " " * 9
            lines.append(f"  {r.observable:<32} target {r.target_mean:8.3g}{spread} cohort "
                         f"{r.cohort_mean:8.3g}{cohort} distance {r.distance:.2f}")
    lines.append(f"wrote {out} (iteration {best.number})")
    return "\n".join(lines)
