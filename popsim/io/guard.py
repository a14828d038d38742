"""Where popsim writes: checked before any work starts, and held by one writer at a time.

``check_output_path`` finds what would make a write fail at the end (a directory where a file
goes, a folder that cannot be created or written, an existing file popsim would destroy that is
not of the kind it writes) while nothing has been created yet. ``OutputLock`` is the lock file
``OUT.lock`` beside a cohort's output: created exclusively, holding the writer's pid and host,
removed at the end; a second writer is refused by name, and a lock whose process is gone on
this host is taken over with a warning.
"""

from __future__ import annotations

import json
import os
import socket
import time
import warnings
from pathlib import Path

from popsim.errors import InputError, PopsimWarning, RunFailed

PARQUET_MAGIC = b"PAR1"
LOCK_SUFFIX = ".lock"


def nearest_existing(path: Path) -> Path:
    """``path`` or the closest of its ancestors that exists."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


PARTS_SUFFIX = ".parts"
RUN_SIBLINGS = (PARTS_SUFFIX, LOCK_SUFFIX)  # what a cohort run writes beside OUT
DEFAULT_NAME_MAX = 255  # bytes, where the file system does not say


def check_arrow_name(path: Path, field: str) -> Path:
    """Refuse a path that Arrow cannot be given. Arrow takes paths as UTF-8 text; a name that
    is not ASCII reaches Python as undecodable bytes where the locale's encoding is ASCII
    (LC_ALL=C without UTF-8 mode), and such a path has no UTF-8 spelling."""
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        raise InputError(field, "a path this process can spell in UTF-8 (its locale's "
                         "encoding is ASCII, so names outside ASCII are not; run under a "
                         "UTF-8 locale, LC_ALL=C.UTF-8, or with PYTHONUTF8=1)",
                         os.fsencode(path).decode("utf-8", "replace")) from None
    return path


def arrow_path(path: Path) -> str:
    """``path`` as popsim hands it to Arrow: absolute, so that a name with a colon in it
    (``run-12:30.parquet``) is a file's name, not a URI with a scheme."""
    return os.path.abspath(path)


def check_name_lengths(path: Path, field: str) -> Path:
    """Refuse a path with a name longer than its file system takes, which every file call on
    it would fail with (ENAMETOOLONG)."""
    folder = nearest_existing(Path(path).parent) if Path(path).parent != Path(path) else \
        Path(path)
    limit = name_max(folder if folder.is_dir() else folder.parent)
    longest = max((len(os.fsencode(part)) for part in Path(path).parts), default=0)
    if longest > limit:
        raise InputError(field, f"a path whose names are at most {limit} bytes (this file "
                         "system's limit)", f"a name of {longest} bytes")
    return Path(path)


def name_max(folder: Path) -> int:
    """The longest file name in bytes that the file system of ``folder`` takes."""
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        return DEFAULT_NAME_MAX


def check_name_length(path: Path, field: str, folder: Path, beside: tuple[str, ...]) -> None:
    """Refuse a file name that leaves no room for the names popsim writes beside it (NAME
    plus each suffix in ``beside``); its temporary names are shortened to fit
    (popsim.io.files.atomic_path)."""
    longest = name_max(folder) - max(len(suffix) for suffix in beside)
    if len(os.fsencode(path.name)) > longest:
        raise InputError(field, f"a file name of at most {longest} bytes (popsim writes "
                         f"{' and '.join('NAME' + s for s in beside)} beside it, and "
                         f"this file system takes names of at most {name_max(folder)} bytes)",
                         f"{len(os.fsencode(path.name))} bytes")


OVERWRITE_OPTION = "--overwrite"


def check_new_or_replaceable(path: Path, field: str, overwrite: bool) -> None:
    """Refuse an existing result unless the caller said to replace it: popsim never replaces a
    file silently (``overwrite`` is the command's --overwrite, the API's overwrite=True)."""
    if not overwrite and (path.is_file() or (path.is_dir() and any(path.iterdir()))):
        raise InputError(field, f"a new path, or given with {OVERWRITE_OPTION} to replace "
                         "the result there", str(path))


def check_output_path(path: Path, field: str, suffixes: tuple[str, ...] | None = None,
                      directory: bool = False, beside: tuple[str, ...] = (LOCK_SUFFIX,),
                      overwrite: bool = False) -> Path:
    """Refuse ``path`` now if writing it later would fail or destroy something: a name Arrow
    cannot be given or too long for the names written beside it, the wrong suffix, a
    directory where a file goes (or a file where a directory goes), a parent that is not a
    directory, a place this process may not write, an output another live popsim process is
    writing (its lock), an existing result without ``overwrite`` (check_new_or_replaceable).
    ``beside``: the suffixes of what is written beside it (NAME.lock; RUN_SIBLINGS for a
    cohort run). Creates nothing."""
    path = check_name_lengths(check_arrow_name(Path(path), field), field)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise InputError(field, "a path ending in " + " or ".join(suffixes), str(path))
    if path.exists():
        if path.is_dir() and not directory:
            raise InputError(field, "a file path (it is a directory)", str(path))
        if directory and not path.is_dir():
            raise InputError(field, "a new path or an earlier popsim dataset directory (it "
                             "is a file)", str(path))
        if not os.access(path, os.W_OK):
            raise InputError(field, "a path this user may write (it is read-only)", str(path))
        folder = Path(os.path.abspath(path)).parent
    else:
        folder = nearest_existing(path.parent)
        if not folder.is_dir():
            raise InputError(field, f"a path under a directory ({folder} is a file)", str(path))
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(field, f"a path in a directory this user may write ({folder} is not "
                         "writable)", str(path))
    check_name_length(path, field, folder, beside)
    if not directory:
        check_unlocked(path)
    check_new_or_replaceable(path, field, overwrite)
    return path


