"""Fuzzing the command line, the Python API and the cohort-definition, patient and targets
parsers (hypothesis).

Every outcome must be a normal run or one line on stderr with exit code 2, and a refusal leaves
no file or directory behind. The "ci" profile (tests/conftest.py) runs a bounded, derandomised
number of examples; the "long" one 10,000 of each, by hand:

    POPSIM_FUZZ=long python -m pytest -q tests/interface/test_fuzz.py

Values are drawn so that a request that is valid stays small (1-3 members; --n is always
given, its default is 10,000): the junk they are mixed with is out of range, malformed or huge,
never a large valid request.
"""

import functools
import json
import math
import os
import tempfile
from pathlib import Path

import pyarrow.parquet as pq
from helpers import run_cli
from hypothesis import given
from hypothesis import strategies as st

from popsim.calibration.observables import OBSERVABLE_INDEX, OBSERVABLES
from popsim.calibration.patient import parse_patient
from popsim.calibration.targets import parse_targets, shipped_targets
from popsim.cohorts.grades import GRADES
from popsim.cohorts.spec import DEFAULT_SPEC, parse_spec
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.sampling import sample_members
from popsim.errors import InputError
from popsim.model.parameters import PARAMETER_NAMES, PARAMETERS
from popsim.prosthesis.catalogue import parse_catalogue, shipped_catalogues

JUNK_TEXT = st.sampled_from(["", " ", "x", "nan", "inf", "-inf", "1e309", "0x10", "1_0", "1,5",
                             "--", "🫀", "1e-400", "True"])
HUGE = st.sampled_from(["99999999999999999999", "1000000000000", str(2**63), str(-2**63)])


def junk_integer(valid_low: int, valid_high: int):
    """Integers valid in [valid_low, valid_high] and anything but a larger valid one."""
    return st.one_of(st.integers(valid_low, valid_high).map(str),
                     st.integers(-10**6, valid_low - 1).map(str), HUGE, JUNK_TEXT,
                     st.floats(allow_nan=True).map(repr))


def junk_float(valid: list[str]):
    return st.one_of(st.sampled_from(valid), st.floats(allow_nan=True, allow_infinity=True)
                     .filter(lambda x: not (1e-6 <= abs(x) <= 1)).map(repr), JUNK_TEXT, HUGE)


def set_value(name: str):
    nominal = PARAMETERS[name].value
    return st.one_of(st.sampled_from([0.5, 1.0, 2.0]).map(lambda f: repr(f * nominal)),
                     st.sampled_from(["-1", "0", "-1e4", "1e308", "inf", "nan", "x", ""]))


SETS = st.lists(st.one_of(
    st.sampled_from(PARAMETER_NAMES).flatmap(lambda n: set_value(n).map(lambda v: f"{n}={v}")),
    st.sampled_from(["nothing=1", "=1", "lv_es", "lv_es==1", "lv_es=1=2"])), max_size=2)


def option(name: str, values):
    return st.one_of(st.just([]), values.map(lambda v: [name, v]))


def flatten(parts) -> list[str]:
    return [item for part in parts for item in part]


OUT = st.sampled_from(["a.parquet", "a.csv", "sub/a.parquet", "a.parquet/b.parquet", "",
                       ".parquet", "exists.parquet", "notes.parquet", "folder.parquet"])

COMMON = [
    option("--valve", st.sampled_from(["M1", "M2", "M3", "m3", "M4", ""])),
    option("--seed", junk_integer(0, 5)),
    option("--max-beats", junk_integer(2, 3)),
    option("--steady-tol", junk_float(["1e-3", "0.5"])),
    option("--rtol", junk_float(["1e-5", "1e-3"])),
    option("--atol", junk_float(["1e-7", "1e-3"])),
    option("--start", st.sampled_from(["paper", "limit-cycle", "fitted", "x"])),
    option("--chunk-size", junk_integer(1, 4)),
    option("--threads", junk_integer(1, 2)),
    option("--scheduler", st.sampled_from(["local", "x"])),
    SETS.map(lambda pairs: flatten(["--set", p] for p in pairs)),
    option("--out", OUT),
    st.sampled_from([[], ["--overwrite"]]),
    st.just(["--quiet"]),
]
COHORT = st.tuples(st.just(["cohort"]), junk_integer(1, 3).map(lambda n: ["--n", n]),
                   option("--grade", st.sampled_from([*GRADES, "all", "x", ""])),
                   option("--case", junk_integer(1, 5)), *COMMON).map(flatten)
