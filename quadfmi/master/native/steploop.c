/* The master's step loop, compiled: steps a chunk of communication steps over FMUs that fmpy
 * loaded, instantiated and initialized (quadfmi/master/steploop.py builds this file with CMake and
 * loads it with ctypes).
 *
 * Semantics (docs/architecture.md, "Co-simulation semantics"; quadfmi/master/simulation.py):
 *   step k runs at t_k = start + k h (integer step counting);
 *   the signal table holds every output in a ring of slots (two: the caller's table[0..2n); more
 *   with threads that run ahead, pool.h), step k writing its outputs into slot(k) while slot(k - 1)
 *   holds them as they were at t_k; a component's inputs are gathered from either by index (the
 *   coupling algorithm's choice, quadfmi/master/algorithm.py: Gauss-Seidel reads fresh the outputs
 *   with direct feedthrough of components that stepped before it, Jacobi none; values at t_k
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
 *   slot of the table is copied to it (for observers that must see every step), and, when a
 *   compiled observer is given (observer.h), it is called with the row.
 *
 * Threads (pool.c): each thread steps its list of components step after step, each component
 * as soon as what it reads is there (this step's outputs of the components it reads fresh, the
 * outputs at t_k of those on other threads it reads so) and the slot it overwrites is no longer
 * read; every value is that of the sequential loop. A thread may so run ahead of the others, up
 * to the ring's slots less two steps (pool.h). Trace, observer and records stay on the caller's
 * thread, each step's once every thread is done with it, in step order.
 *
 * What a radio (fmu_src/radio_model.cpp) means for this: it takes its inputs at the step they are
 * sent and hands them out L steps later, so its DoStep(t_k) needs its senders' outputs of step k
 * (their a_d, jerks and rates fresh, their plant states at t_k), whatever its latency L: the delay
 * is in the radio's state, which the loop cannot step without those inputs. So the receiver's
 * thread never runs ahead of its senders' threads; their threads may run ahead of it by as many
 * steps as the ring keeps, which the latency does not bound either (the values a late thread
 * still reads stay in their slot). With the radio on the receiver's thread and quads that hear
 * only quads of lower index, the reads between threads go one way and the threads meet only when
 * the ring is full or the upstream thread falls behind.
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
    const long *input_sources; /* index into [0..2n): below n the values at t_k, else this step's at source - n */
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

/* What the chunk's steps need: the components' (step_plan) and the caller's observers'
 * (observe_step). */
typedef struct {
    const Plan *plans;
    double *const *slot;        /* the ring: slot[(k - k_begin + 1) % slots] holds step k's outputs */
    long slots;
    long k_begin;
    long n_columns;
    const unsigned char *finite_at_start;
    double start, h;
    unsigned long long *fmu_ticks; /* or NULL: per component (at [i * SECONDS_STRIDE]), the
                                      chunk's ticks inside its FMI calls; at [n_plans *
                                      SECONDS_STRIDE] those observing its steps */
    long n_plans;
    Failure *failures;          /* per plan: what failed (step, function, status, column) */
    /* the observers, on the caller's thread */
    long every;
    const RecordLayout *layout;
    unsigned char *records;
    long max_records, n_records;
    double *trace;
    long max_trace, n_trace;
    const Observer *observer;
    Failure observer_failure;
} StepWork;

static double *slot_of(const StepWork *w, long k) {
    return w->slot[(k - w->k_begin + 1) % w->slots];
}

/* Component i's step k: inputs gathered and set, fmi2DoStep, outputs read and checked. 0, or -1
 * with work->failures[i] filled. */
