"""A command's small outputs (summary tables, figures): where they may go, their default names
beside an input, and their writing under the output's lock."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator

from popsim.errors import InputError
from popsim.io.guard import (
    OutputLock, check_name_lengths, check_not_an_input, check_output_path, check_parquet_target,
)

TABLE_SUFFIXES = (".parquet", ".csv")
FIGURE_FORMATS = (".png", ".svg", ".pdf")


@contextlib.contextmanager
def writing(*outs: Path, command: str | None = None) -> Iterator[None]:
    """Hold the output lock of every path in ``outs`` while the block writes them: a cohort
    or another command writing the same file meanwhile is refused (popsim.io.guard)."""
    with contextlib.ExitStack() as stack:
        for out in outs:
            stack.enter_context(OutputLock(out, command))
        yield


def write_result_table(frame, out: Path, command: str | None = None) -> Path:
    """A small result table as Parquet or CSV, by the suffix of ``out`` (TABLE_SUFFIXES)."""
    import pyarrow as pa

    from popsim.io.files import write_csv_atomically, write_table_atomically
    out = Path(out)
    table = pa.Table.from_pandas(frame, preserve_index=False)
    with writing(out, command=command):
        if out.suffix.lower() == ".csv":
            write_csv_atomically(table, out)
        else:
            write_table_atomically(table, out)
    return out


def default_output(source: Path, tail: str, field: str) -> Path:
    """The default output beside an input: its name's stem plus ``tail`` (a dataset directory
    given as "." or "run/" is named by its own name)."""
    source = check_name_lengths(Path(source), field)
    if not source.name:
        source = Path(os.path.abspath(source))
    if not source.name:
        raise InputError(field, "a file or a dataset directory with a name (give an output path)",
                         str(source))
    return source.with_name(source.stem + tail)


def check_table_target(out: Path, inputs: tuple[Path, ...] = (),
                       overwrite: bool = False) -> Path:
    """A summary table's path: .parquet or .csv, writable, not someone else's file, not one of
    the command's ``inputs``, not an existing result unless ``overwrite``."""
    out = Path(out)
    check_not_an_input(out, inputs)
    check_output_path(out, "out", TABLE_SUFFIXES, overwrite=overwrite)
    if out.suffix.lower() == ".parquet":
        check_parquet_target(out, overwrite=overwrite)
    return out


def check_figure_target(figure: Path, inputs: tuple[Path, ...] = (), overwrite: bool = False,
                        field: str = "figure") -> Path:
    """A figure's path: .png, .svg or .pdf, not an input, not an existing one unless
    ``overwrite``."""
    figure = Path(figure)
    check_not_an_input(figure, inputs, field)
    check_output_path(figure, field, FIGURE_FORMATS, overwrite=overwrite)
    return figure


def check_table_and_figure(out: Path | None, figure: Path | None, inputs: tuple[Path, ...],
                           overwrite: bool) -> None:
    """A calibration's Parquet table and figure, each where given: neither an input, nor an
    existing result unless ``overwrite``."""
    for path, field in ((out, "out"), (figure, "figure")):
        if path is not None:
            check_not_an_input(path, inputs, field)
    if out is not None:
        check_parquet_target(out, overwrite=overwrite)
    if figure is not None:
        check_output_path(figure, "figure", FIGURE_FORMATS, overwrite=overwrite)
