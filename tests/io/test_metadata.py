"""A popsim file's metadata: one encoder (popsim.io.files.popsim_metadata) writes every entry
under the popsim. prefix, and popsim.read gives the JSON ones back parsed."""

import json

import pyarrow as pa

import popsim
from popsim.io.files import (
    METADATA_PREFIX, PARTS_PATTERN, REQUEST_KEY, part_name, popsim_metadata, with_metadata,
    write_table_atomically,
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


def test_read_gives_back_the_json_entries_parsed(tmp_path):
    table = pa.table({"x": [1.0, 2.0]})
    meta = popsim_metadata({"units": {"x": "1"}, "posterior": {"walkers": 8},
                            "calibration": {"effective_size": 3.5}, "valve": "M3"})
    path = tmp_path / "t.parquet"
    write_table_atomically(with_metadata(table, meta), path)
    about = popsim.read(path).attrs["popsim"]
    assert about["posterior"] == {"walkers": 8}
    assert about["calibration"] == {"effective_size": 3.5}
    assert about["valve"] == "M3"


def test_a_part_name_matches_the_parts_pattern(tmp_path):
    for index in (0, 7, 123456):
        (tmp_path / part_name(index)).touch()
    assert len(list(tmp_path.glob(PARTS_PATTERN))) == 3
    assert sorted(p.name for p in tmp_path.glob(PARTS_PATTERN))[0] == "part-000000.parquet"