static int step_plan(void *context, long k, long i) {
    const StepWork *w = context;
    const Plan *p = &w->plans[i];
    const long n = w->n_columns;
    double *current = slot_of(w, k);
    const double *at_start = slot_of(w, k - 1), *fresh = current - n;
    for (long j = 0; j < p->n_inputs; ++j) {
        const long source = p->input_sources[j];
        p->input_buffer[j] = source < n ? at_start[source] : fresh[source];
    }
    for (long j = 0; j < p->n_manipulated; ++j) {
        double *input = &p->input_buffer[p->manipulated_input[j]];
        *input = p->manipulated_bias[j] ? *input + p->manipulated_value[j] : p->manipulated_value[j];
    }
    const unsigned long long t0 = w->fmu_ticks ? ticks() : 0;
    int status = 0, function = 0;
    if (p->n_inputs > 0 && (status = call_set_real(p)) > 1)
        function = FN_SET_REAL;
    else if ((status = call_do_step(p, w->start + (double)k * w->h, w->h)) > 1)
        function = FN_DO_STEP;
    else if (p->n_reals > 0 && (status = call_get_real(p, current + p->first_column)) > 1)
        function = FN_GET_REAL;
    else if (p->n_booleans > 0 && (status = call_get_boolean(p)) > 1)
        function = FN_GET_BOOLEAN;
    if (w->fmu_ticks) w->fmu_ticks[i * SECONDS_STRIDE] += ticks() - t0;
    if (function) {
        fill_failure(&w->failures[i], k, i, function, status, -1);
        return -1;
    }
    double *out = current + p->first_column;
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
            fill_failure(&w->failures[i], k, i, FN_NOT_FINITE, 0, p->first_column + j);
            return -1;
        }
    }
    return 0;
}

/* Step k's row, every component done with it: the trace, the observer and the records. 0, or -1
 * with work->observer_failure filled. */
static int observe_row(StepWork *w, long k) {
    const double *current = slot_of(w, k);
    const double t_next = w->start + (double)(k + 1) * w->h;
    if (w->trace) {
        if (w->n_trace == w->max_trace) { /* the caller sizes the chunk to its buffers: never here */
            fill_failure(&w->observer_failure, k, -1, FN_RECORDS_FULL, 0, -1);
            return -1;
        }
        memcpy(w->trace + w->n_trace * w->n_columns, current, sizeof(double) * (size_t)w->n_columns);
        ++w->n_trace;
    }
    if (w->observer && w->observer->row(w->observer->state, current, t_next) < 0) {
        fill_failure(&w->observer_failure, k, -1, FN_OBSERVER_STOPPED, 0, -1);
        return -1;
    }
    if ((k + 1) % w->every == 0) {
        if (w->n_records == w->max_records) {
            fill_failure(&w->observer_failure, k, -1, FN_RECORDS_FULL, 0, -1);
            return -1;
        }
        write_record(w->layout, w->records + w->n_records * w->layout->row_bytes, t_next, current);
        ++w->n_records;
    }
    return 0;
}

/* observe_row, its time counted when the FMI calls are timed: the caller's own work a step, which
 * the threads' plan gives the caller's thread less of the components for (schedule.py). */
static int observe_step(void *context, long k) {
    StepWork *w = context;
    if (!w->fmu_ticks) return observe_row(w, k);
    const unsigned long long t0 = ticks();
    const int status = observe_row(w, k);
    w->fmu_ticks[w->n_plans * SECONDS_STRIDE] += ticks() - t0;
    return status;
}

/* The chunk's steps k_begin .. k_end - 1 on one thread, or on the graph's threads (pool.h).
 * Returns the step that failed (*failure filled), or k_end. */
static long run_steps(StepWork *w, long n_plans, long k_end, const Graph *graph, Failure *failure) {
    PoolStop stop;
    if (graph && graph->n_threads > 1 && graph->n_tasks == n_plans &&
        quadfmi_pool_run(graph, step_plan, observe_step, w, w->k_begin, k_end, &stop) == 0) {
        if (stop.step < k_end) *failure = stop.task >= 0 ? w->failures[stop.task] : w->observer_failure;
        return stop.step;
    }
    for (long k = w->k_begin; k < k_end; ++k) {
        for (long i = 0; i < n_plans; ++i)
            if (step_plan(w, k, i)) {
                *failure = w->failures[i];
                return k;
            }
        if (observe_step(w, k)) {
            *failure = w->observer_failure;
            return k;
        }
    }
    return k_end;
}

/* Doubles per slot of a ring: the table's columns, padded to whole cache lines (steploop.py's
 * ring_doubles allocates `slots` of them, 64-byte aligned). */
static size_t slot_doubles(long n_columns) {
    return ((size_t)n_columns + 7) / 8 * 8;
}

/* The ring of the chunk (StepWork.slot): two slots are the caller's table, its latest values (the
 * upper half) those before k_begin; more are the caller's `ring` (slots x slot_doubles), the
 * first a copy of that half. NULL when there is no memory. */
