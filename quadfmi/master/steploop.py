"""The master's compiled step loop: ``quadfmi/master/native/steploop.c`` built with CMake, loaded with ctypes.

fmpy reads, extracts, loads, instantiates and initializes the FMUs (:mod:`quadfmi.master`);
this module hands the loaded FMI function pointers, value references and signal-table indices
to C, which steps a chunk of communication steps without returning to Python. Between chunks
the master reports progress, lets Ctrl-C through and passes the recorded rows on.

After each step the loop calls a compiled observer, if given (``native/observer.h``,
:mod:`quadfmi.master.observers`). The same library holds one (``native/summary.c``,
:class:`quadfmi.master.accumulator.SummaryAccumulator`) and the results CSV's text
(``native/csv.c`` over Ryu's digits in ``native/ryu/``, used by
:class:`quadfmi.master.results.CsvWriter`); the threads' plan is :mod:`quadfmi.master.schedule`.

Why C over ctypes and not a JIT: the loop is a few hundred lines of plain C11 (POSIX threads its
only dependency), built by the same CMake toolchain as the FMUs; a JIT (numba, cffi's API mode) would add a heavy
dependency for the same machine code, and the FMI calls are foreign function pointers either
way.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from quadfmi.fmu.build_cache import inputs_digest, is_up_to_date, record_build
from quadfmi.fmu.native_build import cmake_executable, forget_cache_of_other_source, locked, run_logged
from quadfmi.master.schedule import check_schedule, dependencies, plan_threads, previous_reads
from quadfmi.paths import CHECKOUT_DIR, PREBUILT_DIR, build_dir as default_build_dir

SOURCE_DIR = Path(__file__).resolve().parent / "native"
LIBRARY_NAME = "libquadfmi_steploop.so"

#: the ``function`` codes of a :class:`Failure` that name no FMI call (1-4 are the component's
#: set, do-step, get and get-Boolean calls, named by its FmiCalls)
LOOP_CHECKS = {5: "output check", 6: "records buffer", 7: "observer", 8: "memory for the step loop"}
NOT_FINITE = 5


def function_name(calls, code: int) -> str:
    """The name of a :class:`Failure`'s ``function`` code for a component hosted with ``calls``
    (its :class:`quadfmi.master.hosting.FmiCalls`; None for no component)."""
    if calls is not None and 1 <= code <= 4:
        return (calls.set_real, calls.do_step, calls.get_real, calls.get_boolean)[code - 1]
    return LOOP_CHECKS.get(code, "?")

_double_p = ctypes.POINTER(ctypes.c_double)
_uint_p = ctypes.POINTER(ctypes.c_uint)
_long_p = ctypes.POINTER(ctypes.c_long)


class Plan(ctypes.Structure):
    """One component in step order (``Plan`` of steploop.c)."""

    _fields_ = [("component", ctypes.c_void_p), ("fmi_version", ctypes.c_long),
                ("set_real", ctypes.c_void_p), ("do_step", ctypes.c_void_p),
                ("get_real", ctypes.c_void_p), ("get_boolean", ctypes.c_void_p),
                ("n_inputs", ctypes.c_long), ("input_vrs", _uint_p), ("input_sources", _long_p),
                ("input_buffer", _double_p),
                ("n_reals", ctypes.c_long), ("real_vrs", _uint_p),
                ("n_booleans", ctypes.c_long), ("boolean_vrs", _uint_p), ("boolean_buffer", ctypes.c_void_p),
                ("first_column", ctypes.c_long), ("n_manipulated", ctypes.c_long),
                ("manipulated_input", _long_p), ("manipulated_value", _double_p),
                ("manipulated_bias", ctypes.POINTER(ctypes.c_ubyte))]


class RecordLayout(ctypes.Structure):
    """How a record is laid out (``RecordLayout`` of steploop.c): a NumPy structured row."""

    _fields_ = [("n", ctypes.c_long), ("column", _long_p), ("offset", _long_p),
                ("boolean", ctypes.POINTER(ctypes.c_ubyte)), ("row_bytes", ctypes.c_long)]


class Failure(ctypes.Structure):
    """Where and why a chunk stopped (``Failure`` of steploop.c)."""

    _fields_ = [("step", ctypes.c_long), ("plan", ctypes.c_long), ("function", ctypes.c_int),
                ("status", ctypes.c_int), ("column", ctypes.c_long)]


def build_library(build_dir: Path | str | None = None, force: bool = False) -> Path:
    """Compile the step loop with CMake into ``build_dir`` (default ``build/cmake/steploop`` of
    :func:`quadfmi.paths.build_dir`) when its sources changed; return the library's path (CMake
    failures raise :class:`quadfmi.fmu.native_build.NativeBuildError` with the log's tail).
    Installed from a wheel, the default is the wheel's prebuilt library."""
    if build_dir is None and CHECKOUT_DIR is None and (PREBUILT_DIR / LIBRARY_NAME).is_file():
        return PREBUILT_DIR / LIBRARY_NAME
    build_dir = Path(build_dir) if build_dir is not None else default_build_dir() / "cmake" / "steploop"
    build_dir = build_dir.resolve()
    target = build_dir / LIBRARY_NAME
    sources = sorted(SOURCE_DIR.rglob("*.[ch]")) + [SOURCE_DIR / "CMakeLists.txt"]
    digest = inputs_digest(sources, "steploop")
    with locked(build_dir.parent / "steploop.lock"):
        if not force and is_up_to_date(target, digest):
            return target
        cmake = cmake_executable()
        forget_cache_of_other_source(build_dir, SOURCE_DIR)
        run_logged([cmake, "-S", str(SOURCE_DIR), "-B", str(build_dir), "-DCMAKE_BUILD_TYPE=Release"])
        run_logged([cmake, "--build", str(build_dir)])
        record_build(target, digest)
    return target


