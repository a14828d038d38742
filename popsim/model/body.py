"""Body size of a virtual patient: height, weight and body-mass index, and the body surface area
that indexes the clinical measures.

Body size is a covariate, not a model input: no parameter of the circulation is scaled by it
(docs/clinical_measures.md says why and what follows). A cohort definition draws height and
either weight or body-mass index (``[body.NAME]`` tables, cohorts/spec.py); the third follows.
"""

from __future__ import annotations

import numpy as np

from popsim.model.parameters import Parameter

BODY_SIZE_TABLE: tuple[Parameter, ...] = (
    Parameter("height_cm", float("nan"), "cm", "drawn by the cohort definition", "body height",
              100.0, 230.0, True),
    Parameter("weight_kg", float("nan"), "kg", "drawn by the cohort definition", "body weight",
              25.0, 250.0, True),
    Parameter("bmi_kg_m2", float("nan"), "kg/m2", "drawn by the cohort definition",
              "body-mass index, weight / height^2", 12.0, 70.0, True),
)
BODY_SIZE: dict[str, Parameter] = {q.name: q for q in BODY_SIZE_TABLE}
BODY_SIZE_NAMES: tuple[str, ...] = tuple(BODY_SIZE)
# A definition draws height and exactly one of these; the other follows from the two drawn.
BODY_BUILD = ("weight_kg", "bmi_kg_m2")
BSA_FORMULA = "Mosteller, N Engl J Med 1987 317:1098: BSA = sqrt(height [cm] weight [kg] / 3600)"


def body_surface_area(height_cm, weight_kg):
    """BSA [m^2] by Mosteller (N Engl J Med 1987 317:1098):
    sqrt(height [cm] weight [kg] / 3600)."""
    return np.sqrt(np.asarray(height_cm, dtype=float) * np.asarray(weight_kg, dtype=float)
                   / 3600.0)


def complete_body(drawn: dict[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    """Height, weight and body-mass index of n members from the ones drawn (height and one of
    weight or BMI); NaN everywhere where the definition draws no body size."""
    height = drawn.get("height_cm")
    if height is None:
        nan = np.full(n, np.nan)
        return {name: nan.copy() for name in BODY_SIZE_NAMES}
    metres_squared = (np.asarray(height) / 100.0) ** 2
    if "weight_kg" in drawn:
        weight = np.asarray(drawn["weight_kg"])
        bmi = weight / metres_squared
    else:
        bmi = np.asarray(drawn["bmi_kg_m2"])
        weight = bmi * metres_squared
    return {"height_cm": np.asarray(height), "weight_kg": weight, "bmi_kg_m2": bmi}