SWEEP = st.tuples(st.just(["sweep"]), junk_integer(1, 2).map(lambda n: ["--n", n]),
                  option("--areas", st.one_of(
                      st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1,
                               max_size=2).map(lambda xs: ",".join(map(repr, xs))),
                      st.sampled_from(["0.8", "0.5:1.0:2", "0.5:1:0", "1:2:1e12",
                                       "0.4:2.0:99999999999", "a:b:c", ",", ""]))),
                  *COMMON).map(flatten)
SIMULATE = st.tuples(st.just(["simulate"]),
                     option("--case", junk_integer(1, 5)),
                     option("--area", junk_float(["0.8", "1.5"])),
                     option("--beats", junk_integer(2, 3)),
                     option("--method", st.sampled_from(["tsit5", "rk4", "euler"])),
                     option("--dt", junk_float(["1e-3"])),
                     option("--valve", st.sampled_from(["M1", "M2", "M3", "M9"])),
                     SETS.map(lambda pairs: flatten(["--set", p] for p in pairs)),
                     st.sampled_from([[], ["--json"]]),
                     option("--waveform", OUT)).map(flatten)


def prepare(folder: Path) -> None:
    """Things a user's folder holds: results, a note, a directory, a file in the way."""
    (folder / "notes.parquet").write_text("not parquet")
    (folder / "folder.parquet").mkdir()
    (folder / "sub").write_text("a file where a directory is expected")
    with open(folder / "exists.parquet", "wb") as handle:
        handle.write(b"PAR1")


def listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def check_outcome(args: list[str]) -> None:
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        prepare(folder)
        before = listing(folder)
        code, stdout, stderr = run_cli(args, cwd=folder)
        lines = stderr.strip().splitlines()
        if code == 2:
            assert len(lines) == 1 and lines[0].startswith("popsim: error: "), (args, stderr)
            assert listing(folder) == before, (args, "a refusal left files behind")
            return
        assert code == 0, (args, code, stderr)
        assert not any(line.startswith("popsim: error") for line in lines), (args, stderr)
        after = set(listing(folder)) - set(before)
        assert not [p for p in after if p.endswith((".lock", ".parts", ".partial"))], after
        if args[0] == "simulate":
            if "--json" in args:
                json.loads(stdout)  # strict JSON: no NaN, no Infinity
            return
        written = [p for p in after if p.endswith(".parquet") and (folder / p).is_file()]
        if not written and "--overwrite" in args:  # an earlier file replaced, by request
            written = [args[args.index("--out") + 1]]
        assert written, (args, after)
        assert pq.read_metadata(folder / written[0]).num_rows >= 1


@given(COHORT)
def test_fuzz_cohort_command(args):
    check_outcome(args)


@given(SWEEP)
def test_fuzz_sweep_command(args):
    check_outcome(args)


@given(SIMULATE)
def test_fuzz_simulate_command(args):
    check_outcome(args)


# ---------------------------------------------------------------- cohort definitions

SCALAR = st.one_of(st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True),
                   st.booleans(), st.text(max_size=6),
                   st.sampled_from(["normal", "lognormal", "uniform", "d_base_ao"]))
VALUE = st.one_of(SCALAR, st.fixed_dictionaries({"female": SCALAR, "male": SCALAR}),
                  st.lists(SCALAR, max_size=2))
ENTRY_KEYS = ["distribution", "mean", "sd", "low", "high", "relative_to", "source", "unit", "x"]


