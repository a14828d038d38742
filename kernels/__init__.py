"""Numba kernels of popsim: plain arrays and scalars in, arrays out; nothing above them.

Numba's on-disk cache checks only the timestamp of the file that defines a function, not of the
files whose functions it compiled in, so an edited helper can leave a stale kernel in the cache;
nor does it see the module-level constants a kernel folds in. The cache directory is therefore
keyed by a hash of every kernel source file and of the layout the kernels derive from the base
layer's tables (kernels/layout.py), ``kernel_cache_key``: a change to either compiles afresh.
NUMBA_CACHE_DIR, when set, is respected as is. numba-cuda keeps a cache of its own; the GPU
kernel carries the same key in its name (kernels/gpu.py).
"""

import hashlib
import os
import pathlib
import tempfile

import numba


def kernel_cache_key(folder: pathlib.Path | None = None) -> str:
    """16 hex digits of the SHA-256 of every kernel source file (of ``folder``; this package by
    default) and of the layout the kernels derive from the base layer's tables: what a
    compiled kernel depends on."""
    from popsim.kernels import layout

    sources = sorted(pathlib.Path(folder or pathlib.Path(__file__).parent).glob("*.py"))
    derived = repr((sorted(layout.DERIVED.items()), layout.HAS_LEAFLETS, layout.NOZZLE_LAW,
                    layout.GEOMETRIC_LEAFLET_GAIN)).encode()
    return hashlib.sha256(b"".join(p.read_bytes() for p in sources) + derived).hexdigest()[:16]


def user_cache_home() -> pathlib.Path | None:
    """XDG_CACHE_HOME, else ~/.cache; None where neither is known (no HOME and a user without
    a home directory: the cache then goes to the temporary folder)."""
    if os.environ.get("XDG_CACHE_HOME"):
        return pathlib.Path(os.environ["XDG_CACHE_HOME"])
    try:
        return pathlib.Path.home() / ".cache"
    except RuntimeError:  # "Could not determine home directory"
        return None


def _cache_dir() -> str:
    digest = kernel_cache_key()
    roots = [pathlib.Path(tempfile.gettempdir()) / "popsim-cache"]
    if base := user_cache_home():
        roots.insert(0, base / "popsim")
    for root in roots:
        path = root / f"numba-{numba.__version__}-{digest}"
        try:
            path.mkdir(parents=True, exist_ok=True)
            return str(path)
        except OSError:
            continue
    return ""


if not os.environ.get("NUMBA_CACHE_DIR"):
    _dir = _cache_dir()
    if _dir:
        numba.config.CACHE_DIR = _dir
