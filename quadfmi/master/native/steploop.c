/* The master's step loop, compiled: steps a chunk of communication steps over FMUs that fmpy
 * loaded, instantiated and initialized (quadfmi/master/steploop.py builds this file with CMake and
 * loads it with ctypes).
 *
 * Semantics (docs/architecture.md, "Co-simulation semantics"; quadfmi/master/simulation.py):
 *   step k runs at t_k = start + k h (integer step counting);
 *   the signal table holds every output twice: table[0..n) as it was at t_k, table[n..2n) the
 *   current values; a component's inputs are gathered from either half by index (the coupling
 *   algorithm's choice, quadfmi/master/algorithm.py: Gauss-Seidel reads fresh the outputs with
 *   direct feedthrough of components that stepped before it, Jacobi none; values at t_k
 *   otherwise), then the inputs the caller manipulates (overridden, or biased) are changed;
 *   per component in order: fmi2SetReal (all Real inputs, one call), fmi2DoStep(t_k, h),
 *   fmi2GetReal (all Real outputs, one call, straight into the table), fmi2GetBoolean (one call);
 *   for an FMI 3.0 component (Plan.fmi_version 3) fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64 and
 *   fmi3GetBoolean in their places, a terminateSimulation from fmi3DoStep counting as a discard;
 *   its outputs are then checked at once: a NaN, or an infinity in a column that was finite at
 *   the start, stops the loop naming that component (the one that produced the value);
 *   after the step, every `every`-th step is written as one record in the caller's row layout
 *   (a NumPy structured dtype: the time, then chosen columns as doubles or as one-byte
 *   Booleans at given offsets), and, when a trace buffer is given, every step's whole current
 *   half of the table is copied to it (for observers that must see every step), and, when a
 *   compiled observer is given (observer.h), it is called with the row.
 *
 * Threads (pool.c): each component steps, on any of several threads, as soon as the components
 * it reads fresh values from have stepped (a dataflow graph per step, from the sources the
 * algorithm chose); every value is that of the sequential loop. Trace, observer and records stay on the
 * caller's thread, after each step's last component.
 *
 * No global state: everything lives in the caller's arrays.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "pool.h"
#include "observer.h"

typedef int (*set_real_fn)(void *, const unsigned *, size_t, const double *);
typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*get_real_fn)(void *, const unsigned *, size_t, double *);
typedef int (*get_boolean_fn)(void *, const unsigned *, size_t, int *);
/* FMI 3.0: one value per value reference (nValues = nvr), DoStep's output flags; Booleans are
 * C99 bool */
typedef int (*set_float64_fn)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*do_step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*get_float64_fn)(void *, const unsigned *, size_t, double *, size_t);
typedef int (*get_boolean3_fn)(void *, const unsigned *, size_t, bool *, size_t);

/* One component in step order; all arrays are owned by the caller. The four functions are the
 * FMI 2.0 ones or, with fmi_version 3, the FMI 3.0 ones (cast to their own types in call_*). */
typedef struct {
    void *component;
    long fmi_version;
    void *set_real;
    void *do_step;
    void *get_real;
    void *get_boolean;
    long n_inputs;            /* Real inputs */
    const unsigned *input_vrs;
    const long *input_sources; /* index into table[0..2n): below n the values at t_k, else this step's */
    const long *input_sources_turned; /* the same with the halves' roles turned: (source + n) mod 2n */
    double *input_buffer;
    long n_reals;             /* Real outputs, stored at table[n + first_column ...] */
    const unsigned *real_vrs;
    long n_booleans;          /* Boolean outputs, stored after the Real ones as 0.0 / 1.0 */
    const unsigned *boolean_vrs;
    void *boolean_buffer;     /* int (FMI 2.0) or bool (FMI 3.0) per Boolean output */
    long first_column;
    long n_manipulated;       /* inputs changed after they are gathered (0: none) */
    const long *manipulated_input;     /* their indices among the Real inputs */
    const double *manipulated_value;   /* the value set, or added */
    const unsigned char *manipulated_bias; /* 1: added to the gathered value (bias), 0: set (override) */
} Plan;

static int call_set_real(const Plan *p) {
    const size_t n = (size_t)p->n_inputs;
    if (p->fmi_version == 3)
        return ((set_float64_fn)p->set_real)(p->component, p->input_vrs, n, p->input_buffer, n);
    return ((set_real_fn)p->set_real)(p->component, p->input_vrs, n, p->input_buffer);
}

