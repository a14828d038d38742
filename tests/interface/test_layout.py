"""The library's shape: popsim/ in stage folders with few modules at its top, and functions
that read in one screen (Numba kernels aside, in kernels/ and the research steppers, whose
loops stay whole for the compiler)."""

import ast

from helpers import ROOT

FUNCTION_LINES = 60   # a function longer than this does more than one job
TOP_MODULES = 10      # at most this many modules directly in popsim/
SUBPACKAGES = 5       # at least this many stage folders


def python_sources():
    """popsim's own Python files outside kernels/: the package, cohorts/, cli.py, the
    benchmarks users run and the experiments."""
    files = [ROOT / "cli.py", *(ROOT / "cohorts").rglob("*.py"),
             *(ROOT / "benchmarks").rglob("*.py"), *(ROOT / "research").rglob("*.py")]
    files += [path for path in (ROOT / "popsim").rglob("*.py")
              if not path.is_symlink() and "kernels" not in path.relative_to(ROOT).parts]
    return sorted(set(files))


def long_functions(files, limit: int = FUNCTION_LINES):
    """(lines, file name, function) of every function in ``files`` longer than ``limit`` lines,
    decorators, signature and docstring included; a Numba kernel (@njit, @jit) aside."""
    found = []
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and \
                    not is_numba_kernel(node):
                first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                lines = node.end_lineno - first + 1
                if lines > limit:
                    found.append((lines, path.name, node.name))
    return sorted(found, reverse=True)


def is_numba_kernel(node) -> bool:
    """Whether a function is compiled by Numba: decorated @njit, @jit or @numba.njit(...)."""
    for decorator in node.decorator_list:
        target = decorator.func if isinstance(decorator, ast.Call) else decorator
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
        if name in ("njit", "jit"):
            return True
    return False


def test_no_function_outside_the_kernels_is_longer_than_one_screen():
    assert long_functions(python_sources()) == []


def test_the_length_check_finds_a_function_one_line_too_long(tmp_path):
    source = tmp_path / "long.py"
    body = "    x = 1\n"
    source.write_text("def long():\n" + body * FUNCTION_LINES
                      + "\n\n@staticmethod\ndef decorated():\n" + body * (FUNCTION_LINES - 2)
                      + "\n\n@njit(cache=True)\ndef kernel():\n" + body * FUNCTION_LINES
                      + "\n\ndef short():\n    pass\n")
    assert long_functions([source]) == [(FUNCTION_LINES + 1, "long.py", "long")]
    assert long_functions([source], FUNCTION_LINES - 1) == [
        (FUNCTION_LINES + 1, "long.py", "long"), (FUNCTION_LINES, "long.py", "decorated")]


def test_popsim_is_in_stage_folders():
    package = ROOT / "popsim"
    modules = [p.name for p in package.glob("*.py")]
    folders = [p.name for p in package.iterdir()
               if p.is_dir() and not p.is_symlink() and (p / "__init__.py").is_file()]
    assert len(modules) <= TOP_MODULES, sorted(modules)
    assert len(folders) >= SUBPACKAGES, sorted(folders)