_LIBRARY: ctypes.CDLL | None = None


def library() -> ctypes.CDLL:
    """The loaded step-loop library (built on first use)."""
    global _LIBRARY
    if _LIBRARY is None:
        lib = ctypes.CDLL(str(build_library()))
        fn = lib.quadfmi_run_chunk
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.POINTER(Plan), ctypes.c_long, _double_p, ctypes.c_long,
                       ctypes.POINTER(ctypes.c_ubyte), ctypes.c_double, ctypes.c_double,
                       ctypes.c_long, ctypes.c_long, ctypes.c_long, ctypes.POINTER(RecordLayout),
                       ctypes.c_void_p, ctypes.c_long, _long_p, _double_p, ctypes.c_long, _long_p,
                       _double_p, ctypes.POINTER(Failure), ctypes.c_void_p, ctypes.POINTER(Graph), _double_p]
        lib.quadfmi_csv_capacity.restype = ctypes.c_long
        lib.quadfmi_csv_capacity.argtypes = [ctypes.c_long, ctypes.c_long]
        lib.quadfmi_csv_rows.restype = ctypes.c_long
        lib.quadfmi_csv_rows.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_long, _long_p,
                                         ctypes.POINTER(ctypes.c_ubyte), ctypes.c_void_p]
        _LIBRARY = lib
    return _LIBRARY


class Graph(ctypes.Structure):
    """The components, who reads whom (fresh, or as of ``t_k`` across threads), which thread steps
    which in what order, and the ring's slots (``Graph`` of pool.h)."""

    _fields_ = [("n_tasks", ctypes.c_long), ("producer_start", _long_p), ("producers", _long_p),
                ("previous_start", _long_p), ("previous", _long_p), ("reader_start", _long_p),
                ("readers", _long_p), ("thread_of", _long_p), ("n_threads", ctypes.c_long),
                ("thread_start", _long_p), ("tasks", _long_p), ("slots", ctypes.c_long),
                ("stall_thread", ctypes.c_long), ("stall_seconds", ctypes.c_double)]


#: doubles between two components' FMI times (a cache line: steploop.c's SECONDS_STRIDE)
SECONDS_STRIDE = 8

