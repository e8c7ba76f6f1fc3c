/* The run summary inside the compiled step loop: see summary.h.
 *
 * Distances are computed as NumPy's norm computes them, sqrt((dx^2 + dy^2) + dz^2) without
 * fused multiply-adds (-ffp-contract=off), so the minima are bitwise those NumPy finds over a
 * result recorded at every step. Without a reach all pairs are visited (n (n - 1) / 2 per step,
 * compared by their squares first: a square root only when a pair may have come closer than
 * ever); with one, the pairs within reach (near.c: a
 * cell grid), each with the same arithmetic, so a pair's minimum is bitwise the same whenever it
 * is at most the reach. */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "near.h"
#include "summary.h"

/* Every pair's minimum; the row's closest pair into *closest and *key (the first on a tie) */
static void pair_minima(Summary *s, const double *x, const double *y, const double *z, double t,
                        double *closest, long *key) {
    const long n = s->n_points;
    long p = 0;
    double closest_sq = INFINITY;
    *key = -1;
    for (long i = 0; i < n; ++i) {
        for (long j = i + 1; j < n; ++j, ++p) {
            const double dx = x[i] - x[j], dy = y[i] - y[j], dz = z[i] - z[j];
            const double sq = dx * dx + dy * dy + dz * dz;
            if (sq < closest_sq) closest_sq = sq, *key = i * n + j;
            if (sq < s->pair_min_sq[p]) {  /* else sqrt(sq) >= pair_min: sqrt is monotonic */
                const double d = sqrt(sq);
                if (d < s->pair_min[p]) {
                    s->pair_min[p] = d;
                    s->pair_min_sq[p] = sq;
                    s->pair_time[p] = t;
                }
            }
        }
    }
    *closest = sqrt(closest_sq);   /* the same square root as the pair's own minimum */
}

/* The row's closest pair into the buckets by time (summary.h) */
static void closest_by_time(Summary *s, double closest, long key, double t) {
    if (s->closest_capacity <= 0) return;
    if (s->closest_count == 0 || s->closest_in_last == s->closest_rows) {
        if (s->closest_count == s->closest_capacity) {     /* full: each two neighbours one */
            for (long b = 0; b < s->closest_count / 2; ++b) {
                const long first = 2 * b, later = 2 * b + 1,
                           keep = s->closest_distance[later] < s->closest_distance[first] ? later : first;
                s->closest_distance[b] = s->closest_distance[keep];
                s->closest_key[b] = s->closest_key[keep];
                s->closest_time[b] = s->closest_time[keep];
            }
            s->closest_count /= 2;
            s->closest_rows *= 2;
        }
        const long b = s->closest_count++;
        s->closest_distance[b] = INFINITY, s->closest_key[b] = -1, s->closest_time[b] = t;
        s->closest_in_last = 0;
    }
    const long b = s->closest_count - 1;
    ++s->closest_in_last;
    if (closest < s->closest_distance[b])
        s->closest_distance[b] = closest, s->closest_key[b] = key, s->closest_time[b] = t;
}

static int switches(Summary *s, const double *row, double t) {
    int status = 0;
    for (long q = 0; q < s->n_flags; ++q) {
        const unsigned char on = row[s->flag_column[q]] != 0.0;
        if (on == s->flag_on[q]) continue;
        s->flag_on[q] = on;
        if (s->n_events == s->max_events) {
            status = -1;
            continue;
        }
        s->event_flag[s->n_events] = q;
        s->event_time[s->n_events] = t;
        s->event_on[s->n_events] = on;
        ++s->n_events;
    }
    return status;
}

/* Neumaier's compensated sum: the error of each addition kept apart, added back at the end */
static void add_compensated(double *sum, double *compensation, double value) {
    const double total = *sum + value;
    if (fabs(*sum) >= fabs(value))
        *compensation += (*sum - total) + value;
    else
        *compensation += (value - total) + *sum;
    *sum = total;
}

static void tracking_error(Summary *s, const double *row, double t) {
    if (s->have_previous && s->previous_time >= s->settle_time) {
        for (long f = 0; f < s->n_tracked; ++f) {
            double square = 0.0;
            for (int a = 0; a < 3; ++a) {
                const double e = s->previous_position[3 * f + a] - row[s->target[3 * f + a]];
                square += e * e;
            }
            add_compensated(&s->sum[f], &s->compensation[f], square);
            if (s->count[f]++ == 0) s->from_time[f] = s->previous_time;
        }
    }
    for (long f = 0; f < s->n_tracked; ++f)
        for (int a = 0; a < 3; ++a) s->previous_position[3 * f + a] = row[s->tracked_position[3 * f + a]];
    s->have_previous = 1;
    s->previous_time = t;
}

int quadfmi_summary_row(void *state, const double *row, double t) {
    Summary *s = state;
    const long n = s->n_points;
    double *x = s->xyz, *y = s->xyz + n, *z = s->xyz + 2 * n;
    for (long i = 0; i < n; ++i) {
        x[i] = row[s->position[3 * i]];
        y[i] = row[s->position[3 * i + 1]];
        z[i] = row[s->position[3 * i + 2]];
    }
    int status = 0;
    double closest = INFINITY;
    long key = -1;
    if (s->reach > 0.0) {
        if (!s->near && !(s->near = quadfmi_near_new(n, s->reach, s->skin))) status = -2;
        else status = quadfmi_near_row(s->near, x, y, z, t, &closest, &key);
    } else {
        pair_minima(s, x, y, z, t, &closest, &key);
    }
    closest_by_time(s, closest, key, t);
    if (switches(s, row, t) < 0 && status == 0) status = -1;
    tracking_error(s, row, t);
    s->last_time = t;
    if (status < s->status) s->status = status;
    return status;
}

int quadfmi_summary_rows(Summary *s, const double *rows, long n_rows, long n_columns,
                         const double *times) {
    int status = 0;
    for (long r = 0; r < n_rows; ++r) {
        const int row_status = quadfmi_summary_row(s, rows + r * n_columns, times[r]);
        if (row_status < status) status = row_status;
    }
    return status;
}

void quadfmi_summary_release(Summary *s) {
    quadfmi_near_free(s->near);
    s->near = NULL;
}

long quadfmi_summary_near_count(const Summary *s) { return quadfmi_near_count(s->near); }

long quadfmi_summary_near_listings(const Summary *s) { return quadfmi_near_listings(s->near); }

void quadfmi_summary_near_pairs(const Summary *s, long *key, double *min_distance, double *time) {
    quadfmi_near_copy(s->near, key, min_distance, time);
}
