"""Names the file system or Arrow might misread: a colon is a file's name, never a URI
(issue 37, D11), and a name longer than the file system takes is refused in one line naming
the option (D10)."""

import shutil

import pytest
from helpers import run_cli

import popsim

LONG = "n" * 300


def test_a_colon_in_a_name_is_a_file_name_not_a_uri(tmp_path, small_cohort):
    shutil.copy(small_cohort, tmp_path / "run-12:30.parquet")
    for args in (["cohort", "--n", "2", "--grade", "mild", "--out", "c:1.parquet", "--quiet"],
                 ["export", "run-12:30.parquet", "--out", "r:1.csv"],
                 ["analyze", "run-12:30.parquet", "--out", "s:1.parquet"],
                 ["simulate", "--member", "run-12:30.parquet:3"]):
        code, out, err = run_cli(args, cwd=tmp_path)
        assert code == 0, (args, err)
    assert len(popsim.read(tmp_path / "c:1.parquet")) == 2
    assert not list(tmp_path.glob("*.parts")) and not list(tmp_path.glob("*.lock"))


@pytest.mark.parametrize("args, field", [
    (["cohort", "--n", "2", "--out", LONG + ".parquet"], "--out"),
    (["analyze", "c.parquet", "--out", LONG + ".csv"], "--out"),
    (["export", LONG + ".parquet"], "argument RESULTS"),
    (["simulate", "--member", LONG + ".parquet:1"], "--member"),
    (["plot", "distributions", "c.parquet", "--out", "sub/" + LONG + ".png"], "--out"),
])
def test_a_name_longer_than_the_file_system_takes_is_refused(tmp_path, small_cohort, args,
                                                               field):
    shutil.copy(small_cohort, tmp_path / "c.parquet")
    code, out, err = run_cli(args, cwd=tmp_path)
    assert code == 2, err
    assert err.strip().splitlines() == [
        f"popsim: error: {field} must be a path whose names are at most 255 bytes (this file "
        f"system's limit) (got 'a name of {len(args[-1].split('/')[-1].split(':')[0])} "
        "bytes')"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.parquet"]
