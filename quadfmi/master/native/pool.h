/* Threads for the step loop (pool.c): a chunk of steps on several threads, each thread stepping
 * its list of components (a static schedule) step after step, each component after exactly what
 * it reads, with no barrier between steps: a thread runs ahead of the others as far as what it
 * reads and where the values are kept allow (conservative lookahead).
 *
 * The values live in a ring of `slots` copies of the signal table (steploop.c): step k writes
 * slot(k) and reads the values at t_k from slot(k - 1). Component i at step k, on thread t:
 *   - reads this step's outputs of its `producers` (the fresh reads, quadfmi/master/schedule.py's
 *     dependencies()): it waits until those on other threads are done with step k;
 *   - reads the outputs at t_k of its `previous` (the components of other threads it reads as of
 *     t_k): it waits until they are done with step k - 1;
 *   - overwrites slot(k), which held step k - slots: it waits until its `readers` (the components
 *     of other threads reading it, fresh or as of t_k) are done with step k - slots + 1, and
 *     until the caller has observed step k - slots (records, trace, summary: their row).
 * So every value read is the one the sequential loop reads (bitwise the same results on any
 * number of threads), and a thread leads the slowest of its readers by at most slots - 2 steps.
 * Where two threads read each other's components, they stay within a step of each other; where
 * the reads go one way (a formation whose quads hear only quads of lower index, over a radio),
 * the upstream thread runs up to slots - 2 steps ahead and the downstream one never waits while
 * it trails.
 *
 * Each thread steps its list in order; a producer on the same list comes first. The threads cannot
 * wait for each other in a circle: every wait is for an earlier step or, within a step, for a
 * component planned to finish earlier (schedule.py's check_schedule). The caller's thread steps
 * list 0 and observes the steps in order as soon as every thread is done with them (also while it
 * waits).
 */
#ifndef QUADFMI_POOL_H
#define QUADFMI_POOL_H

/* Tasks 0 .. n_tasks - 1 (the plans in step order). Per task i, as ranges [start[i], start[i+1])
 * of a flat array: producers (fresh reads, on any thread), previous (reads as of t_k of tasks on
 * other threads), readers (tasks on other threads reading task i either way). thread_of[i] is its
 * thread; thread t runs tasks[thread_start[t] .. thread_start[t + 1] - 1] in that order (n_threads
 * lists, the caller's first). slots >= 2: the ring's copies of the table. stall_thread and
 * stall_seconds (0: none) slow one thread down by a sleep before each of its steps: for the tests,
 * which make a thread lead or trail as far as the waits let it. */
typedef struct {
    long n_tasks;
    const long *producer_start;
    const long *producers;
    const long *previous_start;
    const long *previous;
    const long *reader_start;
    const long *readers;
    const long *thread_of;
    long n_threads;
    const long *thread_start;
    const long *tasks;
    long slots;
    long stall_thread;
    double stall_seconds;
} Graph;

/* One task at step k: 0, or nonzero when it failed (the task keeps the details). */
typedef int (*quadfmi_task_fn)(void *context, long k, long index);

/* Step k observed (the caller's records, trace and summary of its row): 0, or nonzero to stop. */
typedef int (*quadfmi_observe_fn)(void *context, long k);

/* Where a chunk stopped: the step of the first failure (a task's or the observer's) and the task
 * (-1 for the observer), or step = k_end when none failed. */
typedef struct {
    long step;
    long task;
} PoolStop;

/* Steps k_begin .. k_end - 1 of every task on graph->n_threads threads (n_threads - 1 workers
 * started for the chunk, the caller's thread the first), observing each step in order. When tasks
 * fail, the first step with a failure is the last one stepped (every thread stops after it); in it
 * a task whose producer failed (or was skipped) is skipped, the others still run, so the lowest
 * failing task is the one the sequential order meets first. Returns 0, or -1 when the workers
 * cannot be started (nothing was stepped). */
int quadfmi_pool_run(const Graph *graph, quadfmi_task_fn task, quadfmi_observe_fn observe, void *context,
                     long k_begin, long k_end, PoolStop *stop);

#endif
