"""A popsim file's metadata: one encoder (popsim.io.files.popsim_metadata) writes every entry
under the popsim. prefix, and popsim.read gives the JSON ones back parsed."""

import json

import pyarrow as pa
import pytest

import popsim
from popsim.errors import InputError
from popsim.io.files import (
    METADATA_PREFIX, PARTS_PATTERN, PARTS_STEM, PIECES_LIMIT, REQUEST_KEY, numbered_name,
    popsim_metadata, with_metadata, write_table_atomically,
)


def test_every_entry_is_prefixed_text_and_json_where_it_is_not_text():
    meta = popsim_metadata({"seed": "3", "units": {"a": "mL"}, "request": [1, 2]}, "popsim x")
    assert all(key.startswith(METADATA_PREFIX) for key in meta)
    assert all(isinstance(value, str) for value in meta.values())
    assert meta["popsim.seed"] == "3"
    assert json.loads(meta["popsim.units"]) == {"a": "mL"}
    assert json.loads(meta[REQUEST_KEY]) == [1, 2]
    assert meta["popsim.command"] == "popsim x"   # the caller's command over sys.argv's
    assert meta["popsim.popsim_version"] == popsim.__version__


def test_read_gives_back_the_json_entries_parsed_and_the_rest_as_text(tmp_path):
    table = pa.table({"x": [1.0, 2.0]})
    meta = popsim_metadata({"units": {"x": "1"}, "request": {"n": 2},
                            "posterior": {"walkers": 8}, "valve": "M3"})
    path = tmp_path / "t.parquet"
    write_table_atomically(with_metadata(table, meta), path)
    about = popsim.read(path).attrs["popsim"]
    assert about["units"] == {"x": "1"} and about["request"] == {"n": 2}
    assert json.loads(about["posterior"]) == {"walkers": 8}
    assert about["valve"] == "M3"


def test_numbered_pieces_sort_in_order_below_the_limit(tmp_path):
    indices = [0, 7, 10, 99_999, 100_000, PIECES_LIMIT - 1]
    for index in reversed(indices):
        (tmp_path / numbered_name(PARTS_STEM, index)).touch()
    found = sorted(p.name for p in tmp_path.glob(PARTS_PATTERN))
    assert found == [numbered_name(PARTS_STEM, index) for index in indices]


def test_a_run_of_a_million_chunks_is_refused_by_chunk_size():
    from popsim.virtual_cohort.request import CohortRequest
    with pytest.raises(InputError) as error:
        CohortRequest(n=PIECES_LIMIT, grade="severe", chunk_size=1)
    assert error.value.field == "chunk_size"
    CohortRequest(n=PIECES_LIMIT - 1, grade="severe", chunk_size=1)
