"""Parquet output with units and provenance in the schema metadata."""

from __future__ import annotations

import errno
import functools
import json
import os
import platform
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import pyarrow as pa
import pyarrow.parquet as pq

from popsim._version import __version__
from popsim.errors import RunFailed
from popsim.io.guard import arrow_path, name_max


# A popsim file's schema metadata: every key under this prefix, JSON where not text.
METADATA_PREFIX = "popsim."
REQUEST_KEY = METADATA_PREFIX + "request"   # what made the rows (a cohort's request)
PARTS_STEM = "part"                         # the parts of a dataset directory
PIECES_LIMIT = 10**6   # pieces of one run: six digits, so that their names sort in order


def numbered_name(stem: str, index: int) -> str:
    """The file name of piece ``index`` (below PIECES_LIMIT) of a run saved in pieces:
    STEM-000042.parquet."""
    return f"{stem}-{index:06d}.parquet"


def numbered_pattern(stem: str) -> str:
    """The glob of every piece named by numbered_name; the pieces sort by name in order."""
    return f"{stem}-*.parquet"


PARTS_PATTERN = numbered_pattern(PARTS_STEM)


def popsim_metadata(entries: dict[str, object], command: str | None = None) -> dict[str, str]:
    """A file's popsim metadata: its provenance, ``command`` where given (what the user
    typed), then ``entries``, each key under METADATA_PREFIX and each value that is not text
    as JSON."""
    meta = {**provenance(), **({} if command is None else {"command": command}), **entries}
    return {METADATA_PREFIX + key: value if isinstance(value, str) else json.dumps(value)
            for key, value in meta.items()}


def provenance() -> dict[str, str]:
    """What made a file: popsim's version and git commit (where it runs from a clone), the
    command, the numerical libraries' versions, Python and the CPU."""
    import numba
    import numpy
    return {
        "popsim_version": __version__,
        "git_commit": git_commit(),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numpy": numpy.__version__,
        "pyarrow": pa.__version__,
        "platform": platform.platform(),
        "cpu": cpu_model(),
    }


@functools.cache
def cpu_model() -> str:
    """The CPU's model name (Linux /proc/cpuinfo, macOS sysctl), else the architecture."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    try:
        found = subprocess.run(["sysctl", "-n", "machdep.cpu.brand_string"],
                               capture_output=True, text=True, timeout=2)
        if found.returncode == 0 and found.stdout.strip():
            return found.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return platform.processor() or platform.machine()


@functools.cache
def git_commit() -> str:
    """The commit of the clone popsim runs from ("+" if it has changes), "" for an install."""
    source = Path(__file__).resolve().parents[2]  # popsim/io/files.py in a clone
    if not (source / ".git").exists():
        return ""
    try:
        head = subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"],
                              capture_output=True, text=True, timeout=5)
        if head.returncode != 0:
            return ""
        dirty = subprocess.run(["git", "-C", str(source), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=5)
        return head.stdout.strip() + ("+" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return ""


JSON_METADATA_LIMIT = 2 ** 20  # bytes: popsim's own metadata and manifests are a few KB


def load_json(text: str | bytes):
    """JSON popsim wrote (metadata, manifests), read with a size and depth limit: a ValueError
    for a crafted entry (larger than JSON_METADATA_LIMIT, or nested too deeply for Python),
    which each caller already reads as a damaged one."""
    if len(text) > JSON_METADATA_LIMIT:
        raise ValueError(f"larger than {JSON_METADATA_LIMIT:,} bytes")
    try:
        return json.loads(text)
    except RecursionError:
        raise ValueError("nested too deeply") from None


def current_umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


TEMPORARY_SUFFIX = ".partial"
TEMPORARY_EXTRA = len("..") + 8 + len(TEMPORARY_SUFFIX)  # mkstemp's dots, 8 random, suffix


def _name_that_fits(path: Path) -> str:
    """path's name, cut so that its temporary name (``.NAME.XXXXXXXX.partial``) is no longer
    than the file system takes: a name that fits as it is gets a temporary name that fits."""
    room = name_max(path.parent) - TEMPORARY_EXTRA
    name = path.name
    while len(os.fsencode(name)) > room:
        name = name[:-1]  # by characters, so that a multibyte one is never split
    return name


def disk_full(err: OSError) -> bool:
    """Whether ``err`` is a full disk or quota (Arrow's errors carry it in their text)."""
    return err.errno in (errno.ENOSPC, errno.EDQUOT) or any(
        words in str(err) for words in ("No space left on device", "Disk quota exceeded"))


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to, renamed into place when the block ends
    without an error (removed otherwise), so that a file under the final name is always
    complete. A full disk is said in one line (RunFailed), the file there before left whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{_name_that_fits(path)}.", suffix=TEMPORARY_SUFFIX,
                               dir=arrow_path(path.parent))
    os.close(fd)
    os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp's 0600 would outlive the rename
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        if disk_full(err):
            raise RunFailed(f"cannot write {path}: the disk holding {path.parent.resolve()} is "
                            f"full ({err.strerror}); nothing there was replaced") from None
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_table_atomically(table: pa.Table, path: Path) -> None:
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def write_csv_atomically(table: pa.Table, path: Path) -> None:
    """A table as CSV (categories as their names), renamed into place when complete."""
    import pyarrow.csv as pa_csv
    plain = table.cast(pa.schema([
        pa.field(f.name, f.type.value_type if pa.types.is_dictionary(f.type) else f.type)
        for f in table.schema]))
    with atomic_path(path) as tmp:
        pa_csv.write_csv(plain, tmp)


def encoded_metadata(meta: dict[str, str]) -> dict[bytes, bytes]:
    """Text metadata as Arrow's schema holds it: UTF-8 keys and values."""
    return {key.encode(): value.encode() for key, value in meta.items()}


def with_metadata(table: pa.Table, meta: dict[str, str]) -> pa.Table:
    """The table with ``meta`` added to its schema's metadata (text keys and values)."""
    return table.replace_schema_metadata({**(table.schema.metadata or {}),
                                          **encoded_metadata(meta)})
