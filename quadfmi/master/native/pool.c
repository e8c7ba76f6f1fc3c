/* Threads for the step loop (pool.h). The workers live for one chunk of steps. A wave is one
 * atomic word: its number, its end and the next task to take; every thread, the caller's
 * included, takes tasks from it one at a time (compare-and-swap), so a thread that finishes
 * early takes the next component, and the caller never waits for a worker that is not running
 * (on a shared machine a waiting worker may have given its core away): it takes the tasks
 * itself and waits only for the tasks taken to be done. Between waves the workers wait
 * spinning, yielding the core after a while. */
#include "pool.h"

#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>

/* wave word: number (24 bits) | end (20 bits) | next task (20 bits) */
#define TASK_BITS 20
#define TASK_MASK ((1ULL << TASK_BITS) - 1)
#define END(w) (((w) >> TASK_BITS) & TASK_MASK)
#define NEXT(w) ((w) & TASK_MASK)

struct Pool {
    long n_workers;
    pthread_t *threads;
    _Atomic uint64_t wave;
    atomic_long done;         /* tasks of the current wave done */
    atomic_long failed;       /* the lowest failing index of the current wave, or NO_FAILURE */
    atomic_int quit;
    quadfmi_task_fn task;     /* the chunk's task and context (the same for all its waves) */
    void *context;
};

#define NO_FAILURE 0x7fffffffffffffffL

static void pause_briefly(long *spins) {
    if (++*spins > 2000) sched_yield();
}

/* Take and run tasks of the current wave until none is left; returns whether any was taken. */
static int take_tasks(Pool *pool) {
    int took = 0;
    uint64_t w = atomic_load(&pool->wave);
    while (NEXT(w) < END(w)) {
        if (!atomic_compare_exchange_weak(&pool->wave, &w, w + 1)) continue;   /* w reloaded */
        const long i = (long)NEXT(w);
        if (pool->task(pool->context, i)) {
            long seen = atomic_load(&pool->failed);
            while (i < seen && !atomic_compare_exchange_weak(&pool->failed, &seen, i)) {
            }
        }
        atomic_fetch_add(&pool->done, 1);
        took = 1;
        w = atomic_load(&pool->wave);
    }
    return took;
}

static void *worker(void *arg) {
    Pool *pool = arg;
    long spins = 0;
    while (!atomic_load(&pool->quit)) {
        if (take_tasks(pool))
            spins = 0;
        else
            pause_briefly(&spins);
    }
    return NULL;
}

Pool *quadfmi_pool_start(long n_workers, quadfmi_task_fn task, void *context) {
    Pool *pool = calloc(1, sizeof *pool);
    if (!pool) return NULL;
    pool->threads = calloc((size_t)(n_workers > 0 ? n_workers : 1), sizeof *pool->threads);
    if (!pool->threads) {
        free(pool);
        return NULL;
    }
    pool->task = task;
    pool->context = context;
    atomic_init(&pool->wave, 0);
    atomic_init(&pool->done, 0);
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

long quadfmi_pool_run(Pool *pool, long first, long last) {
    atomic_store(&pool->failed, NO_FAILURE);
    atomic_store(&pool->done, 0);
    const uint64_t number = (atomic_load(&pool->wave) >> (2 * TASK_BITS)) + 1;
    atomic_store(&pool->wave, (number << (2 * TASK_BITS)) | ((uint64_t)last << TASK_BITS) | (uint64_t)first);
    take_tasks(pool);
    long spins = 0;
    while (atomic_load(&pool->done) < last - first) pause_briefly(&spins);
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