def check_not_an_input(path: Path, inputs, field: str = "out") -> Path:
    """Refuse an output that is one of the command's inputs: writing it would replace what
    the command is reading (a cohort by its own summary, say)."""
    check_name_lengths(path, field)
    target = Path(os.path.abspath(path))
    for source in inputs:
        source = Path(os.path.abspath(source))
        try:
            same = (os.path.samefile(source, target) if source.exists() and target.exists()
                    else source == target)
        except OSError:  # an input no file call takes: reading it refuses it, by its name
            same = False
        if same:
            raise InputError(field, "a file other than the command's input (writing it would "
                             "replace what it reads)", str(path))
    return Path(path)


def check_parquet_target(path: Path, field: str = "out",
                         beside: tuple[str, ...] = (LOCK_SUFFIX,),
                         overwrite: bool = False) -> Path:
    """A Parquet output: check_output_path, and an existing file must itself be Parquet (popsim
    replaces its own results, with ``overwrite``, never another kind of file)."""
    check_output_path(path, field, (".parquet",), beside=beside, overwrite=True)
    if path.is_file() and path.stat().st_size > 0:
        with open(path, "rb") as handle:
            if handle.read(4) != PARQUET_MAGIC:
                raise InputError(field, "a new path or an existing Parquet file (this file is "
                                 "not Parquet; move it away first)", str(path))
    check_new_or_replaceable(path, field, overwrite)
    return path


def lock_path(out: Path) -> Path:
    out = Path(out)
    return out.with_name(out.name + LOCK_SUFFIX)


def _holder(lock: Path) -> dict | None:
    try:
        holder = json.loads(lock.read_text())
        return holder if isinstance(holder, dict) else {}
    except FileNotFoundError:
        return None
    except (OSError, ValueError, RecursionError):  # not a lock popsim wrote
        return {}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # a process of another user
        return True
    return True


UNREADABLE_LOCK_AGE_S = 60.0  # a writer fills its lock within microseconds of creating it


def _is_stale(holder: dict, lock: Path | None = None) -> bool:
    """A lock of a process that no longer runs on this host, or one that names no process
    (empty or unreadable: its writer failed between creating and filling it, on a full disk
    say) and is older than UNREADABLE_LOCK_AGE_S."""
    pid = holder.get("pid")
    if not isinstance(pid, int) and lock is not None:
        try:
            return time.time() - lock.stat().st_mtime > UNREADABLE_LOCK_AGE_S
        except OSError:
            return False
    return holder.get("host") == socket.gethostname() and isinstance(pid, int) \
        and pid != os.getpid() and not _alive(pid)


def _refusal(out: Path, lock: Path, holder: dict) -> InputError:
    since = holder.get("started", "?")
    who = f"popsim pid {holder.get('pid', '?')} on {holder.get('host', '?')} since {since}"
    return InputError("out", f"free of other writers: {out} is being written by {who} "
                      f"({lock}; remove that file if the run has ended)", str(out))


def check_unlocked(out: Path) -> None:
    """Refuse now if another live process holds ``out``'s lock."""
    lock = lock_path(out)
    holder = _holder(lock)
    if holder is not None and not _is_stale(holder, lock):
        raise _refusal(Path(out), lock, holder)


class OutputLock:
    """``with OutputLock(out):`` this process is the only writer of ``out`` in the block."""

    def __init__(self, out: Path, command: str | None = None):
        self.out = Path(out)
        self.path = lock_path(self.out)
        self.command = command
        self._held = False

    def __enter__(self) -> "OutputLock":
        try:
            return self._take()
        except OSError as err:  # a place access() allows that still takes no file (/proc)
            raise RunFailed(f"cannot write {self.out}: creating its lock {self.path.name} "
                            f"failed ({err.strerror or type(err).__name__})") from None

    def _take(self) -> "OutputLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        record = json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                             "started": time.strftime("%Y-%m-%d %H:%M:%S"),
                             "command": self.command})
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
            except FileExistsError:
                holder = _holder(self.path) or {}
                if not _is_stale(holder, self.path):
                    raise _refusal(self.out, self.path, holder) from None
                whose = f"of pid {holder['pid']}, which no longer runs" if "pid" in holder \
                    else "that names no writer"
                warnings.warn(f"took over the stale lock {self.path} {whose}", PopsimWarning,
                              stacklevel=2)
                self.path.unlink(missing_ok=True)
                continue
            try:
                with os.fdopen(fd, "w") as handle:
                    handle.write(record)
            except OSError:  # a full disk: no empty lock left to block later runs
                self.path.unlink(missing_ok=True)
                raise
            self._held = True
            return self
        raise _refusal(self.out, self.path, _holder(self.path) or {})

    def __exit__(self, *exc) -> None:
        if self._held:
            holder = _holder(self.path)
            if holder and holder.get("pid") == os.getpid():
                self.path.unlink(missing_ok=True)
            self._held = False
