import pytest

import popsim


@pytest.fixture(scope="session")
def small_cohort(tmp_path_factory):
    """Eight severe members, seed 3: a cohort file for the commands that read one."""
    folder = tmp_path_factory.mktemp("small")
    popsim.cohort(n=8, grade="severe", seed=3, out=folder / "c.parquet")
    return folder / "c.parquet"
