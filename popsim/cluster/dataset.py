"""Cohort results as a partitioned Parquet dataset: one file per partition, for Dask runs.

While the run goes on, ``OUT.parts/`` holds ``part-NNNNNN.parquet`` files (each written to a
temporary name and renamed, so a kill never leaves half a partition) beside the same manifest
as a local run's chunks (popsim.io.chunks.ChunkStore), so ``--resume`` keeps what is
there. At the end the directory gets the dataset's ``_common_metadata`` (the schema with
popsim's metadata) and ``_metadata`` (that schema plus every partition's row groups) and is
renamed to ``OUT``: a directory under the final name is always complete. Partition files are
named by index, so the dataset read in file-name order lists the members in order.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from popsim.errors import InputError
from popsim.io.files import (
    PARTS_STEM, REQUEST_KEY, atomic_path, encoded_metadata,
)
from popsim.io.chunks import CHECKSUMS, MANIFEST, ChunkStore
from popsim.io.guard import arrow_path

COMMON_METADATA = "_common_metadata"
METADATA = "_metadata"


def check_replaceable(out: Path) -> None:
    """A dataset may replace a file (as a local run replaces its file) or an earlier popsim
    dataset, never a directory of something else."""
    out = Path(out)
    if not out.is_dir():
        return
    common = out / COMMON_METADATA
    meta = pq.read_schema(arrow_path(common)).metadata if common.is_file() else None
    if not meta or REQUEST_KEY.encode() not in meta:
        raise InputError("out", "a new path, a file or an earlier popsim dataset (it is a "
                         "directory popsim did not write)", str(out))


class DatasetStore(ChunkStore):
    """``OUT.parts/`` of a Dask run: partitions arrive as Parquet bytes from the workers."""

    layout = "dataset"
    stem = PARTS_STEM  # part-000000.parquet, ...: the dataset's files as readers glob them

    def save_bytes(self, index: int, data: bytes, rows: int) -> None:
        """One partition's Parquet file, checked for its row count, renamed into place."""
        found = pq.ParquetFile(pa.BufferReader(data)).metadata.num_rows
        if found != rows:
            raise RuntimeError(f"partition {index} came back with {found} rows, not {rows}")
        with atomic_path(self.path(index)) as tmp:
            tmp.write_bytes(data)
        self.record_digest(self.path(index))

    def finish(self, n_parts: int, metadata: dict[str, str]) -> None:
        """The dataset's metadata files, then the directory renamed to OUT."""
        parts = [self.path(i) for i in range(n_parts)]
        schema = pq.read_schema(arrow_path(parts[0])).with_metadata(encoded_metadata(metadata))
        footers = []
        for part in parts:
            footer = pq.read_metadata(arrow_path(part))
            footer.set_file_path(part.name)  # relative to _metadata, so the dataset can move
            footers.append(footer)
        pq.write_metadata(schema, self.dir / COMMON_METADATA)
        pq.write_metadata(schema, self.dir / METADATA, metadata_collector=footers)
        for leftover in self.dir.glob(".*.partial"):  # of a write a kill interrupted
            leftover.unlink()
        (self.dir / MANIFEST).unlink()
        (self.dir / CHECKSUMS).unlink(missing_ok=True)  # the run's, not the dataset's
        _replace_directory(self.dir, self.out)


def _replace_directory(source: Path, out: Path) -> None:
    """Rename ``source`` to ``out``; an earlier ``out`` is first moved aside, so no reader ever
    sees a mixture of the old and the new."""
    aside = None
    if out.exists() or out.is_symlink():
        aside = out.with_name(f".{out.name}.replaced-{os.getpid()}")
        os.replace(out, aside)
    os.replace(source, out)
    if aside is not None:
        if aside.is_dir() and not aside.is_symlink():
            shutil.rmtree(aside)
        else:
            aside.unlink()
