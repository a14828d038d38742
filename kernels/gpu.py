"""The cohort on a GPU: the CPU's member integrator (kernels/integrate.py, integrate_member) in
a CUDA kernel, members in device arrays with their members along the last axis.

Each thread is a slot: it takes the next member from a shared counter, integrates it in the
slot's column of a members-last workspace (kernels/workspace.py: neighbouring threads read
neighbouring words), writes the member's row and takes the next. A member that needs few beats
frees its slot for another at once, so a warp is not held by its slowest member for the whole
cohort, and the workspace is sized by the slots the device keeps resident, not by the cohort.
A member's row does not depend on which slot ran it.

The kernel calls the integrator's kernel functions as CUDA device functions, twins of the CPU
ones made from the same source (kernels/targets.py), each compiled once per signature by
Numba and inlined into its caller by NVVM (``forceinline``: LLVM's alwaysinline). Inlining
them at Numba's IR level instead (``inline="always"``) made one function of the whole
integrator for Numba's front end, which took 751 s to compile for compute capability 9.0 on a
2-core machine, against about 30 s this way (docs/performance.md, "GPU lane").

Imported only where numba-cuda is installed. ``compile_cohort_ptx`` compiles the kernel for a
named compute capability without a device, so a machine without a GPU checks that the device
can compile what the CPU runs; ``launch_cohort_cuda`` runs it. Under the CUDA simulator
(NUMBA_ENABLE_CUDASIM=1) the same kernel runs in Python.
"""

import contextlib
import functools
import math
import types as pytypes

import numba
import numpy as np
from numba import config, cuda

from popsim.kernels import kernel_cache_key
from popsim.kernels.bundles import (
    Controls, Method, Waveform, members_last, method_of, typed_like,
)
from popsim.kernels.cohort import allocate_outputs
from popsim.kernels.integrate import N_WAVE_COLUMNS
from popsim.kernels.tableaus import TSIT5
from popsim.kernels.targets import inline_twins, interpreted
from popsim.kernels.workspace import cohort_workspace

THREADS_PER_BLOCK = 64
SIMULATED_SLOTS = 8  # the simulator runs one block, each thread a Python thread


def cohort_kernel(params, valve_model, method, controls, starts, outputs, next_member,
                  waveform, workspace):
    """Slot s = the thread's index integrates members m = next_member[0]++ (column m of
    params[parameter, member], from starts[:, m]) until none is left; every member array
    (starts, outputs) has its members along the last axis, the workspace and the waveform
    their slots (kernels/bundles.py: members_last)."""
    s = cuda.grid(1)
    if s >= workspace.y.shape[1]:
        return
    slot_waveform = members_last(waveform, s)
    slot_workspace = members_last(workspace, s)
    m = cuda.atomic.add(next_member, 0, 1)
    while m < params.shape[1]:
        integrate_member(  # noqa: F821 (the twin, kernel_function)
            params[:, m], valve_model, method, controls, starts[:, m],
            members_last(outputs, m), slot_waveform, slot_workspace)
        m = cuda.atomic.add(next_member, 0, 1)


def device_function(function):
    """The twin of a kernel function for a device: a CUDA device function that NVVM inlines
    into its caller."""
    return cuda.jit(device=True, forceinline=True)(function)


def kernel_function():
    """cohort_kernel in a namespace where integrate_member is its twin: a device function, or
    the Python function itself under the CUDA simulator. Its qualified name carries the
    kernels' cache key (kernel_cache_key: every kernel source and the derived layout):
    numba-cuda's disk cache is found by that name and otherwise keyed by the kernel's own
    bytecode only, so a change to any function the kernel calls makes a new entry instead of
    loading a stale one."""
    wrap = interpreted if config.ENABLE_CUDASIM else device_function
    namespace = dict(globals())
    namespace["integrate_member"] = inline_twins(wrap)[
        "popsim.kernels.integrate"]["integrate_member"]
    function = pytypes.FunctionType(cohort_kernel.__code__, namespace, cohort_kernel.__name__)
    function.__qualname__ = f"{cohort_kernel.__name__}_{kernel_cache_key()}"
    return function


class NamedComputeCapability:
    """Stands for the current device where none is: what a device function's compile asks."""

    def __init__(self, cc: tuple[int, int]):
        self.compute_capability = cc


@contextlib.contextmanager
def device_functions_for(cc: tuple[int, int]):
    """numba-cuda compiles a device function called from a kernel for the current device's
    compute capability, even inside ``compile_ptx`` for a named one, and so asks for a driver;
    here it is given ``cc`` instead, the kernel's own."""
    import numba.cuda.dispatcher as cuda_dispatcher  # not there under the CUDA simulator

    current = cuda_dispatcher.get_current_device
    cuda_dispatcher.get_current_device = lambda: NamedComputeCapability(cc)
    try:
        yield
    finally:
        cuda_dispatcher.get_current_device = current


