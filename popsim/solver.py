"""Solver settings and the door to the integration kernels: a cohort or one member is
integrated through run_cohort, launch_cohort or run_member_with_waveform here (popsim's
simulate, the cohort runner, calibration and the Dask worker call these). The kernels'
smaller pieces are called directly where they are the subject: the waveform observer by
popsim.patient.simulate, the right-hand side by popsim.baselines's reference solvers."""

from __future__ import annotations

import numbers
import threading
import time
from dataclasses import dataclass
from typing import Callable

import numba
import numpy as np

from popsim.kernels import layout
from popsim.kernels.bundles import (
    Controls, Method, Outputs, Waveform, check_bundle, method_of,
)
from popsim.kernels.cohort import allocate_outputs, simulate_cohort
from popsim.kernels.workspace import Workspace, cohort_workspace, workspace_kinds
from popsim.kernels.integrate import N_WAVE_COLUMNS, simulate_member
from popsim.kernels.tableaus import METHODS
from popsim.devices import DEVICES, cuda_unavailable
from popsim.errors import InputError
from popsim.model.defaults import METHOD_NAMES, PAPER_ATOL, PAPER_RTOL
from popsim.model.tables import STATUSES
from popsim.model.valve_models import VALVE_MODEL_TABLE

DEFAULT_RTOL = PAPER_RTOL
DEFAULT_ATOL = PAPER_ATOL
DEFAULT_RK4_STEP = 1e-4  # s
MAX_STEPS_PER_BEAT = 200_000
MAX_STEPS_PER_BEAT_LIMIT = 100_000_000  # the kernels count steps in 64-bit integers; a beat
# of 10^8 steps is hours of one member's work, no longer a solution being followed
# Tolerances that can give a solution: below 1e-12 double precision cannot follow, above 0.1
# a step's error is of the size of the state.
RTOL_RANGE = (1e-12, 0.1)
ATOL_RANGE = (1e-14, 1.0)


@dataclass(frozen=True)
class SolverSettings:
    method: str = METHOD_NAMES[0]
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    dt: float | None = None          # fixed step of rk4 [s]
    max_steps_per_beat: int = MAX_STEPS_PER_BEAT
    device: str = "cpu"

    def __post_init__(self):
        if self.device not in DEVICES:
            raise InputError("device", " or ".join(DEVICES), self.device)
        if self.device == "cuda" and (reason := cuda_unavailable()):
            raise InputError("device", f"cpu here: {reason}")
        if self.method not in METHODS:
            raise InputError("method", "one of " + ", ".join(METHODS), self.method)
        if not (RTOL_RANGE[0] <= self.rtol <= RTOL_RANGE[1]):
            raise InputError("rtol", "in [%g, %g]" % RTOL_RANGE, self.rtol)
        if not (ATOL_RANGE[0] <= self.atol <= ATOL_RANGE[1]):
            raise InputError("atol", "in [%g, %g] (in each state's unit)" % ATOL_RANGE,
                             self.atol)
        if self.dt is not None and not (0 < self.dt <= 0.1):
            raise InputError("dt", "in (0, 0.1] s", self.dt)
        if not (isinstance(self.max_steps_per_beat, numbers.Integral)
                and not isinstance(self.max_steps_per_beat, bool)
                and 1 <= self.max_steps_per_beat <= MAX_STEPS_PER_BEAT_LIMIT):
            raise InputError("max_steps_per_beat", f"an integer in [1, "
                             f"{MAX_STEPS_PER_BEAT_LIMIT:,}]", self.max_steps_per_beat)

    @property
    def tableau(self):
        return METHODS[self.method]

    @property
    def fixed_step(self) -> float:
        if self.tableau.adaptive:
            return 0.0
        return self.dt if self.dt is not None else DEFAULT_RK4_STEP


BEATS_LIMIT = 10_000  # a member not steady after this many beats is not going to be


