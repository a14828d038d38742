"""The kernel boundary's named bundles: what a kernel is given, by name, not by position.

A kernel takes the method (its Butcher tableau), the controls (tolerances, limits, the steady
criterion), the outputs and the workspace as named tuples, which Numba compiles for the CPU
and for CUDA alike: a field is read by its name, so two floats cannot trade places between a
call site and a kernel. ``popsim/solver.py`` builds them, once per run, and ``check_bundle``
refuses one whose fields do not have the declared kinds and shapes before any kernel runs.

Every bundle of arrays is sliced to one member by ``members_first`` (the CPU's layout, a
member's slice contiguous) or ``members_last`` (a GPU's, neighbouring threads on neighbouring
words); an output of one number per member becomes a one-element view, which the integrator
writes.
"""

from collections import namedtuple

import numpy as np
from numba.core import types
from numba.core.extending import overload

from popsim.kernels import layout as L
from popsim.kernels.summary import N_SUMMARIES

Method = namedtuple("Method", ("c", "a", "b", "b_error", "dense", "error_order"))
Controls = namedtuple("Controls", (
    "rtol", "atol", "dt_fixed", "n_beats_min", "n_beats_max", "steady_tol",
    "max_steps_per_beat",
))
Outputs = namedtuple("Outputs", (
    "ends", "summaries", "previous", "counters", "status", "beats", "change",
))
Waveform = namedtuple("Waveform", ("record", "wave", "wave_count"))

# Each bundle's fields: a Python type for a number, or (dtype, shape) for an array, the shape
# a member's own (an output or workspace array has a member axis more: ``check_bundle``).
FIELD_KINDS = {
    Method: {"c": (np.float64, (None,)), "a": (np.float64, (None, None)),
             "b": (np.float64, (None,)), "b_error": (np.float64, (None,)),
             "dense": (np.float64, (None, None)), "error_order": int},
    Controls: {"rtol": float, "atol": float, "dt_fixed": float, "n_beats_min": int,
               "n_beats_max": int, "steady_tol": float, "max_steps_per_beat": int},
    Outputs: {"ends": (np.float64, (L.N_STATES,)), "summaries": (np.float64, (N_SUMMARIES,)),
              "previous": (np.float64, (N_SUMMARIES,)),
              "counters": (np.int64, (L.N_COUNTERS,)), "status": (np.int64, ()),
              "beats": (np.int64, ()), "change": (np.float64, ())},
    Waveform: {"record": bool, "wave": (np.float64, (None, None)),
               "wave_count": (np.int64, (1,))},
}


def method_of(tableau) -> Method:
    """The kernels' Method of a kernels/tableaus.py ButcherTableau."""
    return Method(c=tableau.c, a=tableau.a, b=tableau.b, b_error=tableau.b_error,
                  dense=tableau.dense, error_order=int(tableau.error_order))


def typed_like(bundle_type):
    """A bundle of numbers only (Controls), each 0 of its declared type: what its Numba type
    is taken from where no run's values are at hand (a kernel's signature)."""
    return bundle_type(*(kind() for kind in FIELD_KINDS[bundle_type].values()))


def check_bundle(bundle, kinds: dict | None = None, members: str | None = None) -> None:
    """Raise TypeError naming the first field of ``bundle`` that is not of its declared kind
    (FIELD_KINDS[type(bundle)], or ``kinds``: {field: Python type, or (dtype, shape) with None
    for a length of any size}); with ``members`` "first" or "last", every array has a member
    axis there. A swapped pair of fields of different kinds or shapes is caught here, before a
    kernel reads either."""
    kinds = FIELD_KINDS[type(bundle)] if kinds is None else kinds
    name = type(bundle).__name__
    if tuple(kinds) != bundle._fields:
        raise TypeError(f"{name} has fields {bundle._fields}, declared {tuple(kinds)}")
    for field, kind in kinds.items():
        value = getattr(bundle, field)
        if isinstance(kind, type):
            if type(value) is not kind:
                raise TypeError(f"{name}.{field} must be a Python {kind.__name__}, got "
                                f"{_described(value)}")
            continue
        dtype, shape = kind
        ndim = len(shape) + (members is not None)
        if not (isinstance(value, np.ndarray) and value.dtype == dtype and value.ndim == ndim):
            raise TypeError(f"{name}.{field} must be a {np.dtype(dtype).name} array of "
                            f"{ndim} dimensions, got {_described(value)}")
        own = {None: value.shape, "first": value.shape[1:],
               "last": value.shape[:-1]}[members]
        if any(want is not None and have != want for have, want in zip(own, shape)):
            raise TypeError(f"{name}.{field} must have a member's shape "
                            f"{tuple('any' if n is None else n for n in shape)}, got {own}")


def _described(value) -> str:
    if isinstance(value, np.ndarray):
        return f"a {value.dtype.name} array of shape {value.shape}"
    return f"{type(value).__name__} {value!r}"


def _member_of(value, m, members_last: bool):
    if getattr(value, "ndim", 0) == 0:  # a number (arrays here may be the CUDA simulator's)
        return value
    if value.ndim == 1:
        return value[m:m + 1]
    return value[..., m] if members_last else value[m]


def members_first(bundle, m):
    """Member m's slice of every array of ``bundle`` (arrays members first; a 1-dimensional
    one gives a one-element view). Numbers pass as they are."""
    return type(bundle)(*(_member_of(value, m, False) for value in bundle))


def members_last(bundle, m):
    """Member (or slot) m's slice of every array of ``bundle`` (arrays members last); as
    members_first."""
    return type(bundle)(*(_member_of(value, m, True) for value in bundle))


def _slicing(bundle, last: bool):
    """Source of a compiled members_first / members_last for the named tuple type ``bundle``:
    one slice per field, written out, since a tuple of mixed types cannot be looped over."""
    parts = []
    for i, kind in enumerate(bundle.types):
        if not isinstance(kind, types.Array):
            parts.append(f"bundle[{i}]")
        elif kind.ndim == 1:
            parts.append(f"bundle[{i}][m:m + 1]")
        elif last:
            parts.append(f"bundle[{i}][{':, ' * (kind.ndim - 1)}m]")
        else:
            parts.append(f"bundle[{i}][m]")
    namespace = {"bundle_type": bundle.instance_class}
    exec("def slice_members(bundle, m):\n    return bundle_type(" + ", ".join(parts) + ")\n",
         namespace)
    return namespace["slice_members"]


@overload(members_first)
def _members_first(bundle, m):
    if isinstance(bundle, types.BaseNamedTuple):
        return _slicing(bundle, last=False)


@overload(members_last)
def _members_last(bundle, m):
    if isinstance(bundle, types.BaseNamedTuple):
        return _slicing(bundle, last=True)
