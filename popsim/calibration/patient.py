"""One patient's measurements, and the posterior over the model's uncertain parameters
(popsim calibrate patient, docs/calibration.md).

The prior is the cohort definition's (the default adult aortic-stenosis cohort: each varied
parameter's distribution for the patient's sex, in the definition's own coordinates: a
``relative_to`` parameter is its ratio), with the aortic opening area uniform in
AREA_PRIOR. The likelihood is Gaussian: each measurement with its standard deviation against
the member's steady-state observable (popsim.calibration.observables). The sampler is emcee's
affine-invariant ensemble (Foreman-Mackey et al. 2013), vectorised: each of its half-ensemble
moves is one call of the cohort kernel, every walker a member.

The patient TOML:

    [patient]
    sex = "male"              # female or male
    height_cm = 172.0
    weight_kg = 80.0
    source = "..."            # where the numbers come from

    [measurements.heart_rate_bpm]     # an observable; value and its measurement sd
    value = 72.0
    sd = 3.0
    unit = "1/min"            # optional; where given, the observable's unit
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from popsim.calibration.fields import known_keys, known_tables, number, parse_toml, read_text
from popsim.calibration.observables import (
    MIN_RELATIVE_SD, OBSERVABLE_INDEX, check_plausible, model_frame, observable,
)
from popsim.cohorts.copula import (
    cholesky_factor, copula_uniforms, log_copula_density, log_scale, normal_quantile,
    truncated_cdf, truncated_quantile,
)
from popsim.cohorts.sampler import draw_distribution, parameter_values
from popsim.cohorts.spec import CohortSpec, ParameterDistribution, load_spec
from popsim.errors import InputError
from popsim.kernels import layout
from popsim.model.cases import base_area_cm2, set_opening_ratio
from popsim.model.defaults import DEFAULT_VALVE
from popsim.model.matrix import apply_timing_law, parameter_matrix, valid_members
from popsim.model.parameters import PARAMETER_INDEX, default_vector
from popsim.model.tables import SUMMARY_NAMES
from popsim.model.valve_models import valve_model_code
from popsim.solver import run_cohort
from popsim.model.defaults import MAX_BEATS, MIN_BEATS, STEADY_TOL
from popsim.virtual_cohort.request import CohortRequest, cohort_settings
from popsim.virtual_cohort.starts import conform_starts, nominal_limit_cycle, rescaled_starts

AREA = "area_cm2"
AREA_PRIOR = (0.3, 2.5)  # cm2: the opening area's prior, uniform (at most the member's A_base)
BODY = ("height_cm", "weight_kg")


@dataclass(frozen=True)
class Measurement:
    observable: str
    value: float
    sd: float


@dataclass(frozen=True)
class Patient:
    male: bool
    height_cm: float
    weight_kg: float
    measurements: tuple[Measurement, ...]
    source: str = ""
    text: str = ""


def read_patient(path) -> str:
    """A patient file's text; InputError where it cannot be read."""
    return read_text(path, "patient")


PATIENT_KEYS = ("sex", "height_cm", "weight_kg", "source")
MEASUREMENT_KEYS = ("value", "sd", "unit", "source")


def parse_patient(text: str) -> Patient:
    """A patient file's text, checked; InputError names the first bad entry: an unknown
    table or key, a measurement outside its observable's plausible range or in another
    unit, an sd finer than MIN_RELATIVE_SD of the value."""
    data = parse_toml(text, "patient")
    known_tables(data, {"patient": "[patient]", "measurements": "[measurements.OBSERVABLE]"})
    about = data.get("patient")
    if not isinstance(about, dict):
        raise InputError("[patient]", "a table with sex, height_cm and weight_kg")
    known_keys(about, "patient", PATIENT_KEYS)
    if about.get("sex") not in ("female", "male"):
        raise InputError("patient.sex", "female or male", about.get("sex"))
    height, weight = (check_plausible(key, number(about, key, "patient"), f"patient.{key}")
                      for key in BODY)
    entries = data.get("measurements")
    if not isinstance(entries, dict) or not entries:
        raise InputError("[measurements]", "at least one [measurements.OBSERVABLE] table")
    measurements = []
    for name, entry in entries.items():
        where = f"measurements.{name}"
        known = observable(name, where)
        if name in BODY:
            raise InputError(where, "a haemodynamic observable (body size goes in [patient])",
                             name)
        if not isinstance(entry, dict):
            raise InputError(where, "a table with value and sd")
        known_keys(entry, where, MEASUREMENT_KEYS)
        if "unit" in entry and entry["unit"] != known.unit:
            raise InputError(f"{where}.unit", f"{known.unit!r} (the observable's unit)",
                             entry["unit"])
        value = check_plausible(name, number(entry, "value", where), f"{where}.value")
        sd = number(entry, "sd", where, positive=True)
        if sd < MIN_RELATIVE_SD * abs(value):
            raise InputError(f"{where}.sd", f"at least {MIN_RELATIVE_SD:g} of the value's "
                             "magnitude (finer than any measurement)", sd)
        measurements.append(Measurement(name, value, sd))
    return Patient(about["sex"] == "male", height, weight, tuple(measurements),
                   str(about.get("source", "")), text)