static double **ring_of(double *table, long n_columns, long slots, double *ring) {
    double **slot = malloc(sizeof *slot * (size_t)slots);
    if (!slot) return NULL;
    if (slots == 2) {
        slot[0] = table + n_columns;
        slot[1] = table;
        return slot;
    }
    for (long s = 0; s < slots; ++s) slot[s] = ring + slot_doubles(n_columns) * (size_t)s;
    memcpy(slot[0], table + n_columns, sizeof(double) * (size_t)n_columns);
    return slot;
}

/* Steps k = k_begin .. k_end - 1. Returns 0, or -1 on a failure (described in *failure).
 * Records (every `every`-th step, at most max_records) go to `records`, *records_done counts
 * them; with `trace` non-NULL every step's current values go there too (at most max_trace
 * rows of n_columns), *trace_done counts them; both count the rows written before a failure.
 * finite_at_start[c] is 1 for columns that must stay finite (any NaN always fails).
 * fmu_seconds (n_plans + 1 entries SECONDS_STRIDE apart, or NULL) accumulates the time spent inside each component's
 * FMI calls, and in its last entry the time observing the steps (trace, observer, records). observer (or NULL) is called with every step's row (its buffers sized by the
 * caller for the chunk). graph (or NULL: one thread) with n_threads > 1 steps the components
 * on that many threads, each after what it reads (pool.h), the values in `ring`, graph->slots
 * copies of the table (each slot_doubles long, 64-byte aligned; unused with 2 slots: the table's
 * halves); the results are those of one thread, bitwise. When several components
 * fail, the first in the step order of the first failing step is reported (the one the
 * sequential loop stops at). Afterwards table[n..2n) holds the last step's values (after a
 * failure, the failing step's, partial). */
int quadfmi_run_chunk(const Plan *plans, long n_plans, double *table, long n_columns,
                      const unsigned char *finite_at_start, double start, double step,
                      long k_begin, long k_end, long every, const RecordLayout *layout,
                      unsigned char *records, long max_records, long *records_done,
                      double *trace, long max_trace, long *trace_done,
                      double *fmu_seconds, Failure *failure, const Observer *observer, const Graph *graph,
                      double *ring) {
    *records_done = 0;
    *trace_done = 0;
    const long slots = graph && graph->n_threads > 1 && ring ? graph->slots : 2;
    Failure *failures = calloc((size_t)(n_plans > 0 ? n_plans : 1), sizeof *failures);
    double **slot = failures ? ring_of(table, n_columns, slots, ring) : NULL;
    unsigned long long *fmu_ticks = NULL;
    if (!slot || (fmu_seconds && !(fmu_ticks = aligned_alloc(64, sizeof *fmu_ticks * SECONDS_STRIDE * (size_t)(n_plans + 1))))) {
        free(failures);
        free(slot);
        fill_failure(failure, k_begin, -1, FN_NO_MEMORY, 0, -1);
        return -1;
    }
    if (fmu_ticks) memset(fmu_ticks, 0, sizeof *fmu_ticks * SECONDS_STRIDE * (size_t)(n_plans + 1));
    const double seconds0 = now();
    const unsigned long long ticks0 = ticks();
    StepWork work = {.plans = plans, .slot = slot, .slots = slots, .k_begin = k_begin, .n_columns = n_columns,
                     .finite_at_start = finite_at_start, .start = start, .h = step, .fmu_ticks = fmu_ticks,
                     .n_plans = n_plans, .failures = failures, .every = every, .layout = layout, .records = records,
                     .max_records = max_records, .trace = trace, .max_trace = max_trace, .observer = observer};
    const long last = run_steps(&work, n_plans, k_end, graph, failure);
    *records_done = work.n_records;
    *trace_done = work.n_trace;
    if (fmu_ticks) {
        const unsigned long long elapsed = ticks() - ticks0;
        const double per_tick = elapsed ? (now() - seconds0) / (double)elapsed : 0.0;
        for (long i = 0; i <= n_plans; ++i)
            fmu_seconds[i * SECONDS_STRIDE] += per_tick * (double)fmu_ticks[i * SECONDS_STRIDE];
        free(fmu_ticks);
    }
    const double *latest = slot_of(&work, last < k_end ? last : k_end - 1);
    if (latest != table + n_columns)              /* the latest values in the upper half */
        memcpy(table + n_columns, latest, sizeof(double) * (size_t)n_columns);
    free(failures);
    free(slot);
    return last < k_end ? -1 : 0;
}
