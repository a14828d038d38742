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

import numpy as np
from numba import config, cuda, types

from popsim.kernels.integrate import N_WAVE_COLUMNS
from popsim.kernels import kernel_cache_key
from popsim.kernels.targets import inline_twins, interpreted
from popsim.kernels.workspace import allocate_member_workspace

THREADS_PER_BLOCK = 64
SIMULATED_SLOTS = 8  # the simulator runs one block, each thread a Python thread


def cohort_kernel(params, valve_model, tab_c, tab_a, tab_b, tab_b_error, tab_dense,
                  error_order, rtol, atol, dt_fixed, n_beats_min, n_beats_max, steady_tol,
                  max_steps_per_beat, starts, ends, summaries, previous, counters, status,
                  beats, change, next_member, wave, wave_count, w0, w1, w2, w3, w4, w5, w6, w7,
                  w8, w9, w10, w11, w12, w13, w14, w15, w16, w17, w18):
    """Slot s = the thread's index integrates members m = next_member[0]++ (column m of
    params[parameter, member], from starts[:, m]) until none is left; every member array has
    its members along the last axis, the workspace (w0..w18, WORKSPACE_NAMES order) and wave
    its slots."""
    s = cuda.grid(1)
    if s >= w0.shape[1]:
        return
    m = cuda.atomic.add(next_member, 0, 1)
    while m < params.shape[1]:
        st, nb, ch = integrate_member(  # noqa: F821 (the twin, kernel_function)
            params[:, m], valve_model, (tab_c, tab_a, tab_b, tab_b_error, tab_dense, error_order),
            (rtol, atol, dt_fixed, n_beats_min, n_beats_max, steady_tol, max_steps_per_beat),
            starts[:, m], (ends[:, m], summaries[:, m], previous[:, m], counters[:, m]), False,
            wave[:, :, s], wave_count[:, s],
            (w0[:, s], w1[:, s], w2[:, s], w3[:, s], w4[:, s], w5[:, :, s], w6[:, :, s],
             w7[:, :, s], w8[:, :, s], w9[:, s], w10[:, s], w11[:, s], w12[:, s], w13[:, s],
             w14[:, :, s], w15[:, s], w16[:, :, s], w17[:, :, s], w18[:, s]))
        status[m] = st
        beats[m] = nb
        change[m] = ch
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


def kernel_signature(n_stages: int) -> tuple:
    """The kernel's argument types: C-contiguous device arrays, members (or slots) last."""
    f64, i64 = types.float64, types.int64

    def array(dtype, ndim):
        return types.Array(dtype, ndim, "C")

    workspace = [array(i64 if a.dtype == np.int64 else f64, a.ndim + 1)
                 for a in allocate_member_workspace(n_stages)]
    return (array(f64, 2), i64, array(f64, 1), array(f64, 2), array(f64, 1), array(f64, 1),
            array(f64, 2), i64, f64, f64, f64, i64, i64, f64, i64, array(f64, 2),
            array(f64, 2), array(f64, 2), array(f64, 2), array(i64, 2), array(i64, 1),
            array(i64, 1), array(f64, 1), array(i64, 1), array(f64, 3), array(i64, 2),
            *workspace)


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


def launch_cohort_cuda(params, valve_model, tab_c, tab_a, tab_b, tab_b_error, tab_dense,
                       error_order, rtol, atol, dt_fixed, n_beats_min, n_beats_max,
                       steady_tol, max_steps_per_beat, starts, ends, summaries, previous,
                       counters, status, beats, change):
    """kernels/cohort.py's simulate_cohort on the GPU, with the same arguments and host
    outputs (rows members first), less the workspace: the device allocates its own, one
    column per slot. The kernel is launched on a stream of its own and runs while the caller
    goes on: a kernel launched next, on another stream, gets each multiprocessor as this one's
    blocks leave it, so a chunk's slowest members do not hold the device idle. Returns the
    function that waits for the kernel and copies the rows into the host outputs."""
    n_members = params.shape[1]
    n_stages = tab_c.shape[0]
    kernel, signature = cohort_kernel_for(n_stages)
    slots, per_block = resident_slots(kernel, signature, n_members)
    stream = cuda.stream()

    def to_device(a):
        return cuda.to_device(a, stream=stream)

    def members_last(a):
        return to_device(np.ascontiguousarray(np.moveaxis(a, 0, -1)))

    device_out = [members_last(a) for a in (ends, summaries, previous, counters)]
    device_rows = [to_device(a) for a in (status, beats, change)]
    workspace = [cuda.device_array((*a.shape, slots), dtype=a.dtype, stream=stream)
                 for a in allocate_member_workspace(n_stages)]
    kernel[math.ceil(slots / per_block), per_block, stream](
        to_device(np.ascontiguousarray(params)), valve_model, to_device(tab_c),
        to_device(tab_a), to_device(tab_b), to_device(tab_b_error), to_device(tab_dense),
        error_order, rtol, atol, dt_fixed, n_beats_min, n_beats_max, steady_tol,
        max_steps_per_beat, members_last(starts), *device_out, *device_rows,
        to_device(np.zeros(1, dtype=np.int64)),
        cuda.device_array((1, N_WAVE_COLUMNS, slots), stream=stream),
        to_device(np.zeros((1, slots), dtype=np.int64)), *workspace)

    def finish() -> None:
        copies = [device.copy_to_host(stream=stream) for device in (*device_out, *device_rows)]
        stream.synchronize()
        for host, copy in zip((ends, summaries, previous, counters), copies[:4]):
            host[...] = np.moveaxis(copy, -1, 0)
        for host, copy in zip((status, beats, change), copies[4:]):
            host[...] = copy
    return finish
