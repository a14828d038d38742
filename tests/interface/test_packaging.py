"""What installing popsim puts into site-packages: one package, ``popsim``, with everything the
commands need, its layers importing one way only, and ``import popsim`` light."""

import shutil
import subprocess
import sys
import zipfile

import pytest

from helpers import ROOT


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    folder = tmp_path_factory.mktemp("wheel")
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps",
                            "--quiet", "-w", str(folder)],
                           capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stderr
    return next(folder.glob("popsim-*.whl"))


@pytest.fixture(scope="module")
def unpacked(wheel, tmp_path_factory):
    folder = tmp_path_factory.mktemp("site")
    zipfile.ZipFile(wheel).extractall(folder)
    return folder


def test_the_wheel_installs_one_top_level_package(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {name.split("/")[0] for name in names if not name.split("/")[0].endswith(".dist-info")}
    assert top == {"popsim"}
    for needed in ("popsim/cli.py", "popsim/__main__.py", "popsim/virtual_cohort/request.py",
                   "popsim/kernels/rhs.py", "popsim/kernels/layout.py",
                   "popsim/cohorts/adult_aortic_stenosis.toml", "popsim/cohorts/spec.py",
                   "popsim/baselines/comparison.py", "popsim/model/tables.py",
                   "popsim/model/valve_models.py", "popsim/api/schedule.py",
                   "popsim/io/guard.py", "popsim/analysis/sobol.py", "popsim/_version.py",
                   "popsim/calibration/patient.py",
                   "popsim/cohorts/wide_adult_aortic_stenosis.toml",
                   "popsim/cohorts/targets/seas_low_gradient_severe.toml",
                   "popsim/prosthesis/trial.py", "popsim/cohorts/prostheses/sapien3.toml",
                   "popsim/cohorts/prostheses/evolut_pro.toml",
                   "popsim/cohorts/prostheses/perimount_magna.toml"):
        assert needed in names, needed
    entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "popsim = popsim.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()


def test_imports_point_down_the_layers_only(unpacked):
    # lint-imports reads the contracts of pyproject.toml ([tool.importlinter]) and builds its
    # graph from the package as installed (the repository maps kernels/ and cohorts/ into it)
    lint = shutil.which("lint-imports")
    assert lint, "import-linter is a test dependency (popsim[test])"
    run = subprocess.run([lint, str(ROOT / "pyproject.toml"), "--no-cache"],
                         capture_output=True, text=True, cwd=unpacked, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "0 broken" in run.stdout


LIGHT = ["popsim", "popsim.errors", "popsim.model.tables", "popsim.model.parameters",
         "popsim.model.valve_models", "popsim.model.cases", "popsim.model.body",
         "popsim.model.clinical", "popsim.model.defaults", "popsim.cohorts.grades",
         "popsim.cohorts.spec", "popsim.cohorts.sampler"]


@pytest.mark.parametrize("module", LIGHT)
def test_the_base_layer_loads_no_heavy_library(module, unpacked):
    code = (f"import sys, {module}; "
            "heavy = [m for m in ('numba', 'pandas', 'pyarrow', 'matplotlib', 'typer', "
            "'popsim.kernels') if m in sys.modules]; print(heavy); assert not heavy")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=unpacked, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr


def test_the_api_loads_the_kernels_when_first_used(unpacked):
    code = ("import sys, popsim; assert 'numba' not in sys.modules; "
            "from popsim import simulate, SimulationResult; "
            "assert callable(simulate) and 'popsim.kernels.integrate' in sys.modules")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=unpacked, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
