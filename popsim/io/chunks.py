"""A run's finished chunks on disk, so that an interrupted run loses nothing and resumes.

While a run goes on, every finished chunk is a complete Parquet file of its own in
``OUT.parts/`` (written to a temporary name and renamed, so a kill never leaves half a chunk),
next to a manifest with the run's fingerprint (everything that decides its rows). At the end
the chunks become the row groups of ``OUT``, written to a temporary file and renamed into
place: a file under the final name is always complete. Each chunk's SHA-256 is appended to
``OUT.parts/checksums.txt`` once it is in place. A resume reads the manifest, keeps the chunks
already there whose checksum matches (a chunk changed on disk since, by a bit, is computed
again) and computes the rest. The store knows tables and fingerprints, not what made them.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import warnings
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from popsim.errors import InputError, PopsimWarning
from popsim.io.files import (
    atomic_path, encoded_metadata, load_json, numbered_name, numbered_pattern,
    write_table_atomically,
)
from popsim.io.guard import PARTS_SUFFIX, arrow_path

MANIFEST = "manifest.json"
CHECKSUMS = "checksums.txt"  # one line per saved chunk: NAME SHA256, appended


def file_digest(path: Path) -> str:
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def parts_directory(out: Path) -> Path:
    return Path(out).with_name(Path(out).name + PARTS_SUFFIX)


class ChunkStore:
    """The ``OUT.parts/`` directory of a run in progress."""

    # What OUT becomes: "file" (this store: one Parquet file) or "dataset" (the Dask run's
    # directory, popsim.cluster.dataset). Recorded in the manifest only when not "file", so a local
    # manifest reads as before; a resume by the other kind of run is refused by name.
    layout = "file"
    stem = "chunk"  # the saved pieces are STEM-000000.parquet, ... (numbered_name)

    def __init__(self, out: Path, fingerprint: dict, resume: bool, keep: bool | None = None):
        """Take over ``OUT.parts/`` (the caller holds OUT's lock): keep it for a resume of
        the run whose ``fingerprint`` (everything that decides the rows) is recorded there,
        start it afresh where nothing of value is in it. ``keep``: what ``check`` said when
        the run was prepared (None: ask it now)."""
        self.out = Path(out)
        self.dir = parts_directory(self.out)
        self.fingerprint = self.fingerprint_of(fingerprint)
        if keep is None:
            keep = self.check(self.out, fingerprint, resume)
        if self.dir.exists() and not keep:
            shutil.rmtree(self.dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        manifest = self.dir / MANIFEST
        if not manifest.exists():
            (self.dir / CHECKSUMS).touch()  # a run that keeps checksums, before any chunk
            with atomic_path(manifest) as tmp:
                tmp.write_text(json.dumps(self.fingerprint, indent=1, sort_keys=True))

    @classmethod
    def fingerprint_of(cls, fingerprint: dict) -> dict:
        """The run's fingerprint as the manifest records it (with this store's layout)."""
        return fingerprint if cls.layout == "file" else {**fingerprint, "layout": cls.layout}

    @classmethod
    def saved_parts(cls, out: Path) -> list[Path]:
        folder = parts_directory(out)
        return sorted(folder.glob(numbered_pattern(cls.stem))) if folder.is_dir() else []

    @classmethod
    def check_parts(cls, out: Path, resume: bool) -> None:
        parts = parts_directory(out)
        if parts.exists() and not parts.is_dir():
            raise InputError("out", f"a path whose {parts.name} is free (it is a file)", str(out))
        if cls.saved_parts(out) and not resume:
            raise InputError("resume", f"given to continue the interrupted run in {parts} "
                             "(or remove that directory to start again)")

    @classmethod
    def check(cls, out: Path, fingerprint: dict, resume: bool) -> bool:
        """Whether ``OUT.parts/`` is to be kept (a resume of this run with saved chunks),
        or an InputError saying why the run cannot start. Reads only."""
        out = Path(out)
        folder = parts_directory(out)
        cls.check_parts(out, resume)
        if not resume:
            return False
        if not folder.exists():
            if out.exists():
                raise InputError("resume", f"an interrupted run: {out} is already complete")
            return False
        saved = cls.saved_parts(out)
        manifest = folder / MANIFEST
        try:
            recorded = load_json(manifest.read_text())
            if not isinstance(recorded, dict):
                raise ValueError("not a JSON object")
        except FileNotFoundError:
            if not saved:
                return False
            raise InputError("resume", f"a run whose manifest is there: {folder} holds "
                             f"{len(saved)} saved chunks but no {MANIFEST}, so the request "
                             "that made them is unknown (remove that directory to start "
                             "again)") from None
        except (OSError, ValueError) as err:
            if not saved:
                return False
            raise InputError("resume", f"a run with a readable manifest: {manifest} is "
                             f"damaged ({err}; remove {folder} to start again)") from None
        if recorded.get("layout", "file") != cls.layout:
            started = "dask" if recorded.get("layout") == "dataset" else "local"
            raise InputError("scheduler", f"{started} to resume the run in {folder} (it "
                             f"was started with --scheduler {started})")
        for key, value in cls.fingerprint_of(fingerprint).items():
            if json.dumps(recorded.get(key), sort_keys=True) != json.dumps(value,
                                                                           sort_keys=True):
                raise InputError("resume", f"the same request as the run in {folder} "
                                 f"({key} was {recorded.get(key)!r})", value)
        return True

    def path(self, index: int) -> Path:
        return self.dir / numbered_name(self.stem, index)

    def done(self, bounds: list[tuple[int, int]]) -> set[int]:
        """The chunks already saved whole; a damaged one (unreadable, or with the wrong row
        count) is removed, named in a warning, and computed again."""
        done, damaged = set(), []
        recorded = self.recorded_digests()
        for index, (lo, hi) in enumerate(bounds):
            path = self.path(index)
            if not path.exists():
                continue
            try:
                whole = pq.read_metadata(arrow_path(path)).num_rows == hi - lo and (
                    recorded is None or recorded.get(path.name) == file_digest(path))
            except (OSError, pa.ArrowInvalid):
                whole = False
            if whole:
                done.add(index)
            else:
                damaged.append(path.name)
                path.unlink()
        if damaged:
            warnings.warn(f"{len(damaged)} saved parts of {self.dir} were damaged and are "
                          f"computed again: {', '.join(damaged[:5])}"
                          + (" ..." if len(damaged) > 5 else ""), PopsimWarning, stacklevel=2)
        return done

    def save(self, index: int, table: pa.Table) -> None:
        write_table_atomically(table, self.path(index))
        self.record_digest(self.path(index))

    def record_digest(self, path: Path) -> None:
        """Append the SHA-256 of a chunk now in place to CHECKSUMS (a crash before the line is
        whole leaves the chunk unrecorded: computed again)."""
        line = f"{path.name} {file_digest(path)}\n"
        with open(self.dir / CHECKSUMS, "a") as handle:
            handle.write(line)
            handle.flush()
            os.fsync(handle.fileno())

    def recorded_digests(self) -> dict[str, str] | None:
        """{chunk name: SHA-256} of CHECKSUMS; None for a run that kept none (started by a
        popsim before checksums, whose chunks are checked by their row counts only)."""
        try:
            text = (self.dir / CHECKSUMS).read_text()
        except FileNotFoundError:
            return None
        digests = {}
        for line in text.splitlines():
            name, _, digest = line.partition(" ")
            if len(digest) == 64:
                digests[name] = digest
        return digests

    def finish(self, n_chunks: int, metadata: dict[str, str]) -> None:
        """All chunks as the row groups of the final file, renamed into place."""
        first = pq.read_table(arrow_path(self.path(0)))
        schema = first.schema.with_metadata(encoded_metadata(metadata))
        with atomic_path(self.out) as tmp, pq.ParquetWriter(tmp, schema) as writer:
            for i in range(n_chunks):
                table = first if i == 0 else pq.read_table(arrow_path(self.path(i)))
                writer.write_table(table.cast(schema), row_group_size=max(table.num_rows, 1))
        shutil.rmtree(self.dir)
