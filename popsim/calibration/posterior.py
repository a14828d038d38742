"""The posterior of one patient's parameters (popsim calibrate patient): emcee's
affine-invariant ensemble on a PatientModel's log posterior (Foreman-Mackey et al. 2013),
vectorised: each of its half-ensemble moves is one call of the cohort kernel, every walker a
member; the chain's diagnostics (acceptance, autocorrelation, thinning) and the posterior's
summary, as numbers and as the command's words."""

from __future__ import annotations

import contextlib
import io
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from popsim.calibration.patient import AREA_PRIOR, PatientModel
from popsim.errors import InputError, PopsimWarning, RunFailed
from popsim.model.defaults import POSTERIOR_STEPS, POSTERIOR_WALKERS

# A parameter is identified where the data shrink its prior standard deviation by at least
# this share.
IDENTIFIED_SHRINKAGE = 0.3
# Below this mean acceptance the walkers have barely left their starts: no posterior. A
# well-mixed affine-invariant ensemble accepts 0.2-0.5 (Foreman-Mackey et al. 2013).
MIN_ACCEPTANCE = 0.01
# emcee's rule for a trustworthy estimate of the integrated autocorrelation time, and so of the
# posterior: a chain (after burn-in) at least this many autocorrelation times long
# (Foreman-Mackey et al. 2013; emcee's get_autocorr_time, tol=50).
AUTOCORRELATION_LENGTHS = 50
MIN_STEPS = 20


@dataclass(frozen=True)
class Posterior:
    names: list[str]
    samples: np.ndarray          # [sample, coordinate]
    prior_sd: np.ndarray
    acceptance: float
    evaluations: int
    walkers: int
    steps: int
    autocorrelation: np.ndarray  # emcee's integrated autocorrelation time per coordinate, steps

    @property
    def kept_steps(self) -> int:
        """Steps after burn-in (the first half)."""
        return self.steps - self.steps // 2

    @property
    def converged(self) -> bool:
        """Whether the chain meets emcee's rule: at least AUTOCORRELATION_LENGTHS times its
        largest autocorrelation time long."""
        return bool(self.kept_steps >= AUTOCORRELATION_LENGTHS * self.autocorrelation.max())

    @property
    def thin(self) -> int:
        """Steps between kept draws: half the largest autocorrelation time."""
        return max(1, int(np.ceil(self.autocorrelation.max() / 2)))

    def draws(self) -> np.ndarray:
        """The distinct draws of the chain thinned by ``thin`` (a rejected move repeats the
        walker's state: repeats are one draw), [draw, coordinate], in chain order."""
        by_walker = self.samples.reshape(self.kept_steps, self.walkers, -1)[::self.thin]
        flat = by_walker.reshape(-1, self.samples.shape[1])
        _, first = np.unique(flat, axis=0, return_index=True)
        return flat[np.sort(first)]

    def diagnostics(self) -> dict:
        """The chain's convergence as the command prints and stores it."""
        tau = float(self.autocorrelation.max())
        return {"walkers": self.walkers, "steps": self.steps, "burn_in": self.steps // 2,
                "acceptance": self.acceptance, "autocorrelation_time_max": tau,
                "steps_needed": int(np.ceil(2 * AUTOCORRELATION_LENGTHS * tau)),
                "effective_draws": float(self.walkers * self.kept_steps / tau),
                "thin": self.thin, "distinct_draws": int(len(self.draws())),
                "converged": self.converged}

    def convergence_text(self) -> str:
        """One line on the chain; a warning's words where it is too short for emcee's rule."""
        d = self.diagnostics()
        line = (f"acceptance {d['acceptance']:.2f}; autocorrelation time up to "
                f"{d['autocorrelation_time_max']:.1f} steps over {self.kept_steps} steps after "
                f"burn-in (about {d['effective_draws']:.0f} independent draws)")
        if self.converged:
            return line
        return (line + f": too short for emcee's rule of {AUTOCORRELATION_LENGTHS} "
                "autocorrelation times, so the posterior and its intervals are not to be "
                f"trusted yet (--steps {d['steps_needed']} or more)")

    def summary(self) -> pd.DataFrame:
        """Per coordinate: posterior median and 90% interval, prior and posterior sd, the
        shrinkage 1 - posterior sd / prior sd, and whether the data identify it."""
        q = np.quantile(self.samples, [0.05, 0.5, 0.95], axis=0)
        sd = self.samples.std(axis=0)
        shrinkage = 1 - sd / self.prior_sd
        return pd.DataFrame({"parameter": self.names, "median": q[1], "low_90": q[0],
                             "high_90": q[2], "prior_sd": self.prior_sd, "posterior_sd": sd,
                             "shrinkage": shrinkage,
                             "identified": shrinkage >= IDENTIFIED_SHRINKAGE})


