"""A lock never outlives the writer that failed to fill it."""

import errno
import os
import time

import pytest

import popsim.io.guard as guard
from popsim.errors import InputError, PopsimWarning, RunFailed
from popsim.io.guard import OutputLock, check_unlocked, lock_path


def test_a_lock_that_cannot_be_filled_is_removed(tmp_path, monkeypatch):
    out = tmp_path / "c.parquet"

    def full_disk(fd, mode):
        os.close(fd)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(guard.os, "fdopen", full_disk)
    with pytest.raises(RunFailed, match="creating its lock c.parquet.lock failed"):
        with OutputLock(out):
            pass
    assert not lock_path(out).exists()


def test_an_empty_lock_blocks_only_while_it_may_be_being_written(tmp_path):
    out = tmp_path / "c.parquet"
    lock = lock_path(out)
    lock.write_text("")
    with pytest.raises(InputError, match="being written by popsim pid"):
        check_unlocked(out)
    old = time.time() - 2 * guard.UNREADABLE_LOCK_AGE_S
    os.utime(lock, (old, old))
    check_unlocked(out)
    with pytest.warns(PopsimWarning, match="took over the stale lock .* that names no writer"):
        with OutputLock(out):
            assert lock.read_text().startswith('{"pid": ')
    assert not lock.exists()