def check_beats(beats: int, field: str = "beats") -> int:
    if isinstance(beats, bool) or int(beats) != beats or not 2 <= beats <= BEATS_LIMIT:
        raise InputError(field, f"an integer in [2, {BEATS_LIMIT}]", beats)
    return int(beats)


def method_bundle(settings: SolverSettings) -> Method:
    """The kernels' method: the tableau of settings.method (kernels/bundles.py)."""
    return method_of(settings.tableau)


def controls_bundle(settings: SolverSettings, beats_min: int, beats_max: int,
                    steady_tol: float) -> Controls:
    """The kernels' controls: tolerances, step limits and the steady criterion, by name."""
    return Controls(rtol=float(settings.rtol), atol=float(settings.atol),
                    dt_fixed=float(settings.fixed_step), n_beats_min=int(beats_min),
                    n_beats_max=int(beats_max), steady_tol=float(steady_tol),
                    max_steps_per_beat=int(settings.max_steps_per_beat))


def checked_bundles(method: Method, controls: Controls, outputs: Outputs,
                    workspace: Workspace | None, members: str = "first") -> None:
    """check_bundle for each bundle a kernel is given (kernels/bundles.py): a field of the
    wrong kind or shape is refused here, naming it, before a kernel reads it."""
    check_bundle(method)
    check_bundle(controls)
    check_bundle(outputs, members=members)
    if workspace is not None:
        check_bundle(workspace, workspace_kinds(method.c.shape[0]), members=members)


def paper_starts(n_members: int) -> np.ndarray:
    """Start states meaning "the paper's start" for every member."""
    return np.full((n_members, layout.N_STATES), np.nan)


def check_valve_code(valve_code: int) -> int:
    """A kernel code of popsim.model.valve_models.VALVE_MODEL_TABLE (valve_model_code gives it)."""
    if not (isinstance(valve_code, (int, np.integer)) and
            0 <= valve_code < len(VALVE_MODEL_TABLE)):
        raise ValueError(f"valve_code must be a row of VALVE_MODEL_TABLE, 0 to "
                         f"{len(VALVE_MODEL_TABLE) - 1} (valve_model_code('M3') gives one); "
                         f"got {valve_code!r}")
    return int(valve_code)


KERNEL_THREAD_NAME = "popsim-kernel"
SIGNAL_POLL_S = 0.2