def check_sampler(names, walkers: int, steps: int) -> None:
    """An ensemble of ``walkers`` on the coordinates ``names`` for ``steps`` steps: even, at
    least twice the coordinates, at least MIN_STEPS steps; else InputError naming it."""
    ndim = len(names)
    if walkers < 2 * ndim or walkers % 2:
        raise InputError("walkers", f"an even number >= {2 * ndim} (twice the parameters)",
                         walkers)
    if steps < MIN_STEPS:
        raise InputError("steps", f"an integer >= {MIN_STEPS}", steps)


def sample_posterior(model: PatientModel, walkers: int = POSTERIOR_WALKERS,
                     steps: int = POSTERIOR_STEPS,
                     seed: int = 0, progress=None) -> Posterior:
    """emcee's ensemble on the model's posterior: walkers start from prior draws (their area
    near the measured one where it is measured), the first half of the steps is burn-in."""
    import emcee

    rng = np.random.default_rng(seed)
    check_sampler(model.names, walkers, steps)
    ndim = len(model.names)
    start = model.prior_draws(walkers * 20, rng)
    measured = {m.observable: m for m in model.patient.measurements}
    if "valve_area_cm2" in measured:
        m = measured["valve_area_cm2"]
        start[:, -1] = np.clip(rng.normal(m.value, m.sd, start.shape[0]), *AREA_PRIOR)
    # the best of 20 prior draws per walker: walkers begin where the data are not absurd
    logp = model.log_posterior(start)
    order = np.argsort(-np.where(np.isfinite(logp), logp, -np.inf))
    start = start[order[:walkers]]
    sampler = emcee.EnsembleSampler(walkers, ndim, model.log_posterior, vectorize=True)
    sampler.random_state = np.random.RandomState(seed).get_state()
    for _ in sampler.sample(start, iterations=steps):
        if progress is not None:
            progress(1)
    acceptance = float(sampler.acceptance_fraction.mean())
    if not acceptance >= MIN_ACCEPTANCE:
        raise RunFailed(f"the chain did not move (acceptance {acceptance:.3f}, below "
                        f"{MIN_ACCEPTANCE:g}): its walkers are still where they started, which "
                        "is no posterior; measurement sds far below what the model can match, "
                        "or measurements no member reaches, do this")
    chain = sampler.get_chain(discard=steps // 2, flat=True)
    with contextlib.redirect_stderr(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a short chain is judged by Posterior.converged
        tau = sampler.get_autocorr_time(discard=steps // 2, quiet=True)
    tau = np.where(np.isfinite(tau), tau, steps)  # a coordinate that never moved: unknown
    posterior = Posterior(model.names, chain, model.scale, acceptance, model.evaluations,
                          walkers, steps, np.maximum(tau, 1.0))
    if not posterior.converged:
        warnings.warn(posterior.convergence_text(), PopsimWarning, stacklevel=2)
    return posterior


def posterior_text(posterior: Posterior, summary: pd.DataFrame | None = None) -> str:
    """The posterior's summary, what the data leave unidentified and, for a chain that meets
    emcee's rule, its convergence (a shorter one is warned of): what popsim calibrate patient
    prints."""
    summary = posterior.summary() if summary is None else summary
    lines = [summary.to_string(index=False, float_format=lambda v: f"{v:.3g}"),
             f"{posterior.evaluations} model runs; not identified by these data: " + (
                 ", ".join(summary.parameter[~summary.identified]) or "none")]
    if posterior.converged:
        lines.append(posterior.convergence_text())
    return "\n".join(lines)
