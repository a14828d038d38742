"""Cohorts on Dask: the rows of a local run in any partitioning, a lost worker, resume, errors.

The tests run on a distributed.LocalCluster of 2 worker processes started here (and stopped at
the end of the module), on the local cluster the command line starts itself, or on none.
"""

import os
import signal
import socket
import subprocess
import sys

import pandas as pd
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
from helpers import run_popsim

distributed = pytest.importorskip("distributed")  # CI installs it: popsim[test] includes dask
pytestmark = pytest.mark.slow  # a cluster of worker processes: .ci/run runs them apart

from popsim.analysis.summaries import read_results  # noqa: E402
from popsim.virtual_cohort.request import CohortRequest  # noqa: E402
from popsim.progress import Progress  # noqa: E402
from popsim.cluster.worker import warm_kernels, worker_stats  # noqa: E402
from popsim.cluster.client import run_on_dask  # noqa: E402
from popsim.errors import InputError  # noqa: E402
from popsim.virtual_cohort.saved_member import simulate_member_row  # noqa: E402
from popsim.virtual_cohort.run import run_to_parquet  # noqa: E402

# M1 with few beats: the fastest members (the kill test uses M3, whose partitions take long
# enough to be running when the worker dies)
FAST = dict(grade="severe", valve="M1", max_beats=6)


@pytest.fixture(scope="module")
def client():
    warm_kernels()  # into the on-disk cache first: the workers load it, none compiles
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        yield client


class CountingProgress(Progress):
    """Members found saved at the start, and partitions computed."""
    kept = computed = 0

    def begin(self, already):
        super().begin(already)
        self.kept = already

    def update(self, finished, final=False):
        super().update(finished, final)
        self.computed += finished > 0


def local_frame(request, tmp_path):
    out = tmp_path / "local.parquet"
    run_to_parquet(request, out)
    return pd.read_parquet(out)


def dataset_files(out):
    return sorted(p.name for p in out.iterdir())


