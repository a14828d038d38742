"""The Python API checks what it is given as the command line does:
a clear InputError naming the argument, before any work."""

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import popsim
from popsim.errors import InputError
from popsim.model.cases import patient_vector
from popsim.model.parameters import PARAMETER_INDEX


def vector_with(**changes):
    vector = patient_vector(1)
    for name, value in changes.items():
        vector[PARAMETER_INDEX[name]] = value
    return vector


@pytest.mark.parametrize("parameters, words", [
    (vector_with(heart_period=-1.0), r"heart_period must be in \(0.2, 3\] s \(got -1.0\)"),
    (vector_with(heart_period=1e-9), r"heart_period must be in \(0.2, 3\] s"),
    (np.full(patient_vector(1).size, np.nan), r"must be in .* \(got nan\)"),
    (patient_vector(1)[:3], r"parameters must be a vector of the \d+ model parameters .*"
                            r"shape \(3,\)"),
    ("abc", r"parameters must be a vector of the \d+ model parameters"),
])
def test_a_parameter_vector_is_checked_as_set_and_member_are(parameters, words):
    with pytest.raises(InputError, match=words):
        popsim.simulate(parameters=parameters)


@pytest.mark.parametrize("call, words", [
    (lambda: popsim.cohort(n=1, grade="mild", threads=1.5), r"threads must be an integer"),
    (lambda: popsim.cohort(n=1, grade="mild", threads="2"), r"threads must be an integer"),
    (lambda: popsim.cohort(n=1, grade="mild", spec=5), r"spec must be a definition file's "
                                                        r"path or a shipped definition's name"),
    (lambda: popsim.cohort(n=1, grade="mild", resume=True), r"resume must be given with out"),
    (lambda: popsim.read(None), r"must be the path of a popsim results file \(got 'NoneType'"),
])
def test_the_api_refuses_arguments_of_the_wrong_type_by_name(call, words):
    with pytest.raises(InputError, match=words):
        call()


def test_crafted_metadata_is_read_as_damaged_not_as_a_crash(tmp_path):
    """A results file whose popsim.request is JSON nested 100,000 deep."""
    deep = "[" * 100_000 + "]" * 100_000
    path = tmp_path / "crafted.parquet"
    table = pa.table({"x": [1.0]}).replace_schema_metadata({"popsim.request": deep})
    pq.write_table(table, path)
    frame = popsim.read(path)
    assert frame.attrs["popsim"]["request"] == deep  # left as the text it is
    from popsim.virtual_cohort.saved_member import read_member
    with pytest.raises(InputError, match="popsim.request metadata is damaged"):
        read_member(f"{path}:0")


def test_a_manifest_nested_too_deeply_is_damaged(tmp_path):
    from popsim.io.files import load_json
    with pytest.raises(ValueError, match="nested too deeply"):
        load_json("[" * 100_000 + "]" * 100_000)
    assert load_json(json.dumps({"a": [1]})) == {"a": [1]}