static int call_do_step(const Plan *p, double t, double h) {
    if (p->fmi_version == 3) {
        bool event = false, terminate = false, early = false;
        double last = t;
        const int status = ((do_step3_fn)p->do_step)(p->component, t, h, true, &event, &terminate,
                                                     &early, &last);
        return terminate && status < 2 ? 2 : status; /* asked to stop: a discard for the master */
    }
    return ((do_step_fn)p->do_step)(p->component, t, h, 1);
}

static int call_get_real(const Plan *p, double *out) {
    const size_t n = (size_t)p->n_reals;
    if (p->fmi_version == 3)
        return ((get_float64_fn)p->get_real)(p->component, p->real_vrs, n, out, n);
    return ((get_real_fn)p->get_real)(p->component, p->real_vrs, n, out);
}

static int call_get_boolean(const Plan *p) {
    const size_t n = (size_t)p->n_booleans;
    if (p->fmi_version == 3)
        return ((get_boolean3_fn)p->get_boolean)(p->component, p->boolean_vrs, n,
                                                 (bool *)p->boolean_buffer, n);
    return ((get_boolean_fn)p->get_boolean)(p->component, p->boolean_vrs, n, (int *)p->boolean_buffer);
}

static double boolean_value(const Plan *p, long j) {
    if (p->fmi_version == 3) return ((const bool *)p->boolean_buffer)[j] ? 1.0 : 0.0;
    return ((const int *)p->boolean_buffer)[j] ? 1.0 : 0.0;
}

/* The layout of one record: `time` (a double at offset 0), then n columns of the table, each
 * stored at offset[i] as a double or, where boolean[i], as one byte 0/1. */
typedef struct {
    long n;
    const long *column;
    const long *offset;
    const unsigned char *boolean;
    long row_bytes;
} RecordLayout;

/* Where and why a chunk stopped early. */
typedef struct {
    long step;      /* k of the failing step */
    long plan;      /* index into the plans */
    int function;   /* FN_* below */
    int status;     /* the FMI status returned */
    long column;    /* for FN_NOT_FINITE: the column */
} Failure;

