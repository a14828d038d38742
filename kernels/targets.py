"""popsim's kernels for another target: a twin of every kernel function, made from the same
Python source and wrapped for that target.

A CUDA kernel cannot call a CPU-compiled (njit) function, so the GPU kernel (kernels/gpu.py)
calls twins: each twin runs in a copy of its module's globals in which every kernel function
is replaced by its twin; the CPU functions are left as they are. For a device the wrap makes
each twin a CUDA device function that NVVM inlines into its caller (kernels/gpu.py,
``device_function``); the CUDA simulator runs the kernel in Python, so its twins are the
Python functions themselves (``interpreted``).
"""

import importlib
import pkgutil
import types

from numba.core.registry import CPUDispatcher

import popsim.kernels as kernels_package

# Modules that are drivers or targets themselves, not code a member's integration runs.
NOT_TWINNED = ("targets", "gpu")


def kernel_modules() -> list:
    return [importlib.import_module(f"{kernels_package.__name__}.{info.name}")
            for info in pkgutil.iter_modules(kernels_package.__path__)
            if info.name not in NOT_TWINNED]


def interpreted(function):
    """The function itself, run by Python: the twin for the CUDA simulator, whose arrays
    (FakeCUDAArray) no compiled function accepts."""
    return function


def inline_twins(wrap) -> dict[str, dict]:
    """The kernels' module namespaces with every kernel function replaced by its twin,
    ``wrap`` of its Python source (inline, or interpreted for the CUDA simulator):
    {module name: globals}. ``namespaces[m][name]`` is the twin of module m's function."""
    modules = kernel_modules()
    namespaces = {module.__name__: dict(vars(module)) for module in modules}
    twins = {}
    for module in modules:
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == module.__name__:
                source = value.py_func
                rebuilt = types.FunctionType(source.__code__, namespaces[module.__name__],
                                             source.__name__, source.__defaults__,
                                             source.__closure__)
                twins[id(value)] = wrap(rebuilt)
    for namespace in namespaces.values():
        for name, value in list(namespace.items()):
            if id(value) in twins:
                namespace[name] = twins[id(value)]
    return namespaces