#: steps stepped on one thread, timing each component, before the threads' schedule is planned
#: from those times (:func:`quadfmi.master.schedule.plan_threads`)
PLAN_STEPS = 100


def planning_costs(rates) -> np.ndarray:
    """Per component, the cost a step of it is planned with: the median over the chunks timed
    before the threads are planned of its seconds a step in that chunk (``rates``, a row per
    chunk). A chunk in which the system took the core from a component (milliseconds, against
    a step's microseconds) counts as one chunk; in a sum over those steps it would be that
    component's cost many times over, and its thread's share would be planned that much too
    small."""
    return np.median(np.asarray(rates, dtype=float), axis=0)


#: how long a chunk of steps may grow to take (s; :class:`quadfmi.master.simulation.Simulation`): on
#: several threads longer, since they meet at each chunk's end and no thread's lead outlasts it
CHUNK_SECONDS, THREADS_CHUNK_SECONDS = 0.02, 0.2

#: how many steps a thread may run ahead of the slowest reader of its outputs (pool.h: the ring
#: holds that many copies of the table and two more): at most, and at least, whatever the size;
#: and the ring's size otherwise, about a core's cache: each step writes a slot that was last
#: written slots steps before, so a ring beyond the cache has every step write cold lines (48 quads
#: with the radio: 130 slots in 9.5 MB had the FMI calls take 10 % longer than 14 in 1 MB)
MAX_LEAD, MIN_LEAD = 128, 4
RING_BYTES = 2**20


