"""Names the file system or Arrow might misread: a colon is a file's name, never a URI, and
a name longer than the file system takes is refused in one line naming the option."""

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


@pytest.mark.parametrize("args, line", [
    (["cohort", "--grade", "sever"], "--grade must be one of none, mild, moderate, severe, "
     "critical, all (got 'sever'; did you mean severe?)"),
    (["simulate", "--valve", "m33"], "--valve must be one of M1, M2, M3 (got 'm33'; did you "
     "mean M3?)"),
    (["simulate", "--set", "heart_rate=70"], "--set must be NAME=VALUE with NAME a parameter "
     "(popsim parameters lists them; did you mean heart_period (in s)?) (got 'heart_rate')"),
    (["cohort", "--n", "2", "--set", "heart_rate=70"], "--set must be NAME=VALUE with NAME a "
     "parameter (popsim parameters lists them; did you mean heart_period (in s)?) (got "
     "'heart_rate')"),
])
def test_a_misspelt_choice_or_parameter_is_answered_with_the_nearest(tmp_path, args, line):
    """One line in popsim's words, with the nearest name."""
    code, out, err = run_cli(args, cwd=tmp_path)
    assert code == 2 and err.strip().splitlines() == [f"popsim: error: {line}"]


def test_a_shipped_definitions_file_name_resolves_as_its_name(tmp_path):
    """--spec wide_adult_aortic_stenosis.toml, as calibrate population -h shows it, is the
    shipped file where no file of that name is here."""
    from popsim.calibration.targets import load_targets
    from popsim.cohorts.spec import load_spec

    assert load_spec("wide_adult_aortic_stenosis.toml").text == \
        load_spec("wide_adult_aortic_stenosis").text
    assert load_targets("tavi_120.toml").name == load_targets("tavi_120").name
    code, out, err = run_cli(["cohort", "--spec", "wide_adult_aortic_stenosis.toml", "--n",
                              "1", "--grade", "mild", "--quiet"], cwd=tmp_path)
    assert code == 0, err


@pytest.mark.parametrize("option", ["--spec", "--targets"])
def test_a_device_or_a_large_file_is_refused_before_it_is_read(tmp_path, small_cohort, option):
    """A definition, targets or patient file is read only as a regular file of at most 4 MiB."""
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (4 * 2 ** 20))
    shutil.copy(small_cohort, tmp_path / "c.parquet")
    command = ["cohort", "--n", "2"] if option == "--spec" else ["calibrate", "population",
                                                                  "c.parquet"]
    for path, why in (("/dev/zero", "it is not a regular file"),
                      ("big.toml", "of at most 4 MiB (it has 4,194,306 bytes)")):
        code, out, err = run_cli([*command, option, path], cwd=tmp_path)
        assert code == 2 and why in err and len(err.strip().splitlines()) == 1, err
