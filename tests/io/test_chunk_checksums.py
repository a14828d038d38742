"""A saved chunk is kept on resume only if it is the chunk that was saved: its SHA-256 is
recorded when it is in place."""

import numpy as np
import pyarrow as pa
import pytest

from popsim.errors import PopsimWarning
from popsim.io.chunks import CHECKSUMS, ChunkStore

BOUNDS = [(0, 100), (100, 200), (200, 300)]


def saved_store(tmp_path):
    store = ChunkStore(tmp_path / "c.parquet", {"n": 300}, resume=False)
    for i, (lo, hi) in enumerate(BOUNDS):
        store.save(i, pa.table({"x": np.arange(lo, hi, dtype=float)}))
    return store


def test_a_chunk_changed_on_disk_by_one_bit_is_computed_again(tmp_path):
    store = saved_store(tmp_path)
    path = store.path(1)
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0x01  # in the column's data page, far from the footer
    path.write_bytes(bytes(data))
    again = ChunkStore(tmp_path / "c.parquet", {"n": 300}, resume=True)
    with pytest.warns(PopsimWarning, match=r"1 saved parts .* damaged .*chunk-000001"):
        assert again.done(BOUNDS) == {0, 2}
    assert not path.exists()


def test_chunks_whose_checksums_are_there_are_kept(tmp_path):
    saved_store(tmp_path)
    again = ChunkStore(tmp_path / "c.parquet", {"n": 300}, resume=True)
    assert again.done(BOUNDS) == {0, 1, 2}
    lines = (again.dir / CHECKSUMS).read_text().splitlines()
    assert [line.split()[0] for line in lines] == [again.path(i).name for i in range(3)]


def test_a_chunk_saved_but_not_recorded_is_computed_again(tmp_path):
    """A crash between a chunk's rename and its checksum line: the chunk is not trusted."""
    store = saved_store(tmp_path)
    (store.dir / CHECKSUMS).write_text("".join(
        line + "\n" for line in (store.dir / CHECKSUMS).read_text().splitlines()[:2]))
    again = ChunkStore(tmp_path / "c.parquet", {"n": 300}, resume=True)
    with pytest.warns(PopsimWarning, match="chunk-000002"):
        assert again.done(BOUNDS) == {0, 1}
