"""Read a popsim table (a cohort or sweep file, a Dask run's dataset directory, a summary or a
Sobol table) as a pandas DataFrame ready for statistics: categorical columns in their clinical
order, units and the file's popsim metadata in ``frame.attrs``."""

from __future__ import annotations

import warnings
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from popsim.io.columns import categorical_columns, column_units
from popsim.errors import InputError, PopsimWarning, MissingInput
from popsim.io.files import METADATA_PREFIX, PARTS_PATTERN, load_json
from popsim.io.guard import arrow_path, check_arrow_name, check_name_lengths

JSON_METADATA = ("units", "request")  # metadata entries that hold JSON


def results_path(path, field: str) -> Path:
    """``path`` as a Path; an InputError for what is not a path (None, a number)."""
    if not isinstance(path, (str, Path)):
        raise InputError(field, "the path of a popsim results file", type(path).__name__)
    return Path(path)


def read_table(path: str | Path, field: str = "path") -> pa.Table:
    """The Arrow table of a popsim file or dataset directory; an InputError naming ``field``
    for a missing or unreadable one."""
    path = check_name_lengths(check_arrow_name(results_path(path, field), field), field)
    if not path.exists():
        raise MissingInput(field, "an existing popsim results file", str(path))
    try:
        if path.is_dir():
            parts = sorted(path.glob(PARTS_PATTERN))
            if not parts:
                raise InputError(field, "a popsim results file or dataset directory", str(path))
            return pa.concat_tables([pq.read_table(arrow_path(part)) for part in parts])
        return pq.read_table(arrow_path(path))
    except (OSError, pa.ArrowInvalid) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise InputError(field, f"a readable Parquet file of popsim results ({reason})",
                         str(path)) from None


def _text(raw: bytes, what: str) -> str | None:
    """UTF-8 metadata as text; None, with a warning naming it, where it is damaged (the
    data it describes are read as they are)."""
    try:
        return raw.decode()
    except UnicodeDecodeError:
        warnings.warn(PopsimWarning(f"{what} is not UTF-8 text (damaged metadata); ignored"))
        return None


def metadata(table: pa.Table) -> dict:
    """The table's popsim metadata, keys without the 'popsim.' prefix (JSON entries parsed;
    a damaged entry left out with a warning)."""
    out = {}
    for key, value in (table.schema.metadata or {}).items():
        if not key.startswith(METADATA_PREFIX.encode()):
            continue
        name = _text(key[len(METADATA_PREFIX.encode()):], f"the metadata key {key!r}")
        text = None if name is None else _text(value, f"the metadata entry {name!r}")
        if text is None:
            continue
        if name in JSON_METADATA:
            try:
                out[name] = load_json(text)
                continue
            except ValueError:
                pass
        out[name] = text
    return out


def field_units(table: pa.Table) -> dict[str, str]:
    """Column -> unit: the field's own metadata, else the schema's map, else popsim's."""
    schema_map = metadata(table).get("units")
    fallback = {**column_units(), **(schema_map if isinstance(schema_map, dict) else {})}
    units = {}
    for field in table.schema:
        meta = field.metadata or {}
        unit = _text(meta[b"unit"], f"the unit of column {field.name!r}") \
            if b"unit" in meta else None
        if unit is not None:
            units[field.name] = unit
        elif field.name in fallback:
            units[field.name] = fallback[field.name]
    return units


def restore_categories(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with each categorical column of popsim's tables (popsim.io.columns) that it
    holds as text an ordered categorical of the declared categories, in place. A column that
    may have no value (the clinical grades and classes) has NaN where its text is empty; a
    column with a value outside its categories stays as it is (the grade column of the paper's
    cases or a sweep's areas: its values in the order they come)."""
    every_row = categorical_columns()
    for name, categories in categorical_columns(nullable=True).items():
        if name not in frame or isinstance(frame[name].dtype, pd.CategoricalDtype):
            continue
        text = frame[name].astype(str)
        empty = (text == "") | frame[name].isna() if name not in every_row else \
            pd.Series(False, index=frame.index)
        values = text.where(~empty)
        if name == "grade" and not values.isin(categories).all():  # cases, sweep areas
            categories = tuple(dict.fromkeys(values))
        if (values.isin(categories) | empty).all():
            frame[name] = pd.Categorical(values, categories=categories, ordered=True)
    return frame


def read(path: str | Path, field: str = "path") -> pd.DataFrame:
    """A popsim table as a DataFrame: grade, status, sex, valve_model, the guideline grades
    grade_by_* and flow_gradient_class as ordered categories (also in files that store them
    as text; NaN where a member has no grade or class), ``frame.attrs["units"]``
    (column -> unit) and ``frame.attrs["popsim"]`` (seed, request, provenance, ...). A CSV
    file (popsim export, analyze, sensitivity) reads too, its units from popsim's tables."""
    if results_path(path, field).suffix.lower() == ".csv" and Path(path).is_file():
        import pyarrow.csv as pa_csv
        try:
            table = pa_csv.read_csv(path)
        except (OSError, pa.ArrowInvalid) as err:
            raise InputError(field, f"a readable CSV file ({str(err).splitlines()[0]})",
                             str(path)) from None
    else:
        table = read_table(path, field)
    frame = restore_categories(table.to_pandas())
    frame.attrs["units"] = field_units(table)
    frame.attrs["popsim"] = metadata(table)
    return frame
