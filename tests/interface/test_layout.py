"""The code's shape, checked by the tools made for it: ruff's complexity, branch, statement
and argument-count rules (configured in pyproject.toml, Numba kernels exempt) here, and the
one-way layers by import-linter (tests/interface/test_packaging.py)."""

import subprocess
import sys

import pytest
from helpers import ROOT

SHAPE_RULES = "C901,PLR0912,PLR0913,PLR0915"


def ruff(*args, cwd=ROOT):
    pytest.importorskip("ruff")  # popsim[test] brings it
    return subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache",
                           "--output-format", "concise", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


def test_every_function_has_the_shape_ruff_checks():
    run = ruff("--select", SHAPE_RULES, ".")
    assert run.returncode == 0, run.stdout + run.stderr


def test_the_shape_rules_find_a_function_too_complex_or_with_too_many_arguments(tmp_path):
    branches = "".join(f"    if x == {i}:\n        return {i}\n" for i in range(13))
    source = tmp_path / "shape.py"
    source.write_text("def tangled(x):\n" + branches + "    return -1\n\n\n"
                      "def crowded(a, b, c, d, e, f, g, h, i, j, k):\n    return a\n\n\n"
                      "def fine(x):\n    return x\n")
    run = ruff("--config", str(ROOT / "pyproject.toml"), "--select", SHAPE_RULES,
               str(source), cwd=tmp_path)
    assert run.returncode == 1
    assert "C901 `tangled` is too complex (14 > 12)" in run.stdout
    assert "PLR0913 Too many parameters in function definition (11 > 10)" in run.stdout
    assert "fine" not in run.stdout