@dataclass
class PatientModel:
    """The posterior's ingredients for one patient: which parameters are free, their prior,
    the map to the kernel's parameter vectors, and the likelihood (evaluated as one cohort)."""
    patient: Patient
    valve: str = DEFAULT_VALVE
    spec: CohortSpec = field(default_factory=load_spec)
    archive_states: list = field(default_factory=list)
    archive_points: list = field(default_factory=list)
    evaluations: int = 0
    nominal: np.ndarray | None = None

    def __post_init__(self):
        self.sex = 1 if self.patient.male else 0
        self.free = [d for d in self.spec.parameters if d.low[self.sex] < d.high[self.sex]]
        self.fixed = [d for d in self.spec.parameters if d not in self.free]
        self.names = [d.name for d in self.free] + [AREA]
        # the definition's copula among the free parameters (body size is the patient's own)
        self.correlated = [j for j, d in enumerate(self.free) if d.name in self.spec.correlated]
        index = [self.spec.correlated.index(self.free[j].name) for j in self.correlated]
        self.correlation = self.spec.correlation_matrix()[np.ix_(index, index)] \
            if len(self.correlated) > 1 else None
        self.code = valve_model_code(self.valve)
        self.settings = cohort_settings()
        self.scale = self.prior_sd(np.random.default_rng(0))

    # --- prior -----------------------------------------------------------------------------

    def prior_draws(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n draws of the free coordinates from the prior, [draw, coordinate]."""
        male = np.full(n, self.patient.male)
        columns = [draw_distribution(d, male, rng) for d in self.free]
        if self.correlation is not None:
            names = tuple(self.free[j].name for j in self.correlated)
            uniforms = copula_uniforms(names, cholesky_factor(self.correlation), n, rng)
            for j in self.correlated:
                columns[j] = truncated_quantile(self.free[j], male, uniforms[self.free[j].name])
        columns.append(rng.uniform(*AREA_PRIOR, n))
        return np.column_stack(columns)

    def prior_sd(self, rng: np.random.Generator) -> np.ndarray:
        return self.prior_draws(4000, rng).std(axis=0)

    def log_prior(self, theta: np.ndarray) -> np.ndarray:
        """log prior density (up to a constant) of every row of theta."""
        out = np.zeros(theta.shape[0])
        for j, d in enumerate(self.free):
            out += log_density(d, self.sex, theta[:, j])
        if self.correlation is not None:
            male = np.full(theta.shape[0], self.patient.male)
            with np.errstate(invalid="ignore"):
                z = np.column_stack([normal_quantile(truncated_cdf(
                    self.free[j], male, theta[:, j])) for j in self.correlated])
            inside = np.isfinite(out)
            out[inside] += log_copula_density(z[inside], self.correlation)
        area = theta[:, -1]
        out[~((area >= AREA_PRIOR[0]) & (area <= AREA_PRIOR[1]))] = -np.inf
        return out

    # --- parameters ------------------------------------------------------------------------

    def parameters(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The kernel's parameter vectors [parameter, member] of the rows of theta, and which
        rows give a valid member (the timing law inside the beat, the area within A_base,
        every parameter in range and every relation between parameters true)."""
        n = theta.shape[0]
        coordinate = {d.name: theta[:, j] for j, d in enumerate(self.free)}
        draws = {d.name: coordinate.get(d.name, np.full(n, d.low[self.sex]))
                 for d in self.spec.parameters}
        params = parameter_matrix(n, parameter_values(self.spec, draws, default_vector()))
        valid = np.ones(n, dtype=bool)
        if self.spec.timing is not None:
            valid &= ~apply_timing_law(params, self.spec.timing, np.full(n, self.patient.male)
                                       ).outside
        ratio = theta[:, -1] / base_area_cm2(params[PARAMETER_INDEX["d_base_ao"]])
        valid &= ratio <= 1.0
        set_opening_ratio(params, np.minimum(ratio, 1.0))
        return params, valid & valid_members(params)

    # --- the model's observables -----------------------------------------------------------

    def starts(self, theta: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Each member's start: the end state of the nearest member run before (in prior
        standard deviations), conformed to it; for the first ones the severe nominal
        patient's limit cycle, conformed (virtual_cohort.rescaled_starts)."""
        if not self.archive_points:
            if self.nominal is None:
                request = CohortRequest(n=1, grade="severe", valve=self.valve, spec=self.spec)
                self.nominal = nominal_limit_cycle(request, "severe")
            return rescaled_starts(self.nominal, params)
        points = np.concatenate(self.archive_points)
        states = np.concatenate(self.archive_states)
        distance = (((theta[:, None, :] - points[None]) / self.scale) ** 2).sum(axis=2)
        return conform_starts(states[distance.argmin(axis=1)], params)

    def simulate(self, theta: np.ndarray) -> tuple[pd.DataFrame, np.ndarray]:
        """The members of the rows of theta at steady state: a frame of the table's summary
        and clinical columns (and heart_period) and each row's kernel status (-1: invalid)."""
        params, valid = self.parameters(theta)
        summaries = np.full((theta.shape[0], len(SUMMARY_NAMES)), np.nan)
        status = np.full(theta.shape[0], -1)
        rows = np.flatnonzero(valid)
        if rows.size:
            out = run_cohort(params[:, rows], self.code, self.settings, MIN_BEATS, MAX_BEATS,
                             STEADY_TOL, self.starts(theta[rows], params[:, rows]))
            self.evaluations += rows.size
            status[rows] = out["status"]
            summaries[rows] = out["summaries"]
            good = out["status"] == layout.STATUS_OK
            self.archive_points.append(theta[rows][good])
            self.archive_states.append(out["ends"][good])
            if sum(len(a) for a in self.archive_points) > 4000:  # keep the recent ones
                self.archive_points, self.archive_states = (self.archive_points[-50:],
                                                            self.archive_states[-50:])
        return model_frame(summaries, params, self.patient.height_cm,
                           self.patient.weight_kg), status

    def log_likelihood(self, frame: pd.DataFrame, status: np.ndarray) -> np.ndarray:
        out = np.zeros(len(frame))
        for m in self.patient.measurements:
            x = OBSERVABLE_INDEX[m.observable].values(frame)
            out += -0.5 * ((x - m.value) / m.sd) ** 2
        out[(status != layout.STATUS_OK) | ~np.isfinite(out)] = -np.inf
        return out

    def log_posterior(self, theta: np.ndarray) -> np.ndarray:
        """emcee's vectorised log probability: one cohort call for all rows of theta."""
        theta = np.atleast_2d(theta)
        prior = self.log_prior(theta)
        out = np.full(theta.shape[0], -np.inf)
        finite = np.isfinite(prior)
        if finite.any():
            frame, status = self.simulate(theta[finite])
            out[finite] = prior[finite] + self.log_likelihood(frame, status)
        return out


def log_density(d: ParameterDistribution, sex: int, x: np.ndarray) -> np.ndarray:
    """log density, up to a constant, of a definition's distribution (truncated to its range)
    for one sex."""
    low, high = d.low[sex], d.high[sex]
    inside = (x >= low) & (x <= high)
    with np.errstate(divide="ignore", invalid="ignore"):
        if d.distribution == "uniform":
            out = np.zeros(x.shape)
        elif d.distribution == "lognormal":
            mu, sigma = log_scale(d.mean[sex], d.sd[sex])
            out = -0.5 * ((np.log(x) - mu) / sigma) ** 2 - np.log(x)
        else:
            out = -0.5 * ((x - d.mean[sex]) / d.sd[sex]) ** 2
    return np.where(inside, out, -np.inf)
