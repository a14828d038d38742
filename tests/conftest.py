import os
import json
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def paper_tables():
    """The paper's tables as data (copied from the project's shared reference; source inside)."""
    return json.loads((DATA / "paper_tables.json").read_text())


@pytest.fixture(scope="session")
def independent_reference():
    """Summaries from an independent scipy implementation of MODEL.md (see data/README.md)."""
    return json.loads((DATA / "independent_reference.json").read_text())


# Fuzz profiles (tests/interface/test_fuzz.py): a bounded one for every run, a long one by hand:
#   POPSIM_FUZZ=long python -m pytest -q tests/interface/test_fuzz.py
from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile("ci", max_examples=150, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("long", max_examples=10_000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("POPSIM_FUZZ", "ci"))
