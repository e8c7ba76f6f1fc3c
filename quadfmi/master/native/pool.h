/* Threads for the step loop (pool.c): the components of one Gauss-Seidel wave stepped at once.
 *
 * A wave is a run of plans none of which reads a fresh value (a value of the current step) from
 * another of the same wave: they depend only on the values at t_k and on the waves before, so
 * they may step in any order, on any thread, with results bitwise those of the sequential loop
 * (quadfmi/master/steploop.py's waves() orders them). The caller's thread takes part in every
 * wave.
 */
#ifndef QUADFMI_POOL_H
#define QUADFMI_POOL_H

/* The waves: wave w is plans start[w] .. start[w + 1] - 1; n_threads the threads in all (the
 * caller's included); a wave of fewer than min_width plans runs on the caller's thread alone. */
typedef struct {
    long n_waves;
    const long *start;
    long n_threads;
    long min_width;
} Waves;

/* One task: 0, or nonzero when it failed (the task keeps the details). */
typedef int (*quadfmi_task_fn)(void *context, long index);

typedef struct Pool Pool;

/* The most plans a pool steps (the wave word's 20-bit fields). */
#define QUADFMI_POOL_MAX_TASKS ((1L << 20) - 1)

/* n_workers threads besides the caller's, running task(context, i) for the waves given to
 * quadfmi_pool_run; NULL if they cannot be started. */
Pool *quadfmi_pool_start(long n_workers, quadfmi_task_fn task, void *context);

/* task(context, i) for every i in [first, last) (last < QUADFMI_POOL_MAX_TASKS), on the workers
 * and the calling thread; returns when all have run: the lowest i whose task failed, or -1. */
long quadfmi_pool_run(Pool *pool, long first, long last);

/* Ends and joins the workers, frees the pool. */
void quadfmi_pool_stop(Pool *pool);

#endif