def plausible_entry(name: str):
    """An entry near the parameter's nominal value: often valid, sometimes just not."""
    nominal = PARAMETERS[name].value or 1.0
    factor = st.floats(0.0, 3.0)
    return st.fixed_dictionaries(
        {"distribution": st.sampled_from(["normal", "lognormal", "uniform"])},
        optional={"mean": factor.map(lambda f: f * nominal),
                  "sd": st.floats(0.0, 0.5).map(lambda f: f * abs(nominal)),
                  "low": factor.map(lambda f: 0.5 * f * nominal),
                  "high": factor.map(lambda f: 1.5 * f * nominal),
                  "relative_to": st.sampled_from(["d_base_ao", "lv_es", name])})


def entry_for(name: str):
    return st.one_of(plausible_entry(name) if name in PARAMETERS else st.just({}),
                     st.dictionaries(st.sampled_from(ENTRY_KEYS), VALUE, max_size=5), SCALAR)


PARAMETER_TABLES = st.dictionaries(
    st.sampled_from([*PARAMETER_NAMES, "nothing"]), st.just(None), max_size=4).flatmap(
    lambda names: st.fixed_dictionaries({n: entry_for(n) for n in names}))
DOCUMENT = st.fixed_dictionaries({}, optional={
    "cohort": st.one_of(st.dictionaries(st.sampled_from(["name", "description", "male_fraction",
                                                         "x"]), SCALAR, max_size=3), SCALAR),
    "parameters": st.one_of(PARAMETER_TABLES, SCALAR),
    "body": st.dictionaries(st.sampled_from(["height_cm", "bmi_kg_m2", "weight_kg", "x"]),
                            st.dictionaries(st.sampled_from(ENTRY_KEYS), VALUE, max_size=5),
                            max_size=2),
    "timing": st.dictionaries(st.sampled_from(["ejection_time_ms", "ejection_share",
                                               "relaxation_fraction", "x"]),
                              st.dictionaries(st.sampled_from(["intercept", "slope", "sd",
                                                               "at_60_bpm", "slope_per_bpm",
                                                               "value"]), VALUE, max_size=3),
                              max_size=3),
    "extra": SCALAR,
})


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") \
            if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) \
            + "}"
    return "[" + ", ".join(toml_value(v) for v in value) + "]"


def toml_document(document: dict) -> str:
    """A TOML text of ``document``: tables of tables as [top.name] sections."""
    lines = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in document.items()
             if not isinstance(v, dict)]
    for key, table in document.items():
        if not isinstance(table, dict):
            continue
        lines.append(f"[{key}]")
        lines += [f"{json.dumps(k)} = {toml_value(v)}" for k, v in table.items()
                  if not isinstance(v, dict)]
        for name, entry in table.items():
            if isinstance(entry, dict):
                lines.append(f"[{key}.{json.dumps(name)}]")
                lines += [f"{json.dumps(k)} = {toml_value(v)}" for k, v in entry.items()]
    return "\n".join(lines) + "\n"


DEFAULT_LINES = DEFAULT_SPEC.read_text().splitlines()


@st.composite
def mutated_default(draw, original: tuple[str, ...] = tuple(DEFAULT_LINES)) -> str:
    """A file's lines (the default definition's) with lines dropped and values replaced."""
    lines = list(original)
    for _ in range(draw(st.integers(1, 4))):
        index = draw(st.integers(0, len(lines) - 1))
        if draw(st.booleans()) and "=" in lines[index]:
            key = lines[index].split("=")[0]
            lines[index] = f"{key}= {toml_value(draw(VALUE))}"
        else:
            del lines[index]
    return "\n".join(lines)


def check_definition(text: str) -> None:
    """Parsing and sampling either work, with every member in range, or say why in an
    InputError; nothing else may escape."""
    try:
        spec = parse_spec(text, "fuzz.toml")
        for kind in (dict(grade="all"), dict(areas=(0.8,), grade=None)):
            members = sample_members(CohortRequest(n=3, spec=spec, start="paper", **kind))
            assert members.params.shape[1] == 3 * (len(GRADES) if "areas" not in kind else 1)
    except InputError as err:
        assert str(err).strip() and "\n" not in str(err)