def test_rows_equal_a_local_run_in_any_partitioning(client, tmp_path):
    local = local_frame(CohortRequest(n=14, seed=4, chunk_size=5, **FAST), tmp_path)
    for partition in (3, 14, 4):  # 5 partitions (the last of 2 members), 1, 4
        out = tmp_path / f"p{partition}.parquet"
        request = CohortRequest(n=14, seed=4, chunk_size=partition, **FAST)
        assert run_on_dask(request, out, client) == out
        n_parts = -(-14 // partition)
        assert dataset_files(out) == ["_common_metadata", "_metadata", *(
            f"part-{i:06d}.parquet" for i in range(n_parts))]
        assert not out.with_name(out.name + ".parts").exists()
        frame = pd.read_parquet(out)  # the directory, read as one table in member order
        pd.testing.assert_frame_equal(local, frame, check_exact=True)
        via_metadata = ds.parquet_dataset(out / "_metadata").to_table().to_pandas()
        pd.testing.assert_frame_equal(local, via_metadata, check_exact=True)
    # popsim's own readers: analyze and plot take the directory, simulate --member a part or
    # the directory, rows counted over the parts
    pd.testing.assert_frame_equal(read_results(tmp_path / "local.parquet"), read_results(out),
                                  check_exact=True)
    again = simulate_member_row(f"{out}/part-000001.parquet:1")  # member 5: 4 per partition
    assert again.summary["ao_mean_gradient_mmhg"] == local.ao_mean_gradient_mmhg[5]
    for row in (5, 13):
        again = simulate_member_row(f"{out}:{row}")
        assert again.summary["ao_mean_gradient_mmhg"] == local.ao_mean_gradient_mmhg[row]
    with pytest.raises(InputError, match=r"a row in \[0, 13\]"):
        simulate_member_row(f"{out}:14")
    # the dataset's schema metadata is the local file's (units, seed, definition, request)
    local_meta = pq.read_schema(tmp_path / "local.parquet").metadata
    meta = pq.read_schema(out / "_common_metadata").metadata
    for key in (b"popsim.units", b"popsim.seed", b"popsim.cohort_definition"):
        assert meta[key] == local_meta[key], key
    # compiled (or loaded from the disk cache) once per worker process, not once per partition
    stats = client.run(worker_stats).values()
    assert all(s["kernel_loads"] == 1 and s["signatures"] == 1 for s in stats), stats
    assert max(s["partitions"] for s in stats) >= 2, stats


def test_duckdb_and_polars_read_the_dataset_as_one_table(client, tmp_path):
    request = CohortRequest(n=10, seed=6, chunk_size=3, **FAST)
    local = local_frame(request, tmp_path)
    out = run_on_dask(request, tmp_path / "d.parquet", client)
    duckdb = pytest.importorskip("duckdb")
    query = f"select * from read_parquet('{out}/*.parquet') order by member_id"
    result = duckdb.sql(query).arrow()
    table = result.read_all() if hasattr(result, "read_all") else result
    # DuckDB reads the categorical columns as text, the values the same
    categorical = [c for c in local if isinstance(local[c].dtype, pd.CategoricalDtype)]
    assert set(categorical) == {"grade", "valve_model", "sex", "status"}
    as_text = local.astype({c: str for c in categorical})
    duck = table.to_pandas()
    pd.testing.assert_frame_equal(as_text, duck.astype({c: str for c in categorical}),
                                  check_exact=True)
    polars = pytest.importorskip("polars")
    frame = polars.read_parquet(f"{out}/*.parquet").to_pandas()
    pd.testing.assert_frame_equal(as_text, frame.astype({c: str for c in categorical}),
                                  check_exact=True)


def test_a_worker_killed_mid_run_loses_no_row_and_doubles_none(client, tmp_path):
    request = CohortRequest(n=48, grade="severe", valve="M3", seed=8, chunk_size=4)
    pids = client.run(os.getpid)
    killed = {}

    class KillAWorkerAfterTheFirstPartition(Progress):
        def update(self, finished, final=False):
            super().update(finished, final)
            if finished and not killed:
                busy = [w for w, keys in client.processing().items() if keys and w in pids]
                killed.update(address=busy[0], pid=pids[busy[0]])
                os.kill(killed["pid"], signal.SIGKILL)

    out = run_on_dask(request, tmp_path / "k.parquet", client,
                      progress=KillAWorkerAfterTheFirstPartition(request.size, quiet=True))
    assert killed, "the run ended before a worker could be killed"
    with pytest.raises(ProcessLookupError):
        os.kill(killed["pid"], 0)
    frame = pd.read_parquet(out)
    assert frame.member_id.tolist() == list(range(48))  # every member, once, in order
    assert len(list(out.glob("part-*.parquet"))) == 12
    pd.testing.assert_frame_equal(local_frame(request, tmp_path), frame, check_exact=True)
    client.wait_for_workers(2, timeout=120)  # the nanny restarts it, for the tests that follow


def test_resume_skips_the_partitions_already_saved(client, tmp_path):
    request = CohortRequest(n=24, seed=9, chunk_size=3, **FAST)
    out = tmp_path / "r.parquet"
    parts = tmp_path / "r.parquet.parts"

    class InterruptAfterTwo(Progress):
        def update(self, finished, final=False):
            super().update(finished, final)
            if self.done >= 6:  # 2 partitions of 3 saved: Ctrl-C
                raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_on_dask(request, out, client, progress=InterruptAfterTwo(24, quiet=True))
    saved = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns)
             for p in parts.glob("part-*.parquet")}
    assert len(saved) == 2 and not out.exists()
    with pytest.raises(InputError) as refused:
        run_on_dask(request, out, client)
    assert refused.value.field == "resume"
    with pytest.raises(InputError) as other:  # a different request is refused by name
        run_on_dask(CohortRequest(n=24, seed=10, chunk_size=3, **FAST), out, client,
                    resume=True)
    assert other.value.field == "resume" and "seed" in other.value.allowed
    progress = CountingProgress(24, quiet=True)
    run_on_dask(request, out, client, resume=True, progress=progress)
    assert progress.kept == 6 and progress.computed == 6  # 2 partitions kept, 6 computed
    for name, (inode, mtime) in saved.items():  # the kept files themselves, untouched
        assert ((out / name).stat().st_ino, (out / name).stat().st_mtime_ns) == (inode, mtime)
    pd.testing.assert_frame_equal(local_frame(request, tmp_path), pd.read_parquet(out),
                                  check_exact=True)


