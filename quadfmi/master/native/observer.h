/* A compiled observer of the step loop (steploop.c): after each step, on the caller's thread,
 * `row` is called with `state`, the signal table's current values (one double per column) and
 * the step's end time t_{k+1}. It returns 0, or < 0 to stop the loop (its buffer is full, or its
 * memory ran out: the caller reads why from the observer's state). The Python side is
 * quadfmi/master/observers.py's CompiledObserver; summary.c's quadfmi_summary_row is one. */
#ifndef QUADFMI_OBSERVER_H
#define QUADFMI_OBSERVER_H

typedef int (*observe_row_fn)(void *state, const double *row, double t);

typedef struct {
    observe_row_fn row;
    void *state;
} Observer;

#endif
