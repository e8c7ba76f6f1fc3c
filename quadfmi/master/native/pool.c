/* Threads for the step loop (pool.h): the workers live for one chunk of steps; each thread steps
 * its list of tasks step after step, waiting before a task for exactly what it reads and for the
 * ring slot it overwrites to be free (pool.h).
 *
 * Per task, on a cache line of its own: the last step it was done in, the step it failed or was
 * skipped in, the step it failed in. A task done stores its step after its outputs (sequentially
 * consistent atomics), so a reader that sees the step sees the outputs, and a writer that sees
 * its readers' steps writes after their reads. A failure lowers `stop` (the first failing step)
 * before it is published, so a thread that sees a failed task's step sees the stop and steps no
 * further than it. Waits spin a few microseconds, then sleep until another thread makes progress
 * (every store another thread may wait for wakes the sleepers: Linux's futex, elsewhere a sleep of
 * 20 us at a time), so that a waiting thread gives its core to the work that has none (the results
 * writer's thread, other processes); the caller's thread observes the steps every thread is done
 * with while it waits. */
#if defined(__linux__)
#define _DEFAULT_SOURCE   /* syscall() */
#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>
#endif

#include "pool.h"

#include <limits.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <time.h>

typedef struct {
    atomic_long done;         /* the last step this task was done in */
    atomic_long bad;          /* the last step it failed or was skipped in */
    atomic_long failed;       /* the step it failed in */
    char pad[64 - 3 * sizeof(atomic_long)];
} TaskState;

typedef struct {
    atomic_long value;
    char pad[64 - sizeof(atomic_long)];
} Line;

typedef struct {
    atomic_int value;
    char pad[64 - sizeof(atomic_int)];
} IntLine;

typedef struct {
    const Graph *graph;
    TaskState *state;
    Line *finished;           /* per thread: the last step whose list it stepped */
    Line observed;            /* the last step observed */
    Line stop;                /* the first failing step (k_end: none) */
    atomic_int any_bad;       /* some task failed or was skipped */
    Line go;                  /* the workers' start: 0 wait, GO_STEP, or GO_RETURN (at once) */
    IntLine progress;         /* bumped when a store wakes the sleeping threads (their futex word) */
    IntLine sleeping;         /* some thread sleeps, or is about to, until `progress` changes */
    int observer_failed;      /* the caller's: the observer stopped at `stop` */
    quadfmi_task_fn task;
    quadfmi_observe_fn observe;
    void *context;
    long k_begin, k_end;
} Pool;

/* Spins of a wait before the thread sleeps: a few microseconds, about a component's step. */
#define SPINS 1000

/* After a store another thread may wait for (a task done, a list's step finished, a step
 * observed, a failure): the sleeping threads are woken. A sleeper announces itself before it
 * checks what it waits for one last time, and a store is made before `sleeping` is read
 * (sequentially consistent atomics), so either the sleeper sees the store or the store's thread
 * sees the sleeper. */
static void wake_sleepers(Pool *p) {
    if (!atomic_load(&p->sleeping.value) || !atomic_exchange(&p->sleeping.value, 0)) return;
    atomic_fetch_add(&p->progress.value, 1);
#if defined(__linux__)
    syscall(SYS_futex, &p->progress.value, FUTEX_WAKE_PRIVATE, INT_MAX, NULL, NULL, 0);
#endif
}

/* One round of a wait for *x >= value: a spin, or, after SPINS of them, a sleep until a store
 * wakes the thread (at most a millisecond: elsewhere than Linux 20 us). */
static void pause_briefly(Pool *p, long *spins, const atomic_long *x, long value) {
    if (++*spins < SPINS) return;
    *spins = 0;
    const int seen = atomic_load(&p->progress.value);
    atomic_store(&p->sleeping.value, 1);
    if (atomic_load(x) >= value) return;
#if defined(__linux__)
    const struct timespec most = {0, 1000000};
    syscall(SYS_futex, &p->progress.value, FUTEX_WAIT_PRIVATE, seen, &most, NULL, 0);
#else
    (void)seen;
    const struct timespec ts = {0, 20000};
    nanosleep(&ts, NULL);
#endif
}

