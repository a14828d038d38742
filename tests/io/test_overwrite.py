"""One output rule for every writing command: an existing result is never replaced silently
(refused in one line naming --overwrite, the file left as it was), an output is never one of
the inputs, and a file is replaced whole or not at all (written through a temporary and a
rename, a full disk said in one line)."""

import errno
import shutil

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers import run_cli

import popsim
from popsim.errors import InputError, RunFailed


def existing_result(path):
    """A file where the command would write: popsim's own kind (Parquet, or text)."""
    if path.suffix == ".parquet":
        pq.write_table(pa.table({"x": [1, 2]}), path)
    else:
        path.write_text("an earlier result\n")
    return path.read_bytes()


WRITERS = [
    (["cohort", "--n", "2", "--grade", "mild", "--out", "r.parquet"], "r.parquet", "out"),
    (["sweep", "--areas", "0.8", "--n", "2", "--out", "r.parquet"], "r.parquet", "out"),
    (["analyze", "c.parquet", "--out", "r.csv"], "r.csv", "out"),
    (["analyze", "c.parquet"], "c-summary.parquet", "out"),
    (["export", "c.parquet"], "c.csv", "out"),
    (["plot", "distributions", "c.parquet", "--out", "f.svg"], "f.svg", "out"),
    (["whatif", "c.parquet", "--area", "1.5", "--out", "r.csv"], "r.csv", "out"),
    (["calibrate", "population", "c.parquet"], "c-calibrated.parquet", "out"),
    (["calibrate", "population", "c.parquet", "--figure", "f.png"], "f.png", "figure"),
    (["calibrate", "patient", "p.toml", "--out", "r.parquet"], "r.parquet", "out"),
    (["calibrate", "definition", "c.parquet", "--targets", "t.toml", "--out", "r.toml"],
     "r.toml", "out"),
    (["simulate", "--case", "2", "--waveform", "r.parquet"], "r.parquet", "waveform"),
    (["sensitivity", "--area", "0.8", "--samples", "2", "--out", "r.parquet"], "r.parquet",
     "out"),
    (["implant", "c.parquet", "--prosthesis", "sapien3"], "c-trial.parquet", "out"),
]


@pytest.mark.parametrize("args, target, field", WRITERS,
                         ids=[" ".join(w[0][:2]) + f" {w[1]}" for w in WRITERS])
def test_an_existing_result_is_never_replaced_silently(tmp_path, small_cohort, args, target,
                                                       field):
    shutil.copy(small_cohort, tmp_path / "c.parquet")
    before = existing_result(tmp_path / target)
    code, out, err = run_cli(args, cwd=tmp_path)
    assert code == 2, (out, err)
    assert err.strip().splitlines() == [
        f"popsim: error: --{field} must be a new path, or given with --overwrite to replace "
        f"the result there (got {target!r})"]
    assert (tmp_path / target).read_bytes() == before


def test_overwrite_replaces_the_result(tmp_path, small_cohort):
    shutil.copy(small_cohort, tmp_path / "c.parquet")
    before = existing_result(tmp_path / "c.csv")
    code, out, err = run_cli(["export", "c.parquet", "--overwrite"], cwd=tmp_path)
    assert code == 0, err
    assert (tmp_path / "c.csv").read_bytes() != before
    assert (tmp_path / "c.csv").read_text().startswith('"member_id",')


def test_the_api_refuses_an_existing_result_without_overwrite(tmp_path, small_cohort):
    out = tmp_path / "r.parquet"
    before = existing_result(out)
    with pytest.raises(InputError, match="--overwrite"):
        popsim.cohort(n=2, grade="mild", out=out)
    with pytest.raises(InputError, match="--overwrite"):
        popsim.implant(small_cohort, "sapien3", out=out)
    assert out.read_bytes() == before
    rows = popsim.cohort(n=2, grade="mild", out=out, overwrite=True)
    assert len(rows) == 2 and len(popsim.read(out)) == 2


def test_a_targets_file_is_not_the_fitted_definitions_output(tmp_path, small_cohort):
    """calibrate definition --targets T --out T would replace the targets by the definition."""
    shutil.copy(small_cohort, tmp_path / "c.parquet")
    targets = tmp_path / "t.toml"
    targets.write_text("[population]\nname = 'mine'\n")
    before = targets.read_bytes()
    code, out, err = run_cli(["calibrate", "definition", "c.parquet", "--targets", "t.toml",
                              "--out", "t.toml", "--overwrite"], cwd=tmp_path)
    assert code == 2 and "other than the command's input" in err
    assert targets.read_bytes() == before


def test_a_figure_is_replaced_whole_or_not_at_all(tmp_path, monkeypatch):
    """A full disk while a figure is written leaves the earlier figure whole and says so in
    one line."""
    from matplotlib.figure import Figure

    from popsim.plots.figures import save

    out = tmp_path / "f.svg"
    out.write_text("<svg>the earlier figure</svg>")

    def full_disk(self, path, **kwargs):
        with open(path, "w") as handle:
            handle.write("<svg>trunc")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", full_disk)
    with pytest.raises(RunFailed, match=r"cannot write .*f\.svg: the disk holding .* is full "
                                        r"\(No space left on device\); nothing there was "
                                        r"replaced"):
        save(Figure(), out)
    assert out.read_text() == "<svg>the earlier figure</svg>"
    assert [p.name for p in tmp_path.iterdir()] == ["f.svg"]
