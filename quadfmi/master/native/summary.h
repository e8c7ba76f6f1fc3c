/* A run summary over columns of the signal table, accumulated inside the compiled step loop as
 * one of its observers (observer.h; the Python side is quadfmi/master/accumulator.py's
 * SummaryAccumulator, configured with column indices by the layer above the master).
 *
 * Per row of the signal table at time t (every communication step, the start included):
 *   every pair (i < j) of points (positions: a triple of columns each): its minimum distance and
 *   the first time it was reached; or, with a reach > 0, only the pairs at most `reach` apart at
 *   some row (near.h: a cell grid, O(n) a row);
 *   every flag column (nonzero: on): its switches (on/off and the time), into a buffer that the
 *   caller drains between chunks;
 *   every tracked point against its target (a triple of columns each): the position of the
 *   previous row against the target of this one (the component computing the target holds it
 *   over a step), summed as squares (Neumaier's compensated sum) over the rows whose position
 *   time is at or after settle_time;
 *   the row's closest pair (within reach, with one), kept as the smallest of consecutive rows
 *   in at most closest_capacity buckets of closest_rows rows each: once they are full, each two
 *   neighbours become one (the earlier on a tie) and a bucket spans twice the rows.
 * All arrays are owned by the caller but the pairs within reach (quadfmi_summary_release). */
#ifndef QUADFMI_SUMMARY_H
#define QUADFMI_SUMMARY_H

typedef struct {
    long n_points;
    const long *position;     /* 3 per point: the columns of x, y, z */
    double *xyz;              /* 3 n_points scratch: x[], then y[], then z[] */
    double *pair_min;         /* n_points (n_points - 1) / 2, pairs in itertools.combinations order;
                                 +inf before the first row */
    double *pair_min_sq;      /* the squares the minima are the square roots of (+inf before) */
    double *pair_time;        /* the first time each minimum was reached */
    long n_flags;
    const long *flag_column;
    unsigned char *flag_on;   /* per flag: on after the last row */
    long max_events;
    long n_events;            /* switches since the caller last drained them */
    long *event_flag;
    double *event_time;
    unsigned char *event_on;
    long n_tracked;
    const long *tracked_position;  /* 3 per tracked point */
    const long *target;            /* 3 per tracked point */
    double settle_time;
    double *previous_position;     /* 3 per tracked point: its position in the previous row */
    long have_previous;
    double previous_time;
    double *sum;              /* per tracked point: sum of squares and its compensation */
    double *compensation;
    long *count;
    double *from_time;        /* per tracked point: the first position time summed (NaN before) */
    double last_time;
    double reach;             /* > 0: only the pairs within reach (near.h; pair_min, pair_min_sq,
                                 pair_time unused), allocated at the first row */
    double skin;
    struct NearPairs *near;
    long closest_capacity;    /* buckets of the closest pair by time (an even number; 0: none) */
    long closest_rows;        /* rows a bucket spans (1 at first, doubled at each merge) */
    long closest_count;       /* buckets begun */
    long closest_in_last;     /* rows in the last of them */
    double *closest_distance; /* per bucket: the smallest distance of a row's closest pair (+inf: none within reach) */
    long *closest_key;        /* its pair, i n_points + j (-1: none) */
    double *closest_time;     /* the time of that row (the bucket's first row's when none) */
    int status;               /* the worst row status so far (below) */
} Summary;

/* Account for one row of the table at time t (an observe_row_fn of observer.h, `state` a
 * Summary); returns -1 when the switch buffer is full (the row is then accounted for but for its
 * switches past the buffer's end), -2 when memory for the cell grid or the pairs within reach
 * ran out (the row's pairs then not all accounted for), else 0; the worst is kept in `status`. */
int quadfmi_summary_row(void *state, const double *row, double t);

/* Release the pairs within reach (a later row starts them anew) */
void quadfmi_summary_release(Summary *s);

/* The pairs within reach so far (near.h's quadfmi_near_count, _copy, _listings) */
long quadfmi_summary_near_count(const Summary *s);
void quadfmi_summary_near_pairs(const Summary *s, long *key, double *min_distance, double *time);
long quadfmi_summary_near_listings(const Summary *s);

/* Account for n_rows rows (row r at rows + r n_columns, at times[r]); returns as above. */
int quadfmi_summary_rows(Summary *s, const double *rows, long n_rows, long n_columns,
                         const double *times);

#endif
