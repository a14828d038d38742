"""Every command a function: popsim.analyze, sensitivity, export, parameters and plot from
Python, their results those of the commands, files written only when asked, errors naming the
Python argument; one scheduling entry point whose checks run once."""

import inspect

import matplotlib
import pandas as pd
import pytest
from helpers import run_cli

import popsim
from popsim.errors import InputError

matplotlib.use("Agg")

COMMANDS = ["analyze", "calibrate_definition", "calibrate_patient", "calibrate_population",
            "cohort", "export", "implant", "parameters", "plot", "read", "sensitivity",
            "simulate", "sweep", "whatif"]


@pytest.fixture(scope="module")
def severe(tmp_path_factory):
    out = tmp_path_factory.mktemp("severe") / "severe.parquet"
    frame = popsim.cohort(n=6, grade="severe", seed=2, valve="M1", out=out)
    return frame, out


def test_dir_lists_every_command_as_a_function():
    names = dir(popsim)
    for name in COMMANDS:
        assert name in names, name
        assert callable(getattr(popsim, name)), name


def test_run_options_show_in_the_signature():
    parameters = inspect.signature(popsim.cohort).parameters
    for name in ("valve", "seed", "sets", "out", "client", "workers", "scheduler", "threads"):
        assert parameters[name].kind is inspect.Parameter.KEYWORD_ONLY, name
    with pytest.raises(TypeError, match="unexpected keyword argument 'worker'; did you mean "
                       "workers"):
        popsim.cohort(n=2, worker=2)


def test_analyze_from_python_is_the_command_and_writes_only_when_asked(severe, tmp_path):
    frame, out = severe
    before = set(tmp_path.iterdir())
    from_frame = popsim.analyze(frame)
    from_file = popsim.analyze(out)
    assert set(tmp_path.iterdir()) == before  # no out: nothing written
    pd.testing.assert_frame_equal(from_frame, from_file)
    written = popsim.analyze(out, out=tmp_path / "s.csv")
    assert (tmp_path / "s.csv").is_file()
    code, _, stderr = run_cli(["analyze", str(out), "--out", str(tmp_path / "cli.parquet")],
                              tmp_path)
    assert code == 0, stderr
    pd.testing.assert_frame_equal(written, pd.read_parquet(tmp_path / "cli.parquet"))


def test_export_and_parameters(severe, tmp_path):
    frame, out = severe
    csv = popsim.export(out, tmp_path / "e.csv")
    assert len(pd.read_csv(csv)) == len(frame)
    table = popsim.parameters()
    assert {"name", "value", "unit", "low", "high", "source"} <= set(table.columns)
    assert "heart_period" in set(table.name)


def test_plot_returns_a_figure_and_saves_it_only_when_asked(severe, tmp_path):
    frame, out = severe
    figure = popsim.plot("distributions", frame)
    assert isinstance(figure, matplotlib.figure.Figure)
    assert list(tmp_path.iterdir()) == []
    popsim.plot("gradient-area", out, out=tmp_path / "g.png")
    assert (tmp_path / "g.png").stat().st_size > 0


def test_sensitivity_from_python(tmp_path):
    table = popsim.sensitivity(grade="severe", valve="M1", samples=2,
                               parameters=["heart_period", "lv_es"], seed=1)
    assert set(table.parameter) == {"heart_period", "lv_es"}
    assert {"S1", "ST", "S1_conf", "ST_conf"} <= set(table.columns)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("call, words", [
    (lambda: popsim.analyze("no-such.parquet"), "no-such.parquet"),
    (lambda: popsim.export("no-such.parquet"), "no-such.parquet"),
])
def test_a_missing_input_is_file_not_found(call, words):
    with pytest.raises(FileNotFoundError, match=words):
        call()


@pytest.mark.parametrize("call, field", [
    (lambda: popsim.cohort(n=2, steady_tol=2), "steady_tol"),
    (lambda: popsim.cohort(n=2, max_beats=1), "max_beats"),
    (lambda: popsim.cohort(n=2, chunk_size=0), "chunk_size"),
    (lambda: popsim.cohort(n=2, sets=["heart_period=1"]), "sets"),
    (lambda: popsim.cohort(n=2, sets={"heart_rat": 1.0}), "sets"),
    (lambda: popsim.sensitivity(samples=4), "area"),
    (lambda: popsim.plot("histogram"), "kind"),
    (lambda: popsim.plot("distributions"), "results"),
])
def test_errors_from_python_name_the_python_argument(call, field):
    with pytest.raises(InputError) as caught:
        call()
    assert caught.value.field == field
    assert str(caught.value).startswith(f"{field} must be")


def test_a_cohort_request_passes_each_check_once(monkeypatch, tmp_path):
    """The output, the executor, the request and the interrupted-run store are each checked
    once on the way from popsim.cohort (or the command line) to the kernel."""
    from popsim.api import schedule
    from popsim.io.chunks import ChunkStore
    from popsim.virtual_cohort.request import CohortRequest

    calls = {"output": 0, "executor": 0, "request": 0, "store": 0}

    def counting(name, function):
        def counted(*args, **kwargs):
            calls[name] += 1
            return function(*args, **kwargs)
        return counted

    monkeypatch.setattr(schedule, "check_run_output",
                        counting("output", schedule.check_run_output))
    monkeypatch.setattr(schedule.Executor, "check",
                        counting("executor", schedule.Executor.check))
    monkeypatch.setattr(CohortRequest, "__post_init__",
                        counting("request", CohortRequest.__post_init__))
    monkeypatch.setattr(ChunkStore, "check", classmethod(counting(
        "store", ChunkStore.check.__func__)))
    popsim.cohort(n=2, grade="severe", valve="M1", max_beats=4, start="paper",
                  out=tmp_path / "c.parquet")
    assert calls == {"output": 1, "executor": 1, "request": 1, "store": 1}


def test_bench_from_python_reports_and_writes_json_only_when_asked(monkeypatch, tmp_path):
    """popsim.bench's wiring (the benchmark itself is measured by benchmarks/, not here): the
    report lines, the JSON written only where out is given, an existing one kept without
    overwrite."""
    import json

    from popsim.baselines import comparison
    result = {"matched": [{"valve": "M1", "case": 1, "method": "scipy RK45", "ratio": None,
                           "popsim_error": 1e-6}], "rows": []}
    monkeypatch.setattr(comparison, "run_benchmark", lambda quick, log: result)
    lines = []
    assert popsim.bench(quick=True, report=lines.append) == result
    assert lines[0].startswith("popsim bench --quick") and "never as accurate" in lines[1]
    assert list(tmp_path.iterdir()) == []
    out = tmp_path / "bench.json"
    popsim.bench(out=out)
    assert json.loads(out.read_text()) == result
    with pytest.raises(InputError) as refused:
        popsim.bench(out=out)
    assert refused.value.field == "out"


def test_a_member_s_waveforms_are_titled_by_the_member_not_the_file(severe):
    frame, out = severe
    title = popsim.plot("waveforms", member=f"{out}:2").get_suptitle()
    assert f"member 2, severe, M1, aortic valve area {frame.area_cm2[2]:.2f} cm²" in title
    assert str(out) not in title
