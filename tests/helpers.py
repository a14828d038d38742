"""Running the command line as a user would, in a subprocess, from any folder."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_popsim(*args, cwd=None, env=None):
    """`popsim ARGS...` through cli.main, with the repository importable from ``cwd``."""
    environment = dict(os.environ, **(env or {}))
    return subprocess.run([sys.executable, "-m", "popsim", *map(str, args)],
                          capture_output=True, text=True, timeout=900, cwd=cwd,
                          env=environment)


def run_cli(args, cwd):
    """`popsim ARGS...` in this process (cli.main), in folder ``cwd``: (exit code, stdout,
    stderr). An exception that cli.main lets through (under --debug) propagates."""
    import contextlib
    import io

    from popsim import cli
    stdout, stderr = io.StringIO(), io.StringIO()
    here = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                cli.main([str(a) for a in args])
                code = 0
            except SystemExit as stop:
                code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None
                                                                      else 1)
    finally:
        os.chdir(here)
    return code, stdout.getvalue(), stderr.getvalue()
