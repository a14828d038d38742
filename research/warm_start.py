"""The definition a refit of the default starts from (docs/population.md): a previous default
with the wide definition's [timing.ejection_share] (drawn over its wide range) in place of
its own, so that calibrate definition fits the share with the rest, from near the answer.

    python research/warm_start.py cohorts/previous_adult_aortic_stenosis.toml > start.toml
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from popsim.calibration.toml_text import definition_toml
from popsim.cohorts.spec import DEFAULT_SPEC, parse_spec

WIDE_SPEC = DEFAULT_SPEC.with_name("wide_adult_aortic_stenosis.toml")


def warm_start(previous: str) -> str:
    data = tomllib.loads(previous)
    wide = tomllib.loads(WIDE_SPEC.read_text())
    data["cohort"]["name"] = f"{data['cohort'].get('name', 'previous')}-share-widened"
    data["timing"]["ejection_share"] = wide["timing"]["ejection_share"]
    text = definition_toml(data, ("A refit's start (research/warm_start.py): a previous "
                                  "default with the wide", "definition's "
                                  "[timing.ejection_share]."))
    parse_spec(text, "the refit's start")
    return text


if __name__ == "__main__":
    print(warm_start(Path(sys.argv[1]).read_text()))
