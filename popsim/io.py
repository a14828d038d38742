"""Parquet output with units and provenance in the schema metadata."""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import pyarrow as pa
import pyarrow.parquet as pq

import popsim
from popsim.simulation import WAVEFORM_UNITS


def _unit_of_waveform_column(name: str) -> str:
    if name in WAVEFORM_UNITS:
        return WAVEFORM_UNITS[name]
    for prefix in sorted(WAVEFORM_UNITS, key=len, reverse=True):
        if name.startswith(prefix + "_"):
            return WAVEFORM_UNITS[prefix]
    return ""


def provenance() -> dict[str, str]:
    return {
        "popsim_version": popsim.__version__,
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "python": platform.python_version(),
        "cpu": platform.processor() or platform.machine(),
    }


def current_umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to, renamed into place when the block ends
    without an error (removed otherwise), so that a file under the final name is always
    complete."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp's 0600 would outlive the rename
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_table_atomically(table: pa.Table, path: Path) -> None:
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def write_waveform(result, path: Path) -> None:
    """The last beat of a simulation as Parquet: one row per accepted point."""
    frame = result.waveform
    table = pa.Table.from_pandas(frame, preserve_index=False)
    units = {name: _unit_of_waveform_column(name) for name in frame.columns}
    meta = {
        "popsim.units": json.dumps(units),
        "popsim.valve": result.valve,
        "popsim.summary": json.dumps(result.summary),
        **{f"popsim.{k}": v for k, v in provenance().items()},
    }
    table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                           **{k.encode(): v.encode() for k, v in meta.items()}})
    write_table_atomically(table, path)