enum { FN_SET_REAL = 1, FN_DO_STEP = 2, FN_GET_REAL = 3, FN_GET_BOOLEAN = 4, FN_NOT_FINITE = 5,
       FN_RECORDS_FULL = 6, FN_OBSERVER_STOPPED = 7, FN_NO_MEMORY = 8 };

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* The clock around the FMI calls: the time-stamp counter where there is one (~9 ns a read here,
 * against 23 for clock_gettime: two reads a component and step were ~10 % of Example 2's loop),
 * converted to seconds by the chunk's own ratio of monotonic seconds to ticks (ticks_per_second);
 * elsewhere nanoseconds of the monotonic clock. */
#if defined(__x86_64__)
#include <x86intrin.h>
static unsigned long long ticks(void) { return __rdtsc(); }
#else
static unsigned long long ticks(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (unsigned long long)ts.tv_sec * 1000000000ull + (unsigned long long)ts.tv_nsec;
}
#endif

static void fill_failure(Failure *failure, long step, long plan, int function, int status, long column) {
    failure->step = step;
    failure->plan = plan;
    failure->function = function;
    failure->status = status;
    failure->column = column;
}

static void write_record(const RecordLayout *layout, unsigned char *row, double t, const double *current) {
    memcpy(row, &t, sizeof t);
    for (long i = 0; i < layout->n; ++i) {
        const double v = current[layout->column[i]];
        if (layout->boolean[i])
            row[layout->offset[i]] = v != 0.0;
        else
            memcpy(row + layout->offset[i], &v, sizeof v);
    }
}

/* Entries between two components' in fmu_seconds and the chunk's ticks: a cache line each, so
 * that threads stepping neighbours do not write the same line (steploop.py's SECONDS_STRIDE). */
#define SECONDS_STRIDE 8

#define EXPONENT_BITS 0x7ff0000000000000ull

/* What one step of the components needs (the task of pool.h over plan indices). */
typedef struct {
    const Plan *plans;
    const double *table;        /* both halves: the values at t_k in one, this step's in the other */
    long n_columns;
    long shift;                 /* n_columns when the values at t_k are in the upper half, else 0 */
    double *current;            /* the half this step writes */
    const unsigned char *finite_at_start;
    double t, h;
    unsigned long long *fmu_ticks; /* or NULL: per component (at [i * SECONDS_STRIDE]), the
                                      chunk's ticks inside its FMI calls */
    Failure *failures;          /* per plan: what failed (function, status, column) */
} StepWork;

/* Component i's step: inputs gathered and set, fmi2DoStep, outputs read and checked. 0, or -1
 * with work->failures[i] filled. */
static int step_plan(void *context, long i) {
    const StepWork *w = context;
    const Plan *p = &w->plans[i];
    const long *sources = w->shift ? p->input_sources_turned : p->input_sources;
    for (long j = 0; j < p->n_inputs; ++j) p->input_buffer[j] = w->table[sources[j]];
    for (long j = 0; j < p->n_manipulated; ++j) {
        double *input = &p->input_buffer[p->manipulated_input[j]];
        *input = p->manipulated_bias[j] ? *input + p->manipulated_value[j] : p->manipulated_value[j];
    }
    const unsigned long long t0 = w->fmu_ticks ? ticks() : 0;
    int status = 0, function = 0;
    if (p->n_inputs > 0 && (status = call_set_real(p)) > 1)
        function = FN_SET_REAL;
    else if ((status = call_do_step(p, w->t, w->h)) > 1)
        function = FN_DO_STEP;
    else if (p->n_reals > 0 && (status = call_get_real(p, w->current + p->first_column)) > 1)
        function = FN_GET_REAL;
    else if (p->n_booleans > 0 && (status = call_get_boolean(p)) > 1)
        function = FN_GET_BOOLEAN;
    if (w->fmu_ticks) w->fmu_ticks[i * SECONDS_STRIDE] += ticks() - t0;
    if (function) {
        fill_failure(&w->failures[i], 0, i, function, status, -1);
        return -1;
    }
    double *out = w->current + p->first_column;
    for (long j = 0; j < p->n_booleans; ++j) out[p->n_reals + j] = boolean_value(p, j);
    /* any output NaN or infinite, in one branch-free pass: an exponent of all ones plus one
     * carries into the sign bit */
    uint64_t carry = 0;
    for (long j = 0; j < p->n_reals; ++j) {
        uint64_t bits;
        memcpy(&bits, &out[j], sizeof bits);
        carry |= (bits & EXPONENT_BITS) + (1ull << 52);
    }
    for (long j = 0; (carry >> 63) && j < p->n_reals; ++j) {
        const double v = out[j];
        if (isnan(v) || (isinf(v) && w->finite_at_start[p->first_column + j])) {
            fill_failure(&w->failures[i], 0, i, FN_NOT_FINITE, 0, p->first_column + j);
            return -1;
        }
    }
    return 0;
}

/* Every component once: in order, or as a dataflow graph on the pool. Returns the first failing
 * plan in the step order, or -1. */
static long step_components(const StepWork *w, long n_plans, Pool *pool) {
    if (pool) return quadfmi_pool_step(pool);
    for (long i = 0; i < n_plans; ++i)
        if (step_plan((void *)w, i)) return i;
    return -1;
}

/* The chunk's steps on the components (step_components) and, per step, the trace, the observer
 * and the records on this thread. The halves of the table take turns: each step writes every
 * column (every output of every component) into the half that held the values before t_k, the
 * other holding those at t_k, so no step copies the table (and no thread re-reads a whole
 * table another has just written); the caller's layout, the latest values in the upper half,
 * is restored at the end (finish_chunk). */
static int run_steps(StepWork *work, long n_plans, long n_columns, double start, long k_begin,
                     long k_end, long every, const RecordLayout *layout, unsigned char *records,
                     long max_records, long *records_done, double *trace, long max_trace,
                     long *trace_done, Failure *failure, const Observer *observer, Pool *pool) {
    double *table = (double *)work->table;
    const double step = work->h;
    long n_records = 0, n_trace = 0;
    for (long k = k_begin; k < k_end; ++k) {
        work->t = start + (double)k * step;
        work->shift = work->shift ? 0 : n_columns;      /* the half written last: now at t_k */
        double *current = work->current = table + (work->shift ? 0 : n_columns);
        const long failed = step_components(work, n_plans, pool);
        if (failed >= 0) {
            *failure = work->failures[failed];
            failure->step = k;
            return -1;
        }
        if (trace) {
            if (n_trace == max_trace) { /* the caller sizes the chunk to its buffers: never here */
                fill_failure(failure, k, -1, FN_RECORDS_FULL, 0, -1);
                return -1;
            }
            memcpy(trace + n_trace * n_columns, current, sizeof(double) * (size_t)n_columns);
            *trace_done = ++n_trace;
        }
        if (observer && observer->row(observer->state, current, start + (double)(k + 1) * step) < 0) {
            fill_failure(failure, k, -1, FN_OBSERVER_STOPPED, 0, -1);
            return -1;
        }
        if ((k + 1) % every == 0) {
            if (n_records == max_records) {
                fill_failure(failure, k, -1, FN_RECORDS_FULL, 0, -1);
                return -1;
            }
            write_record(layout, records + n_records * layout->row_bytes,
                         start + (double)(k + 1) * step, current);
            *records_done = ++n_records;
        }
    }
    return 0;
}

/* Steps k = k_begin .. k_end - 1. Returns 0, or -1 on a failure (described in *failure).
 * Records (every `every`-th step, at most max_records) go to `records`, *records_done counts
 * them; with `trace` non-NULL every step's current values go there too (at most max_trace
 * rows of n_columns), *trace_done counts them; both count the rows written before a failure.
 * finite_at_start[c] is 1 for columns that must stay finite (any NaN always fails).
 * fmu_seconds (n_plans entries SECONDS_STRIDE apart, or NULL) accumulates the time spent inside each component's
 * FMI calls. observer (or NULL) is called with every step's row (its buffers sized by the
 * caller for the chunk). graph (or NULL: one thread) with n_threads > 1 steps the components
 * on that many threads, each after the components it reads fresh (pool.h); the results are
 * those of one thread, bitwise. When several components fail in a step, the first in the step
 * order is reported (the one the sequential loop stops at). */
int quadfmi_run_chunk(const Plan *plans, long n_plans, double *table, long n_columns,
                      const unsigned char *finite_at_start, double start, double step,
                      long k_begin, long k_end, long every, const RecordLayout *layout,
                      unsigned char *records, long max_records, long *records_done,
                      double *trace, long max_trace, long *trace_done,
                      double *fmu_seconds, Failure *failure, const Observer *observer, const Graph *graph) {
    *records_done = 0;
    *trace_done = 0;
    Failure *failures = calloc((size_t)(n_plans > 0 ? n_plans : 1), sizeof *failures);
    if (!failures) {
        fill_failure(failure, k_begin, -1, FN_NO_MEMORY, 0, -1);
        return -1;
    }
    unsigned long long *fmu_ticks = NULL;
    if (fmu_seconds && !(fmu_ticks = aligned_alloc(64, sizeof *fmu_ticks * SECONDS_STRIDE * (size_t)(n_plans + 1)))) {
        free(failures);
        fill_failure(failure, k_begin, -1, FN_NO_MEMORY, 0, -1);
        return -1;
    }
    if (fmu_ticks) memset(fmu_ticks, 0, sizeof *fmu_ticks * SECONDS_STRIDE * (size_t)(n_plans + 1));
    const double seconds0 = now();
    const unsigned long long ticks0 = ticks();
    StepWork work = {plans, table, n_columns, 0, table + n_columns, finite_at_start, 0.0, step,
                     fmu_ticks, failures};
    Pool *pool = graph && graph->n_threads > 1 && graph->n_tasks == n_plans
                     ? quadfmi_pool_start(graph, step_plan, &work) : NULL;
    const int rc = run_steps(&work, n_plans, n_columns, start, k_begin, k_end, every, layout, records,
                             max_records, records_done, trace, max_trace, trace_done, failure, observer,
                             pool);
    quadfmi_pool_stop(pool);
    if (fmu_ticks) {
        const unsigned long long elapsed = ticks() - ticks0;
        const double per_tick = elapsed ? (now() - seconds0) / (double)elapsed : 0.0;
        for (long i = 0; i < n_plans; ++i)
            fmu_seconds[i * SECONDS_STRIDE] += per_tick * (double)fmu_ticks[i * SECONDS_STRIDE];
        free(fmu_ticks);
    }
    if (work.current == table)                 /* the latest values back in the upper half */
        memcpy(table + n_columns, table, sizeof(double) * (size_t)n_columns);
    free(failures);
    return rc;
}
