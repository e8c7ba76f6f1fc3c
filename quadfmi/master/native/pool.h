/* Threads for the step loop (pool.c): the components of one Gauss-Seidel wave stepped at once.
 *
 * A wave is a run of consecutive components in the step order none of which reads a fresh
 * value (a value of the current step) from another of the same wave: they depend only on the
 * values at t_k and on the waves before, so they may step in any order, on any thread, with
 * results bitwise those of the sequential loop. The caller's thread takes part in every wave.
 */
#ifndef QUADFMI_POOL_H
#define QUADFMI_POOL_H

/* The waves of the step order: wave w is plans start[w] .. start[w + 1] - 1; n_threads the
 * threads in all (the caller's included). */
typedef struct {
    long n_waves;
    const long *start;
    long n_threads;
} Waves;

/* One task: 0, or nonzero when it failed (the task keeps the details). */
typedef int (*quadfmi_task_fn)(void *context, long index);

typedef struct Pool Pool;

/* n_workers threads besides the caller's, waiting for waves; NULL if they cannot be started. */
Pool *quadfmi_pool_start(long n_workers);

/* task(context, i) for every i in [first, last), on the workers and the calling thread; returns
 * when all have run: the lowest i whose task failed, or -1. */
long quadfmi_pool_run(Pool *pool, quadfmi_task_fn task, void *context, long first, long last);

/* Ends and joins the workers, frees the pool. */
void quadfmi_pool_stop(Pool *pool);

#endif
