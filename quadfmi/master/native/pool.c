/* Threads for the step loop (pool.h). The workers live for one chunk of steps; between the
 * waves of a step they wait spinning (a wave takes microseconds: a sleep and wake-up would cost
 * more than the wave), yielding the core after a while so that a loaded machine is not kept
 * from the threads that have work. Tasks are taken one at a time from a shared counter, so a
 * thread that finishes early takes the next component. */
#include "pool.h"

#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdlib.h>

struct Pool {
    long n_workers;
    pthread_t *threads;
    atomic_long generation;   /* incremented per wave; the workers wait for it to change */
    atomic_long next;         /* the next task index to take */
    atomic_long finished;     /* workers done with the current wave */
    atomic_long failed;       /* the lowest failing index, or LONG_MAX */
    atomic_int quit;
    quadfmi_task_fn task;     /* the current wave (written before generation moves) */
    void *context;
    long last;
};

#define NO_FAILURE 0x7fffffffffffffffL

static void pause_briefly(long *spins) {
    if (++*spins > 2000) sched_yield();
}

static void take_tasks(Pool *pool) {
    for (;;) {
        const long i = atomic_fetch_add(&pool->next, 1);
        if (i >= pool->last) return;
        if (pool->task(pool->context, i)) {
            long seen = atomic_load(&pool->failed);
            while (i < seen && !atomic_compare_exchange_weak(&pool->failed, &seen, i)) {
            }
        }
    }
}

static void *worker(void *arg) {
    Pool *pool = arg;
    long seen = 0;
    for (;;) {
        long spins = 0;
        while (atomic_load(&pool->generation) == seen && !atomic_load(&pool->quit)) pause_briefly(&spins);
        if (atomic_load(&pool->quit)) return NULL;
        seen = atomic_load(&pool->generation);
        take_tasks(pool);
        atomic_fetch_add(&pool->finished, 1);
    }
}

Pool *quadfmi_pool_start(long n_workers) {
    Pool *pool = calloc(1, sizeof *pool);
    if (!pool) return NULL;
    pool->threads = calloc((size_t)(n_workers > 0 ? n_workers : 1), sizeof *pool->threads);
    if (!pool->threads) {
        free(pool);
        return NULL;
    }
    atomic_init(&pool->generation, 0);
    atomic_init(&pool->next, 0);
    atomic_init(&pool->finished, 0);
    atomic_init(&pool->failed, NO_FAILURE);
    atomic_init(&pool->quit, 0);
    for (; pool->n_workers < n_workers; ++pool->n_workers)
        if (pthread_create(&pool->threads[pool->n_workers], NULL, worker, pool) != 0) break;
    if (pool->n_workers == 0) {
        quadfmi_pool_stop(pool);
        return NULL;
    }
    return pool;
}

long quadfmi_pool_run(Pool *pool, quadfmi_task_fn task, void *context, long first, long last) {
    pool->task = task;
    pool->context = context;
    pool->last = last;
    atomic_store(&pool->failed, NO_FAILURE);
    atomic_store(&pool->finished, 0);
    atomic_store(&pool->next, first);
    atomic_fetch_add(&pool->generation, 1);     /* releases the wave to the workers */
    take_tasks(pool);
    long spins = 0;
    while (atomic_load(&pool->finished) < pool->n_workers) pause_briefly(&spins);
    const long failed = atomic_load(&pool->failed);
    return failed == NO_FAILURE ? -1 : failed;
}

void quadfmi_pool_stop(Pool *pool) {
    if (!pool) return;
    atomic_store(&pool->quit, 1);
    for (long i = 0; i < pool->n_workers; ++i) pthread_join(pool->threads[i], NULL);
    free(pool->threads);
    free(pool);
}