static void lower(Pool *p, atomic_long *x, long value) {
    long seen = atomic_load(x);
    while (value < seen && !atomic_compare_exchange_weak(x, &seen, value)) {
    }
    wake_sleepers(p);
}

/* On the caller's thread: observe, in order, every step that every thread is done with and that
 * is before the first failure. */
static void observe_ready(Pool *p) {
    for (;;) {
        const long s = atomic_load(&p->observed.value) + 1;
        if (s >= p->k_end || s >= atomic_load(&p->stop.value)) return;
        for (long t = 0; t < p->graph->n_threads; ++t)
            if (atomic_load(&p->finished[t].value) < s) return;
        if (s >= atomic_load(&p->stop.value)) return;   /* a failure in s published meanwhile */
        if (p->observe(p->context, s) != 0) {
            p->observer_failed = 1;
            lower(p, &p->stop.value, s);
            return;
        }
        atomic_store(&p->observed.value, s);
        wake_sleepers(p);
    }
}

/* Thread t, about to step k: spins until *x >= value. 0 when step k is past the first failure
 * meanwhile (the thread stops). */
static int wait_for(Pool *p, long t, const atomic_long *x, long value, long k) {
    long spins = 0;
    while (atomic_load(x) < value) {
        if (k > atomic_load(&p->stop.value)) return 0;
        if (t == 0) observe_ready(p);
        pause_briefly(p, &spins, x, value);
    }
    return 1;
}

/* Whether task i must be skipped in step k: a producer of it failed or was skipped in k. */
static int skipped(Pool *p, long i, long k) {
    if (!atomic_load(&p->any_bad)) return 0;
    const Graph *g = p->graph;
    for (long n = g->producer_start[i]; n < g->producer_start[i + 1]; ++n)
        if (atomic_load(&p->state[g->producers[n]].bad) == k) return 1;
    return 0;
}

/* Task i of thread t at step k, after its waits (pool.h). 0 when the thread must stop. */
static int run_task(Pool *p, long t, long i, long k) {
    const Graph *g = p->graph;
    for (long n = g->reader_start[i]; n < g->reader_start[i + 1]; ++n)
        if (!wait_for(p, t, &p->state[g->readers[n]].done, k - g->slots + 1, k)) return 0;
    for (long n = g->producer_start[i]; n < g->producer_start[i + 1]; ++n) {
        const long j = g->producers[n];
        if (g->thread_of[j] != t && !wait_for(p, t, &p->state[j].done, k, k)) return 0;
    }
    for (long n = g->previous_start[i]; n < g->previous_start[i + 1]; ++n)
        if (!wait_for(p, t, &p->state[g->previous[n]].done, k - 1, k)) return 0;
    if (k > atomic_load(&p->stop.value)) return 0;
    int bad = skipped(p, i, k);
    if (!bad && p->task(p->context, k, i) != 0) {
        bad = 1;
        lower(p, &p->stop.value, k);
        atomic_store(&p->state[i].failed, k);
    }
    if (bad) {
        atomic_store(&p->state[i].bad, k);
        atomic_store(&p->any_bad, 1);
    }
    atomic_store(&p->state[i].done, k);
    wake_sleepers(p);
    return 1;
}

static void stall(const Graph *g, long t) {
    if (g->stall_seconds <= 0.0 || t != g->stall_thread) return;
    const long ns = (long)(g->stall_seconds * 1e9);
    struct timespec ts = {ns / 1000000000L, ns % 1000000000L};
    nanosleep(&ts, NULL);
}

/* Thread t's list, step after step, until k_end or the first failing step. */
static void run_thread(Pool *p, long t) {
    const Graph *g = p->graph;
    for (long k = p->k_begin; k < p->k_end; ++k) {
        if (k > atomic_load(&p->stop.value)) return;
        stall(g, t);
        if (!wait_for(p, t, &p->observed.value, k - g->slots, k)) return;
        for (long n = g->thread_start[t]; n < g->thread_start[t + 1]; ++n)
            if (!run_task(p, t, g->tasks[n], k)) return;
        atomic_store(&p->finished[t].value, k);
        wake_sleepers(p);
        if (t == 0) observe_ready(p);
    }
}