def test_resume_with_every_partition_saved_only_finishes(client, tmp_path):
    request = CohortRequest(n=6, seed=11, chunk_size=3, **FAST)
    out = tmp_path / "f.parquet"

    class InterruptBeforeTheEnd(Progress):
        def update(self, finished, final=False):
            super().update(finished, final)
            if final:
                raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_on_dask(request, out, client, progress=InterruptBeforeTheEnd(6, quiet=True))
    assert len(list((tmp_path / "f.parquet.parts").glob("part-*.parquet"))) == 2
    progress = CountingProgress(6, quiet=True)
    run_on_dask(request, out, client, resume=True, progress=progress)
    assert progress.kept == 6 and progress.computed == 0
    pd.testing.assert_frame_equal(local_frame(request, tmp_path), pd.read_parquet(out),
                                  check_exact=True)


def test_command_line_on_an_existing_cluster(client, tmp_path):
    args = ["cohort", "--n", "9", "--grade", "severe", "--valve", "M1", "--max-beats", "6",
            "--seed", "12", "--quiet"]
    local = run_popsim(*args, "--out", tmp_path / "local.parquet")
    assert local.returncode == 0, local.stderr
    address = client.scheduler.address
    run = run_popsim(*args, "--scheduler", "dask", "--address", address, "--chunk-size", "2",
                     "--out", tmp_path / "dask.parquet")
    assert run.returncode == 0, run.stderr
    out = tmp_path / "dask.parquet"
    assert out.is_dir() and len(list(out.glob("part-*.parquet"))) == 5
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "local.parquet"),
                                  pd.read_parquet(out), check_exact=True)
    command = pq.read_schema(out / "_common_metadata").metadata[b"popsim.command"].decode()
    assert "--scheduler dask" in command and address in command
    # a local run may not resume a Dask run, nor the other way round
    (tmp_path / "x.parquet.parts").mkdir()
    (tmp_path / "x.parquet.parts" / "manifest.json").write_text('{"layout": "dataset"}')
    refused = run_popsim(*args, "--out", tmp_path / "x.parquet", "--resume")
    assert refused.returncode == 2 and "--scheduler" in refused.stderr, refused.stderr


def test_command_line_starts_its_own_cluster_and_leaves_nothing_running(tmp_path):
    psutil = pytest.importorskip("psutil")  # a dependency of distributed
    args = ["cohort", "--n", "6", "--grade", "severe", "--valve", "M1", "--max-beats", "6",
            "--seed", "13", "--chunk-size", "2"]
    mark = f"popsim-test-{os.getpid()}-{tmp_path.name}"  # inherited by every process it starts
    run = run_popsim(*args, "--scheduler", "dask", "--workers", "2",
                     "--out", tmp_path / "dask.parquet", env={"POPSIM_TEST_MARK": mark})
    assert run.returncode == 0, run.stderr
    assert "2 Dask workers" in run.stderr and "wrote" in run.stderr
    request = CohortRequest(n=6, seed=13, chunk_size=2, **FAST)
    pd.testing.assert_frame_equal(local_frame(request, tmp_path),
                                  pd.read_parquet(tmp_path / "dask.parquet"), check_exact=True)
    left = []
    for process in psutil.process_iter():
        try:
            if process.environ().get("POPSIM_TEST_MARK") == mark:
                left.append(process.pid)
        except (psutil.AccessDenied, psutil.NoSuchProcess, psutil.ZombieProcess):
            continue
    assert left == []


