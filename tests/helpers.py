"""Running the command line as a user would, in a subprocess, from any folder."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_popsim(*args, cwd=None, env=None):
    """`popsim ARGS...` through cli.main, with the repository importable from ``cwd``."""
    environment = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))
    return subprocess.run([sys.executable, "-c", "import cli; cli.main()", *map(str, args)],
                          capture_output=True, text=True, timeout=900, cwd=cwd,
                          env=environment)