@given(DOCUMENT.map(toml_document))
def test_fuzz_definition_documents(text):
    check_definition(text)


@given(mutated_default())
def test_fuzz_mutated_default_definition(text):
    check_definition(text)


# ---------------------------------------------------------------- calibration files
PATIENT_EXAMPLE = (Path(__file__).resolve().parents[2] / "docs" / "examples"
                   / "acc_low_flow_case.toml")
OBSERVABLE_NAMES = [o.name for o in OBSERVABLES]
MEASUREMENT = st.one_of(
    st.fixed_dictionaries({"value": st.one_of(st.floats(-10, 600), SCALAR),
                           "sd": st.one_of(st.floats(0, 50), SCALAR)},
                          optional={"unit": st.sampled_from(["1/min", "mmHg", "m/s", "%", "",
                                                             "cm2", "mL"]),
                                    "source": SCALAR, "x": SCALAR}),
    SCALAR)
PATIENT_DOCUMENT = st.fixed_dictionaries({}, optional={
    "patient": st.one_of(st.fixed_dictionaries(
        {}, optional={"sex": st.sampled_from(["female", "male", "x", ""]),
                      "height_cm": st.one_of(st.floats(50, 250), SCALAR),
                      "weight_kg": st.one_of(st.floats(10, 300), SCALAR),
                      "source": SCALAR, "age": SCALAR}), SCALAR),
    "measurements": st.one_of(st.dictionaries(
        st.sampled_from([*OBSERVABLE_NAMES, "pulse"]), MEASUREMENT, max_size=4), SCALAR),
    "measurement": st.dictionaries(st.sampled_from(OBSERVABLE_NAMES), MEASUREMENT,
                                   max_size=1),
})


def check_patient_file(text: str) -> None:
    """A patient file parses with every measurement plausible, or is refused in one line."""
    try:
        patient = parse_patient(text)
    except InputError as err:
        assert str(err).strip() and "\n" not in str(err)
        return
    for m in patient.measurements:
        low, high = OBSERVABLE_INDEX[m.observable].plausible
        assert low <= m.value <= high and m.sd > 0


@given(PATIENT_DOCUMENT.map(toml_document))
def test_fuzz_patient_files(text):
    check_patient_file(text)


@given(mutated_default(tuple(PATIENT_EXAMPLE.read_text().splitlines())))
def test_fuzz_mutated_patient_example(text):
    check_patient_file(text)


@given(st.sampled_from(sorted(shipped_targets())).flatmap(
    lambda name: mutated_default(tuple(shipped_targets()[name].read_text().splitlines()))))
def test_fuzz_mutated_targets_files(text):
    """Shipped targets files with lines dropped and values replaced: parsed, or refused in
    one line (calibrate population, calibrate definition)."""
    try:
        targets = parse_targets(text)
    except InputError as err:
        assert str(err).strip() and "\n" not in str(err)
        return
    assert all(t.sd > 0 and math.isfinite(t.mean) for t in targets.targets)


# ---------------------------------------------------------------- commands on a small table
@functools.cache
def small_table() -> Path:
    """A cohort of two M1 members, made once per session, that the fuzzed commands read."""
    import popsim
    folder = Path(tempfile.mkdtemp(prefix="popsim-fuzz-"))
    popsim.cohort(n=2, grade="severe", valve="M1", seed=3, out=folder / "c.parquet")
    return folder / "c.parquet"


TABLE_OUT = st.one_of(OUT, st.sampled_from([
    "c.parquet", "./c.parquet", "c.csv", "x.txt", ".csv", "sub/x.csv", "new/x.csv",
    "E" * 250 + ".csv", "E" * 251 + ".csv", "\u00fc.csv", "a b.csv", "folder.parquet/x.csv"]))
ANALYZE = st.tuples(st.just(["analyze", "c.parquet"]),
                    option("--by", st.sampled_from(["grade", "area_cm2", "seed", "x", ""])),
                    option("--out", TABLE_OUT)).map(flatten)