def ring_slots(n_columns: int, threads: int) -> int:
    """The copies of the table in the ring of a loop on ``threads`` threads: two on one thread
    (the table itself), else as many as :data:`RING_BYTES` hold, at least :data:`MIN_LEAD` + 2,
    at most :data:`MAX_LEAD` + 2."""
    if threads < 2:
        return 2
    return 2 + min(MAX_LEAD, max(MIN_LEAD, RING_BYTES // (8 * max(1, n_columns)) - 2))


def _address(function) -> int:
    return ctypes.cast(function, ctypes.c_void_p).value


class StepLoop:
    """A chunked step loop over loaded FMUs.

    Parameters
    ----------
    components : sequence
        In step order, each with ``fmu`` (an instantiated, initialized fmpy ``FMU2Slave`` or
        ``FMU3Slave``), ``calls`` (its :class:`quadfmi.master.hosting.FmiCalls`),
        ``real_inputs``, ``real_outputs``, ``bool_outputs`` (model-description variables),
        ``sources`` (signal-table index of each Real input, into both halves) and ``slot``
        (its first output column).
    table : numpy.ndarray
        The signal table, ``2 n`` doubles (values at the step's start, then current ones; after a
        chunk the current ones, as each step writes every column; after a failure the failing
        step's partial ones).
    finite_at_start : numpy.ndarray of bool
        Per column: must stay finite (NaN always stops the loop).
    start, step : float
        ``t_k = start + k step``.
    every : int
        Record every ``every``-th step.
    record_dtype : numpy.dtype
        The records' structured dtype: ``time`` first, then fields named after table columns
        (``float64`` or ``bool``).
    columns : sequence of str
        The table's column names.
    timing : bool
        Accumulate the time inside each component's FMI calls (:attr:`fmu_seconds`).
    threads : int
        Threads stepping the components (the run plan's, checked there), the caller's included, each its list of components
        (:func:`quadfmi.master.schedule.plan_threads`, planned from the FMI calls' times of the first :data:`PLAN_STEPS`
        steps, stepped on one thread, :func:`planning_costs`; at once and as equals when none were timed), each component after what it
        reads (:func:`quadfmi.master.schedule.dependencies`, :func:`~quadfmi.master.schedule.previous_reads`),
        a thread up to :attr:`slots` - 2 steps ahead of the others (``native/pool.h``); the
        results are bitwise those of one thread.
    """

    def __init__(self, components, table: np.ndarray, finite_at_start: np.ndarray, start: float,
                 step: float, every: int, record_dtype: np.dtype, columns, timing: bool = True, *,
                 threads: int):
        self._lib = library()
        self.table = table
        self.n_columns = table.size // 2
        self.start, self.step, self.every = float(start), float(step), int(every)
        self.record_dtype = np.dtype(record_dtype)
        self._finite = np.ascontiguousarray(finite_at_start, dtype=np.uint8)
        self._keep = []                      # arrays the plans and the layout point into
        self._manipulated: dict[int, tuple] = {}     # per component, the arrays of manipulate()
        self.threads = int(threads)
        written = sorted(c for comp in components
                         for c in range(comp.slot, comp.slot + len(comp.real_outputs) + len(comp.bool_outputs)))
        if written != list(range(self.n_columns)):     # the halves take turns (steploop.c's run_steps)
            raise ValueError("every column of the table must be an output of exactly one component")
        self.plans = (Plan * len(components))()
        self._calls = [comp.calls for comp in components]
        for plan, comp in zip(self.plans, components):
            f = comp.fmu._functions
            plan.component = comp.fmu.component
            plan.fmi_version = comp.calls.version
            plan.set_real = _address(f[comp.calls.set_real])
            plan.do_step = _address(f[comp.calls.do_step])
            plan.get_real = _address(f[comp.calls.get_real])
            plan.get_boolean = _address(f[comp.calls.get_boolean])
            plan.n_inputs = len(comp.real_inputs)
            plan.input_vrs = self._vrs(comp.real_inputs)
            sources = np.asarray(comp.sources, dtype=np.int_)
            plan.input_sources = self._array(sources, _long_p)
            plan.input_buffer = self._lines(len(comp.real_inputs)).ctypes.data_as(_double_p)
            plan.n_reals = len(comp.real_outputs)
            plan.real_vrs = self._vrs(comp.real_outputs)
            plan.n_booleans = len(comp.bool_outputs)
            plan.boolean_vrs = self._vrs(comp.bool_outputs)
            plan.boolean_buffer = self._lines(len(comp.bool_outputs)).ctypes.data_as(ctypes.c_void_p)  # int or bool values
            plan.first_column = comp.slot
        index = {name: i for i, name in enumerate(columns)}
        names = self.record_dtype.names
        if names[0] != "time" or self.record_dtype.fields["time"][1] != 0:
            raise ValueError("the record dtype must start with the field 'time'")
        fields = [self.record_dtype.fields[name] for name in names[1:]]
        self.layout = RecordLayout(
            n=len(fields),
            column=self._array(np.array([index[name] for name in names[1:]], dtype=np.int_), _long_p),
            offset=self._array(np.array([offset for _, offset in fields], dtype=np.int_), _long_p),
            boolean=self._array(np.array([kind == np.bool_ for kind, _ in fields], dtype=np.uint8),
                                ctypes.POINTER(ctypes.c_ubyte)),
            row_bytes=self.record_dtype.itemsize)
        self._producers = dependencies(components, self.n_columns)
        self._previous = previous_reads(components, self.n_columns)
        self.slots = ring_slots(self.n_columns, self.threads)
        #: (thread, seconds): that thread sleeps so long before each step (for the tests: a thread
        #: made to trail, or its others to lead, as far as the waits let them); set before the
        #: threads are planned
        self.stall = (0, 0.0)
        self.lists = self.graph = self._ring = None   # the threads' lists, Graph and ring: once PLAN_STEPS steps are timed
        # the steps so far; per chunk before the threads are planned, each component's seconds a step
        self._steps, self._rates = 0, []
        # a cache line per component: a thread's writes do not evict another's lines
        # (and one for the caller's observing of the steps: records, trace, summary)
        self._seconds = self._lines(SECONDS_STRIDE * (len(components) + 1)).reshape(-1, SECONDS_STRIDE) if timing else None
        self._failure = Failure()
        self._records_done = ctypes.c_long(0)
        self._trace_done = ctypes.c_long(0)
        self._fixed = self._fixed_arguments()

    def _fixed_arguments(self) -> dict:
        """The arguments of every chunk that never change, converted once: a chunk of one step
        (``Simulation.step(1)``) spent half its time converting them."""
        return {"table": self.table.ctypes.data_as(_double_p),
                "finite": self._finite.ctypes.data_as(ctypes.POINTER(ctypes.c_ubyte)),
                "layout": ctypes.byref(self.layout), "records_done": ctypes.byref(self._records_done),
                "trace_done": ctypes.byref(self._trace_done), "failure": ctypes.byref(self._failure),
                "seconds": None if self._seconds is None else self._seconds.ctypes.data_as(_double_p)}

    def manipulate(self, component: int, changes: dict[int, tuple[bool, float]]) -> None:
        """From the next step on, change the gathered inputs of the component at ``component`` in
        step order: ``{index among its Real inputs: (bias, value)}``, each replaced by ``value``
        (override) or with ``value`` added (bias); ``{}`` leaves them all as gathered again."""
        indices = sorted(changes)
        arrays = (np.array(indices or [0], dtype=np.int_),
                  np.array([float(changes[i][1]) for i in indices] or [0.0]),
                  np.array([bool(changes[i][0]) for i in indices] or [0], dtype=np.uint8))
        self._manipulated[component] = arrays         # kept alive while the plan points into them
        plan = self.plans[component]
        plan.n_manipulated = len(indices)
        plan.manipulated_input = arrays[0].ctypes.data_as(_long_p)
        plan.manipulated_value = arrays[1].ctypes.data_as(_double_p)
        plan.manipulated_bias = arrays[2].ctypes.data_as(ctypes.POINTER(ctypes.c_ubyte))

    @property
    def chunk_seconds(self) -> float:
        """How long a chunk may grow to take: :data:`CHUNK_SECONDS`, or :data:`THREADS_CHUNK_SECONDS`
        once the threads are planned."""
        return CHUNK_SECONDS if self.graph is None else THREADS_CHUNK_SECONDS

    @property
    def fmu_seconds(self) -> np.ndarray | None:
        """Per component, in the given step order: the time inside its FMI calls (None without timing)."""
        return None if self._seconds is None else self._seconds[:-1, 0].copy()

    def _graph(self, lists) -> Graph:
        """The :class:`Graph` of the loop's components stepped as ``lists`` (one per thread)."""
        producers, previous = self._producers, self._previous
        thread_of = np.zeros(len(producers), dtype=np.int_)
        for t, tasks in enumerate(lists):
            thread_of[tasks] = t
        across = [[j for j in before if thread_of[j] != thread_of[i]] for i, before in enumerate(previous)]
        readers: list[set] = [set() for _ in producers]
        for i, before in enumerate(producers):
            for j in before + previous[i]:
                if thread_of[j] != thread_of[i]:
                    readers[j].add(i)

        def flat(lists_):
            start = np.cumsum([0] + [len(x) for x in lists_]).astype(np.int_)
            values = np.array([i for x in lists_ for i in x] or [0], dtype=np.int_)
            return self._array(start, _long_p), self._array(values, _long_p)

        producer_start, flat_producers = flat(producers)
        previous_start, flat_previous = flat(across)
        reader_start, flat_readers = flat([sorted(r) for r in readers])
        thread_start, tasks = flat(lists)
        return Graph(n_tasks=len(producers), producer_start=producer_start, producers=flat_producers,
                     previous_start=previous_start, previous=flat_previous, reader_start=reader_start,
                     readers=flat_readers, thread_of=self._array(thread_of, _long_p), n_threads=len(lists),
                     thread_start=thread_start, tasks=tasks, slots=self.slots,
                     stall_thread=int(self.stall[0]), stall_seconds=float(self.stall[1]))

    def _lines(self, n: int) -> np.ndarray:
        """``n`` zero doubles (at least one) on cache lines of their own (64-byte aligned, padded),
        kept alive with the loop: the buffers one thread writes while another steps."""
        size = -(-max(1, n) // 8) * 8
        raw = np.zeros(size + 8)
        first = (-raw.ctypes.data % 64) // 8
        self._keep.append(raw)
        return raw[first:first + size]

    def _array(self, array: np.ndarray, pointer_type):
        array = np.ascontiguousarray(array)
        self._keep.append(array)
        return array.ctypes.data_as(pointer_type)

    def _vrs(self, variables):
        return self._array(np.array([v.valueReference for v in variables], dtype=np.uintc), _uint_p)

    def run(self, k_begin: int, k_end: int, records: np.ndarray, trace: np.ndarray | None = None,
            observer=None) -> tuple[int, int]:
        """Step ``k_begin .. k_end - 1``.

        Every ``every``-th step is written to ``records`` (a contiguous array of the record
        dtype with room for every record of the chunk); with ``trace`` (a C-contiguous float64
        array of rows x columns with room for every step of the chunk) every step's values too;
        with ``observer`` (a :class:`~quadfmi.master.observers.CompiledObserver`, whose buffers
        hold the chunk's steps) it is called with every step's row.
        Returns the numbers of records and trace rows written.

        Raises
        ------
        LoopFailure
            An FMI call failed or an output is not finite; it carries the failing step, the
            component index in step order, the function, the status, the column and the records
            and trace rows written before the failure.
        """
        if records.dtype != self.record_dtype or not records.flags.c_contiguous:
            raise ValueError("records must be a contiguous array of the loop's record dtype")
        if trace is not None and (trace.dtype != np.float64 or not trace.flags.c_contiguous
                                  or trace.ndim != 2 or trace.shape[1] != self.n_columns):
            raise ValueError("trace must be a C-contiguous float64 array of rows x columns")
        if self.threads > 1 and self.graph is None and (self._seconds is None or self._steps >= PLAN_STEPS):
            # per component, then the caller's observing of a step (the last of the timed rows)
            costs = planning_costs(self._rates) if self._rates else np.append(np.ones(len(self.plans)), 0.0)
            self.lists = plan_threads(self._producers, self._previous, costs[:-1], self.threads, caller=costs[-1])
            check_schedule(self._producers, self.lists)
            self.graph = self._graph(self.lists)
            if self.slots > 2:                   # the ring, kept between chunks (steploop.c's slot_doubles)
                self._ring = self._lines(self.slots * -(-self.n_columns // 8) * 8).ctypes.data_as(_double_p)
        self._steps += k_end - k_begin
        timed = self._seconds[:, 0].copy() if self.graph is None and self.threads > 1 and self._seconds is not None else None
        fixed = self._fixed
        status = self._lib.quadfmi_run_chunk(
            self.plans, len(self.plans), fixed["table"], self.n_columns, fixed["finite"], self.start, self.step,
            k_begin, k_end, self.every, fixed["layout"], records.ctypes.data, len(records), fixed["records_done"],
            trace.ctypes.data_as(_double_p) if trace is not None else None,
            len(trace) if trace is not None else 0, fixed["trace_done"], fixed["seconds"], fixed["failure"],
            observer.pointer if observer is not None else None,
            ctypes.byref(self.graph) if self.graph is not None else None, self._ring)
        if status < 0:
            f = self._failure
            calls = self._calls[f.plan] if f.plan >= 0 else None
            raise LoopFailure(step=f.step, plan=f.plan, function=function_name(calls, f.function),
                              status=f.status, column=f.column, records=self._records_done.value,
                              trace=self._trace_done.value)
        if timed is not None and k_end > k_begin:
            self._rates.append((self._seconds[:, 0] - timed) / (k_end - k_begin))
        return self._records_done.value, self._trace_done.value


class LoopFailure(Exception):
    """A chunk stopped early (the master turns it into a :class:`~quadfmi.master.SimulationError`)."""

    def __init__(self, step: int, plan: int, function: str, status: int, column: int, records: int,
                 trace: int):
        super().__init__(f"{function} failed at step {step} (component {plan} in step order)")
        self.step, self.plan, self.function, self.status = step, plan, function, status
        self.column, self.records, self.trace = column, records, trace