typedef struct {
    Pool *pool;
    long t;
} WorkerArg;

enum { GO_STEP = 1, GO_RETURN = 2 };

static void *worker(void *arg) {
    const WorkerArg *a = arg;
    long spins = 0;
    while (atomic_load(&a->pool->go.value) < GO_STEP) pause_briefly(a->pool, &spins, &a->pool->go.value, GO_STEP);
    if (atomic_load(&a->pool->go.value) == GO_STEP) run_thread(a->pool, a->t);
    return NULL;
}

/* The first failure's task: the lowest failing in the stop step (-1: the observer's). */
static long failed_task(const Pool *p, long step) {
    if (p->observer_failed) return -1;
    for (long i = 0; i < p->graph->n_tasks; ++i)
        if (atomic_load(&p->state[i].failed) == step) return i;
    return -1;
}

int quadfmi_pool_run(const Graph *graph, quadfmi_task_fn task, quadfmi_observe_fn observe, void *context,
                     long k_begin, long k_end, PoolStop *result) {
    const long n_threads = graph->n_threads;
    Pool p = {.graph = graph, .task = task, .observe = observe, .context = context, .k_begin = k_begin,
              .k_end = k_end};
    p.state = aligned_alloc(64, sizeof(TaskState) * (size_t)(graph->n_tasks > 0 ? graph->n_tasks : 1));
    p.finished = aligned_alloc(64, sizeof(Line) * (size_t)n_threads);
    pthread_t *threads = calloc((size_t)n_threads, sizeof *threads);
    WorkerArg *args = calloc((size_t)n_threads, sizeof *args);
    long started = 0;
    int rc = -1;
    if (!p.state || !p.finished || !threads || !args || n_threads < 2 || graph->slots < 2) goto done;
    for (long i = 0; i < graph->n_tasks; ++i) {
        atomic_init(&p.state[i].done, k_begin - 1);
        atomic_init(&p.state[i].bad, LONG_MIN);
        atomic_init(&p.state[i].failed, LONG_MIN);
    }
    for (long t = 0; t < n_threads; ++t) atomic_init(&p.finished[t].value, k_begin - 1);
    atomic_init(&p.observed.value, k_begin - 1);
    atomic_init(&p.stop.value, k_end);
    atomic_init(&p.any_bad, 0);
    atomic_init(&p.go.value, 0);
    atomic_init(&p.progress.value, 0);
    atomic_init(&p.sleeping.value, 0);
    for (; started < n_threads - 1; ++started) {
        args[started] = (WorkerArg){&p, started + 1};
        if (pthread_create(&threads[started], NULL, worker, &args[started]) != 0) break;
    }
    atomic_store(&p.go.value, started < n_threads - 1 ? GO_RETURN : GO_STEP);  /* every list needs its thread */
    wake_sleepers(&p);
    if (started < n_threads - 1) goto done;
    run_thread(&p, 0);
    for (long spins = 0;;) {                 /* every step before the first failure observed */
        const long last = atomic_load(&p.stop.value) < k_end ? atomic_load(&p.stop.value) : k_end;
        if (atomic_load(&p.observed.value) >= last - 1 || p.observer_failed) break;
        observe_ready(&p);
        const long next = atomic_load(&p.observed.value) + 1;  /* observed once every list finished it */
        long t = 1;
        while (t < n_threads && atomic_load(&p.finished[t].value) >= next) ++t;
        if (t < n_threads) pause_briefly(&p, &spins, &p.finished[t].value, next);
    }
    rc = 0;
done:
    for (long i = 0; i < started; ++i) pthread_join(threads[i], NULL);
    if (rc == 0) {
        result->step = atomic_load(&p.stop.value);
        result->task = result->step < k_end ? failed_task(&p, result->step) : -1;
    }
    free(p.state);
    free(p.finished);
    free(threads);
    free(args);
    return rc;
}