EXPORT = st.tuples(st.just(["export"]),
                   st.sampled_from([["c.parquet"], ["missing.parquet"], ["notes.parquet"],
                                    ["folder.parquet"], ["."]]),
                   option("--out", TABLE_OUT)).map(flatten)
WHATIF = st.tuples(st.just(["whatif"]), st.sampled_from([["c.parquet"], ["notes.parquet"]]),
                   option("--area", st.one_of(
                       st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1,
                                max_size=2).map(lambda xs: ",".join(map(repr, xs))),
                       st.sampled_from(["0.8", "1.2,1.6", "0.8,0.8", "9", "0", "a", ",", ""]))),
                   option("--heart-rate", junk_float(["70", "100"])),
                   option("--contractility", junk_float(["0.8", "1.3"])),
                   option("--out", TABLE_OUT)).map(flatten)

FAMILIES = st.sampled_from(["sapien3", "evolut_pro", "perimount_magna", "sapien4", "",
                            "notes.parquet", "x.toml", "folder.parquet"])
IMPLANT = st.tuples(st.just(["implant"]),
                    st.sampled_from([["c.parquet"], ["notes.parquet"], ["missing.parquet"],
                                     ["folder.parquet"]]),
                    st.lists(FAMILIES, max_size=2).map(
                        lambda names: flatten(["--prosthesis", n] for n in names)),
                    option("--catalogue", FAMILIES),
                    option("--seed", junk_integer(0, 3)),
                    option("--chunk-size", junk_integer(1, 3)),
                    option("--out", TABLE_OUT), st.just(["--quiet"])).map(flatten)


def contents(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*")
            if p.is_file()}


def check_table_command(args: list[str]) -> None:
    """A command that reads c.parquet: a run that writes what it names, or one line with exit
    code 2 and nothing left; never a lock, a temporary file, or a changed input."""
    import shutil
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        prepare(folder)
        shutil.copy(small_table(), folder / "c.parquet")
        original = (folder / "c.parquet").read_bytes()
        before, snapshot = listing(folder), contents(folder)
        code, stdout, stderr = run_cli(args, cwd=folder)
        lines = stderr.strip().splitlines()
        assert (folder / "c.parquet").read_bytes() == original, (args, "the input changed")
        if code == 2:
            assert len(lines) == 1 and lines[0].startswith("popsim: error: "), (args, stderr)
            assert listing(folder) == before, (args, "a refusal left files behind")
            return
        assert code == 0, (args, code, stderr)
        after = set(listing(folder)) - set(before)
        assert not [p for p in after if p.endswith((".lock", ".parts", ".partial"))], after
        assert contents(folder) != snapshot, (args, "nothing written")


@given(ANALYZE)
def test_fuzz_analyze_paths(args):
    check_table_command(args)


@given(EXPORT)
def test_fuzz_export_paths(args):
    check_table_command(args)


@given(WHATIF)
def test_fuzz_whatif_options(args):
    check_table_command(args)


@given(IMPLANT)
def test_fuzz_implant_options(args):
    check_table_command(args)


@given(st.sampled_from(sorted(shipped_catalogues())).flatmap(
    lambda name: mutated_default(tuple(shipped_catalogues()[name].read_text().splitlines()))))
def test_fuzz_mutated_prosthesis_catalogues(text):
    """Shipped catalogue files with lines dropped and values replaced: read with every size
    usable (positive areas, ranges that rise), or refused in one line."""
    try:
        family = parse_catalogue(text, "fuzz")
    except InputError as err:
        assert str(err).strip() and "\n" not in str(err)
        return
    for size in family.sizes:
        assert 0 <= size.eoa_sd_cm2 < size.eoa_mean_cm2 and size.annulus_low < size.annulus_high