def kernel_arguments(n_members: int, n_slots: int, method: Method, controls: Controls,
                     to_device=None) -> tuple:
    """The kernel's arguments for n_members members in n_slots slots, less params, the valve
    code and starts: (method, controls, outputs, next_member, waveform, workspace), each array
    members (or slots) last, made by ``to_device`` (host arrays where None: what
    kernel_signature types)."""
    def place(a):
        return a if to_device is None else to_device(a)

    def members_last_copy(bundle):
        return type(bundle)(*(place(np.ascontiguousarray(np.moveaxis(a, 0, -1)))
                              if isinstance(a, np.ndarray) else a for a in bundle))

    outputs = members_last_copy(allocate_outputs(n_members))
    workspace = members_last_copy(cohort_workspace(n_slots, method.c.shape[0]))
    waveform = Waveform(False, place(np.empty((1, N_WAVE_COLUMNS, n_slots))),
                        place(np.zeros((1, n_slots), dtype=np.int64)))
    device_method = Method(*(place(a) if isinstance(a, np.ndarray) else a for a in method))
    return (device_method, controls, outputs, place(np.zeros(1, dtype=np.int64)), waveform,
            workspace)


def kernel_signature(n_stages: int) -> tuple:
    """The kernel's argument types: C-contiguous arrays, members (or slots) last; typed from
    the arguments themselves (kernel_arguments), so that the two cannot differ. The types
    are a method's whatever its n_stages (an array's length is not part of its type)."""
    rest = kernel_arguments(1, 1, method_of(TSIT5), typed_like(Controls))
    return tuple(numba.typeof(a) for a in (np.empty((1, 1)), 0, *rest[:2],
                                           np.empty((1, 1)), *rest[2:]))


def compile_cohort_ptx(cc: tuple[int, int] = (9, 0), n_stages: int = 7) -> str:
    """PTX of the cohort kernel for compute capability ``cc`` (no device needed)."""
    with device_functions_for(cc):
        ptx, _ = cuda.compile_ptx(kernel_function(), kernel_signature(n_stages), cc=cc)
    return ptx


def cuda_unavailable() -> str | None:
    """Why the cohort cannot run on a GPU here, in a few words; None where it can."""
    if config.ENABLE_CUDASIM:
        return None
    try:
        if cuda.is_available():
            return None
        cuda.get_current_device()  # raises with the driver's reason
    except Exception as error:
        words = " ".join(str(error).replace(":", " ").split())
        return words.removeprefix("Error at driver init ") or type(error).__name__
    return "no CUDA driver or NVIDIA GPU found"


@functools.cache
def cohort_kernel_for(n_stages: int):
    """The cohort kernel compiled for this device and a method of n_stages stages (once per
    process; numba-cuda caches it on disk)."""
    if config.ENABLE_CUDASIM:
        return cuda.jit(kernel_function()), None
    signature = kernel_signature(n_stages)
    return cuda.jit(signature, cache=True)(kernel_function()), signature


def compiled_kernel(kernel):
    """The one compiled kernel of a dispatcher compiled for one signature."""
    (compiled,) = kernel.overloads.values()
    return compiled


def resident_slots(kernel, signature, n_members: int) -> tuple[int, int]:
    """(slots, threads per block): as many threads as the device keeps resident at once for
    this kernel (its registers decide), at most one per member."""
    if signature is None:  # the simulator: one block
        return min(n_members, SIMULATED_SLOTS), min(n_members, SIMULATED_SLOTS)
    blocks = compiled_kernel(kernel).max_cooperative_grid_blocks(THREADS_PER_BLOCK)
    slots = min(n_members, max(blocks, 1) * THREADS_PER_BLOCK)
    return slots, THREADS_PER_BLOCK


def occupancy(n_stages: int) -> dict:
    """The kernel's registers per thread and the fraction of a multiprocessor's threads it
    keeps resident (after cohort_kernel_for(n_stages) has compiled it)."""
    kernel, signature = cohort_kernel_for(n_stages)
    if signature is None:
        return {}
    device = cuda.get_current_device()
    compiled = compiled_kernel(kernel)
    blocks = compiled.max_cooperative_grid_blocks(THREADS_PER_BLOCK)
    per_sm = blocks * THREADS_PER_BLOCK / device.MULTIPROCESSOR_COUNT
    return {"registers_per_thread": compiled.regs_per_thread,
            "resident_threads": blocks * THREADS_PER_BLOCK,
            "occupancy": per_sm / device.MAX_THREADS_PER_MULTI_PROCESSOR,
            "multiprocessors": device.MULTIPROCESSOR_COUNT}


def launch_cohort_cuda(params, valve_model, method, controls, starts, outputs):
    """kernels/cohort.py's simulate_cohort on the GPU, with the same arguments and host
    outputs (rows members first), less the workspace: the device allocates its own, one
    column per slot. The kernel is launched on a stream of its own and runs while the caller
    goes on: a kernel launched next, on another stream, gets each multiprocessor as this one's
    blocks leave it, so a chunk's slowest members do not hold the device idle. Returns the
    function that waits for the kernel and copies the rows into the host outputs."""
    n_members = params.shape[1]
    kernel, signature = cohort_kernel_for(method.c.shape[0])
    slots, per_block = resident_slots(kernel, signature, n_members)
    stream = cuda.stream()

    def to_device(a):
        return cuda.to_device(a, stream=stream)

    device_method, device_controls, device_out, next_member, waveform, workspace = \
        kernel_arguments(n_members, slots, method, controls, to_device)
    kernel[math.ceil(slots / per_block), per_block, stream](
        to_device(np.ascontiguousarray(params)), valve_model, device_method, device_controls,
        to_device(np.ascontiguousarray(starts.T)), device_out, next_member, waveform,
        workspace)

    def finish() -> None:
        copies = [device.copy_to_host(stream=stream) for device in device_out]
        stream.synchronize()
        for host, copy in zip(outputs, copies):
            host[...] = np.moveaxis(copy, -1, 0)
    return finish
