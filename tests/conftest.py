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