def unused_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_address_is_one_line_exit_2_and_writes_nothing(tmp_path):
    address = f"tcp://127.0.0.1:{unused_port()}"
    run = run_popsim("cohort", "--n", "4", "--scheduler", "dask", "--address", address,
                     "--quiet", cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "--address" in lines[0] and address in lines[0], run.stderr
    assert "reachable Dask scheduler" in lines[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, option", [
    (["--scheduler", "spark"], "--scheduler"),
    (["--address", "tcp://127.0.0.1:8786"], "--address"),       # without --scheduler dask
    (["--scheduler", "dask", "--workers", "0"], "--workers"),
    (["--scheduler", "dask", "--workers", "2", "--address", "tcp://127.0.0.1:8786"],
     "--workers"),
    (["--scheduler", "dask", "--address", "127.0.0.1:8786"], "--address"),  # no scheme
    (["--scheduler", "dask", "--address", "tcp://127.0.0.1"], "--address"),  # no port
])
def test_bad_dask_options_are_one_line_exit_2(tmp_path, args, option):
    run = run_popsim("cohort", "--n", "4", *args, "--quiet", cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and option in lines[0], run.stderr
    assert list(tmp_path.iterdir()) == []


def test_without_dask_installed_the_error_says_how_to_install_it(tmp_path):
    # distributed made unimportable, as on an install without the extra
    run = subprocess.run([sys.executable, "-c", "import sys; sys.modules['distributed'] = None; "
                          "from popsim.cli import main; main()", "cohort", "--n", "4",
                          "--scheduler", "dask",
                          "--quiet"], capture_output=True, text=True, cwd=tmp_path, timeout=300,
                         env=dict(os.environ))
    assert run.returncode == 2, run.stderr
    assert "--scheduler" in run.stderr and 'pip install "popsim[dask]"' in run.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_local_run_does_not_import_dask(tmp_path):
    code = ("import sys; from popsim import CohortRun; "
            "CohortRun(n=2, grade='severe', valve='M1', steady_tol=1e-3, max_beats=3, "
            "start='limit-cycle', chunk_size=2, out=sys.argv[1]).run(); "
            "assert 'distributed' not in sys.modules and 'dask' not in sys.modules")
    run = subprocess.run([sys.executable, "-c", code, str(tmp_path / "a.parquet")],
                         capture_output=True, text=True, timeout=300,
                         env=dict(os.environ))
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "a.parquet").is_file()


def test_popsim_cohort_on_dask_gives_the_rows_of_a_local_run(client, tmp_path):
    """popsim.cohort and popsim.sweep schedule on Dask from Python: a client of one's own, or a
    local cluster of workers the call starts (scheduler="dask", workers=2); the rows are the
    local run's."""
    import popsim
    options = dict(n=8, seed=5, chunk_size=3, **FAST)
    local = popsim.cohort(**options)
    on_client = popsim.cohort(**options, client=client)
    pd.testing.assert_frame_equal(local, on_client, check_exact=True)
    out = tmp_path / "w.parquet"
    started = popsim.cohort(**options, scheduler="dask", workers=2, out=out)
    pd.testing.assert_frame_equal(local, started, check_exact=True)
    assert out.is_dir() and (out / "_metadata").exists()  # a dataset, as the command writes
    sweep = dict(areas=[0.7, 1.1], n=4, seed=2, valve="M1", max_beats=6)
    pd.testing.assert_frame_equal(popsim.sweep(**sweep), popsim.sweep(**sweep, client=client),
                                  check_exact=True)
    with pytest.raises(InputError, match="client must be given without address and workers"):
        popsim.cohort(**options, client=client, workers=2)
    with pytest.raises(InputError, match="device must be cpu with the dask scheduler"):
        popsim.cohort(**options, client=client, device="cuda")


def test_a_trial_on_dask_gives_the_rows_of_a_local_trial(client, tmp_path):
    """popsim.implant with a client: the pairs' members run on the workers, this process
    writes the file, and the rows are a local trial's."""
    import popsim
    cohort = tmp_path / "severe.parquet"
    popsim.cohort(n=12, grade="severe", seed=3, valve="M1", out=cohort)
    local = popsim.implant(cohort, ["sapien3", "evolut_pro"], seed=1, chunk_size=5)
    remote = popsim.implant(cohort, ["sapien3", "evolut_pro"], seed=1, chunk_size=5,
                            client=client)
    pd.testing.assert_frame_equal(local, remote, check_exact=True)
    assert (local.status == "ok").sum() > 0