def call_interruptibly(kernel: Callable, *arguments):
    """kernel(*arguments) for a kernel that releases the GIL (nogil), run in a thread of its
    own while the main thread waits in slices of SIGNAL_POLL_S, so that Ctrl-C (and SIGTERM,
    which the command line turns into Ctrl-C) interrupts the caller within a fraction of a
    second instead of after the call, which can take minutes. An interrupted call is left to
    finish in the background and its outputs are never read; the command line ends the
    process at once (kernel_running). The kernel's thread runs on the caller's number of
    Numba threads (set_num_threads holds for the thread that calls it only). Off the main
    thread, where no signal arrives, the kernel is called directly."""
    if threading.current_thread() is not threading.main_thread():
        return kernel(*arguments)
    outcome: dict = {}
    threads = numba.get_num_threads()  # Numba's thread count is per thread: handed on

    def call() -> None:
        try:
            numba.set_num_threads(threads)
            outcome["value"] = kernel(*arguments)
        except BaseException as err:  # handed to the caller below
            outcome["error"] = err

    worker = threading.Thread(target=call, name=KERNEL_THREAD_NAME, daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(SIGNAL_POLL_S)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def kernel_running() -> bool:
    """Whether an interrupted kernel call is still running in the background."""
    return any(thread.name == KERNEL_THREAD_NAME and thread.is_alive()
               for thread in threading.enumerate())


def _cohort_arguments(params: np.ndarray, valve_code: int, settings: SolverSettings,
                      beats_min: int, beats_max: int, steady_tol: float,
                      starts: np.ndarray | None) -> tuple:
    """The cohort kernel's arguments, less the CPU's workspace: params, valve code, method,
    controls, starts and outputs (kernels/bundles.py), checked (checked_bundles)."""
    params = np.ascontiguousarray(params, dtype=np.float64)
    n = params.shape[1]
    starts = paper_starts(n) if starts is None else np.ascontiguousarray(starts, np.float64)
    method = method_bundle(settings)
    controls = controls_bundle(settings, beats_min, beats_max, steady_tol)
    outputs = allocate_outputs(n)
    checked_bundles(method, controls, outputs, None)
    return params, check_valve_code(valve_code), method, controls, starts, outputs


def outputs_dict(outputs: Outputs) -> dict:
    """The kernel's outputs as run_cohort returns them: {field: array, rows members}."""
    return outputs._asdict()


def launch_cohort(params: np.ndarray, valve_code: int, settings: SolverSettings,
                  beats_min: int, beats_max: int, steady_tol: float,
                  starts: np.ndarray | None = None) -> Callable[[], dict]:
    """Start integrating every member (column) of params on settings.device; returns the
    function that waits for them and gives run_cohort's output arrays. On a GPU the kernel
    runs while the caller goes on, so the next chunk can be launched before this one is
    collected and its members take the slots this one frees (kernels/gpu.py); on the CPU the
    members are integrated here."""
    arguments = _cohort_arguments(params, valve_code, settings, beats_min, beats_max,
                                  steady_tol, starts)
    out = outputs_dict(arguments[-1])
    if settings.device == "cuda":
        from popsim.kernels.gpu import launch_cohort_cuda
        finish = launch_cohort_cuda(*arguments)

        def collect() -> dict:
            finish()
            return out
        return collect
    workspace = cohort_workspace(arguments[0].shape[1], settings.tableau.c.shape[0])
    check_bundle(workspace, workspace_kinds(settings.tableau.c.shape[0]), members="first")
    call_interruptibly(simulate_cohort, *arguments, workspace)
    return lambda: out


def run_cohort(params: np.ndarray, valve_code: int, settings: SolverSettings,
               beats_min: int, beats_max: int, steady_tol: float,
               starts: np.ndarray | None = None) -> dict:
    """Integrate every member (column) of params on settings.device; returns the kernel's
    output arrays (the same on either device, rows members first)."""
    return launch_cohort(params, valve_code, settings, beats_min, beats_max, steady_tol,
                         starts)()


COMPILE_NOTICE_AFTER_S = 2.0  # loading the kernels from the disk cache takes less
COMPILE_NOTICES = {
    "cpu": "compiling the kernels, once (about 1-2 min; later runs load them from disk)",
    "cuda": "compiling the kernels for the CPU and the GPU, once (about 2 min on the CPU and "
            "under a minute for the GPU; later runs load them from disk)",
}


def _signature(arguments: tuple) -> tuple:
    """The argument types Numba compiles a kernel for, from the arguments it will be given."""
    return tuple(numba.typeof(a) for a in arguments)


def compile_pending(pending: list, gpu_stages: int | None) -> None:
    """Compile each (kernel, signature) of ``pending``, and the GPU kernel for a method of
    gpu_stages stages where given."""
    for kernel, signature in pending:
        kernel.compile(signature)
    if gpu_stages is not None:
        from popsim.kernels.gpu import cohort_kernel_for
        cohort_kernel_for(gpu_stages)


def compile_kernels(settings: SolverSettings, say: Callable[[str], None] | None = None) -> float:
    """Compile, or load from Numba's disk cache, every kernel a cohort on settings.device
    runs (the one-member integrator with waveform that finds the nominal start, and the cohort
    kernel), before any member runs. Where that takes longer than COMPILE_NOTICE_AFTER_S,
    ``say`` is told once that the kernels are being compiled, and then how long it took.
    Returns the seconds it took (0 where this process has them already)."""
    vector = np.zeros((layout.N_PARAMS, 1))
    arguments = _cohort_arguments(vector, 0, settings, 1, 1, 0.0, None)
    n_stages = settings.tableau.c.shape[0]
    one_member = member_arguments(vector[:, 0], 0, settings, 1, 1, 0.0, None, 1)
    pending = [(simulate_member, _signature(one_member))]
    if settings.device == "cuda":
        from popsim.kernels.gpu import cohort_kernel_for
        gpu_pending = cohort_kernel_for.cache_info().currsize == 0
    else:
        gpu_pending = False
        cpu_arguments = (*arguments, cohort_workspace(1, n_stages))
        pending.append((simulate_cohort, _signature(cpu_arguments)))
    pending = [(kernel, signature) for kernel, signature in pending
               if signature not in kernel.overloads]
    if not pending and not gpu_pending:
        return 0.0
    start = time.monotonic()
    said = threading.Event()

    def tell() -> None:
        if say is not None:
            said.set()
            say(COMPILE_NOTICES[settings.device])

    notice = threading.Timer(COMPILE_NOTICE_AFTER_S, tell)
    notice.daemon = True
    notice.start()
    try:
        # in a thread of its own, as a kernel runs: Ctrl-C during the compile then reaches
        # the main thread, not LLVM's callbacks (where Python prints it and goes on)
        call_interruptibly(compile_pending, pending, n_stages if gpu_pending else None)
    finally:
        notice.cancel()
    elapsed = time.monotonic() - start
    if said.is_set():
        say(f"kernels compiled in {elapsed:.0f} s")
    return elapsed


def member_arguments(vector: np.ndarray, valve_code: int, settings: SolverSettings,
                     beats_min: int, beats_max: int, steady_tol: float, start,
                     max_rows: int, record: bool = True) -> tuple:
    """The one-member kernel's arguments (simulate_member): params, valve code, method,
    controls, start, outputs, waveform and workspace, the outputs and workspace a cohort of
    one (kernels/bundles.py); with ``record``, the waveform keeps the last beat's points."""
    y_start = paper_starts(1)[0] if start is None else np.ascontiguousarray(start, np.float64)
    method = method_bundle(settings)
    controls = controls_bundle(settings, beats_min, beats_max, steady_tol)
    outputs = allocate_outputs(1)
    workspace = cohort_workspace(1, method.c.shape[0])
    checked_bundles(method, controls, outputs, workspace)
    waveform = Waveform(record=bool(record), wave=np.empty((max_rows, N_WAVE_COLUMNS)),
                        wave_count=np.zeros(1, dtype=np.int64))
    check_bundle(waveform)
    return (np.ascontiguousarray(vector, dtype=np.float64), check_valve_code(valve_code),
            method, controls, y_start, outputs, waveform, workspace)


def run_member_with_waveform(vector: np.ndarray, valve_code: int, settings: SolverSettings,
                             beats: int, max_rows: int = 400_000, start=None,
                             steady_tol: float = 0.0, beats_min: int | None = None):
    """One member, recording the last beat's accepted points: exactly ``beats`` beats, or with
    steady_tol > 0 from beats_min up to ``beats`` until the beat-to-beat change is below it."""
    arguments = member_arguments(vector, valve_code, settings,
                                 beats if beats_min is None else beats_min, beats,
                                 steady_tol, start, max_rows)
    call_interruptibly(simulate_member, *arguments)
    outputs, waveform = arguments[5], arguments[6]
    return dict(outputs_dict(outputs), wave=waveform.wave[: waveform.wave_count[0]])


def status_name(code: int) -> str:
    """The row's status column of kernel status ``code`` (popsim.model.tables.STATUSES)."""
    return STATUSES[int(code)].outcome


def status_detail(code: int) -> str:
    """The row's status_detail column: why a member failed or did not converge."""
    return STATUSES[int(code)].reason