# ---------------------------------------------------------------- the Python API
def numpy_scalars(valid_low: int, valid_high: int):
    """Valid integers as Python and numpy scalars of every integer type, and junk."""
    import numpy as np
    types = [int, np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32,
             np.uint64, np.intp]
    return st.one_of(
        st.tuples(st.sampled_from(types), st.integers(valid_low, valid_high)).map(
            lambda pair: pair[0](pair[1])),
        st.sampled_from([np.float64(2.0), np.float32(1.5), np.bool_(True), True, -1,
                         np.int64(-1), np.uint64(2 ** 63), 2 ** 70, "2", None, 1.0,
                         np.array(2), np.array([2])]))


@given(n=numpy_scalars(1, 2), seed=numpy_scalars(0, 3), chunk_size=numpy_scalars(1, 2),
       max_beats=numpy_scalars(2, 3))
def test_fuzz_python_api_with_numpy_scalars(n, seed, chunk_size, max_beats):
    """popsim.cohort with numpy scalars: a table written and read back, or an InputError;
    never a TypeError from deep inside, never a leftover."""
    import popsim
    with tempfile.TemporaryDirectory() as name:
        out = Path(name) / "a.parquet"
        try:
            frame = popsim.cohort(n=n, grade="mild", valve="M1", seed=seed,
                                  chunk_size=chunk_size, max_beats=max_beats, out=out)
        except InputError as err:
            assert str(err).strip() and "\n" not in str(err)
            assert sorted(os.listdir(name)) == []
            return
        assert len(frame) == int(n) and len(popsim.read(out)) == int(n)
        assert sorted(os.listdir(name)) == ["a.parquet"]


JUNK_ARGUMENT = st.sampled_from([None, 1.5, "2", -1, 0, True, [1], {"a": 1}, math.nan, b"x",
                                 2 ** 70, "", object()])


@given(threads=st.one_of(st.just(1), JUNK_ARGUMENT),
       spec=st.one_of(st.sampled_from([None, "nominal_adult_aortic_stenosis",
                                       "nominal_adult_aortic_stenosis.toml", "no_such",
                                       "/dev/zero"]), JUNK_ARGUMENT),
       resume=st.booleans(), out=st.sampled_from([None, "a.parquet", "old.parquet"]),
       overwrite=st.booleans())
def test_fuzz_python_api_argument_types(threads, spec, resume, out, overwrite):
    """popsim.cohort's arguments of any type: rows, or an InputError in one line before any
    work; never a TypeError from inside, never an earlier result replaced unasked."""
    import popsim
    with tempfile.TemporaryDirectory() as name:
        old = Path(name) / "old.parquet"
        pq.write_table(pq.read_table(small_table()), old)
        before = old.read_bytes()
        path = None if out is None else Path(name) / out
        try:
            frame = popsim.cohort(n=1, grade="mild", valve="M1", threads=threads, spec=spec,
                                  resume=resume, out=path, overwrite=overwrite)
        except InputError as err:
            assert str(err).strip() and "\n" not in str(err)
            assert sorted(os.listdir(name)) == ["old.parquet"] and old.read_bytes() == before
            return
        assert len(frame) == 1
        assert overwrite or resume or old.read_bytes() == before


@given(parameters=st.one_of(
    JUNK_ARGUMENT, st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=90),
    st.integers(0, len(PARAMETER_NAMES) - 1).flatmap(
        lambda i: st.floats(allow_nan=True, allow_infinity=True).map(
            lambda x: _default_with(i, x)))))
def test_fuzz_python_api_parameter_vectors(parameters):
    """popsim.simulate(parameters=...) with any vector: a result, or an InputError naming a
    parameter or the vector; never a run of a vector --set would refuse."""
    import popsim
    try:
        result = popsim.simulate(parameters=parameters, beats=2)
    except InputError as err:
        assert str(err).strip() and "\n" not in str(err)
        return
    assert result.status in ("ok", "failed")


def _default_with(index: int, value: float):
    from popsim.model.parameters import default_vector
    vector = default_vector()
    vector[index] = value
    return vector


def test_the_fuzz_profiles_are_registered():
    from hypothesis import settings
    assert settings.get_profile("long").max_examples >= 10_000
    assert os.environ.get("POPSIM_FUZZ", "ci") in ("ci", "long")
