"""The prior that cohorts/valve_replacement_candidates.toml is fitted from (docs/population.md):
the default definition with the ventricle's elastances, the peripheral resistance and the
arterial compliance widened back to the wide definition's uniform ranges, and the
correlations that involve them left out; heart rate, the timing law, body size and the valve
stay the default's (no table of candidates gives them).

    python research/candidates_prior.py > cohorts/wide_valve_replacement_candidates.toml
"""

from __future__ import annotations

import tomllib

from popsim.calibration.toml_text import definition_toml
from popsim.cohorts.spec import DEFAULT_SPEC, parse_spec

WIDENED = ("lv_es", "lv_ed", "r_sar", "c_sat")
WIDE_SPEC = DEFAULT_SPEC.with_name("wide_adult_aortic_stenosis.toml")


def candidates_prior() -> str:
    data = tomllib.loads(DEFAULT_SPEC.read_text())
    wide = tomllib.loads(WIDE_SPEC.read_text())
    data["cohort"]["name"] = "wide-valve-replacement-candidates"
    data["cohort"]["description"] = (
        "Patients referred for aortic valve replacement, a prior: the default with the "
        "ventricle and vessels widened, to be fitted to candidates' baseline tables.")
    for name in WIDENED:
        data["parameters"][name] = wide["parameters"][name]
    data["correlations"] = [entry for entry in data.get("correlations", [])
                            if not set(entry["between"]) & set(WIDENED)]
    text = definition_toml(data, (
        "A prior for popsim calibrate definition (made by research/candidates_prior.py):",
        "the default definition with " + ", ".join(WIDENED) + " widened to the wide",
        "definition's ranges; everything else, and its source, the default's."))
    parse_spec(text, "the candidates' prior")  # checked before it is written
    return text


if __name__ == "__main__":
    print(candidates_prior())
