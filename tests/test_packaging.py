"""The installed package carries what the commands need (a non-editable install once lacked
the default cohort definition)."""

import subprocess
import sys
import zipfile

from helpers import ROOT


def test_wheel_contains_the_modules_and_the_default_cohort(tmp_path):
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps",
                            "--quiet", "-w", str(tmp_path)], capture_output=True, text=True,
                           timeout=600)
    assert build.returncode == 0, build.stderr
    wheel = next(tmp_path.glob("popsim-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for needed in ("cli.py", "popsim/cohort.py", "kernels/rhs.py",
                   "cohorts/adult_aortic_stenosis.toml", "cohorts/spec.py"):
        assert needed in names, needed
