/* The run summary inside the compiled step loop: see summary.h.
 *
 * Distances are computed as NumPy's norm computes them, sqrt((dx^2 + dy^2) + dz^2) without
 * fused multiply-adds (-ffp-contract=off), so the minima are bitwise those of
 * quadfmi.master.summary.summarize over a result recorded at every step. All pairs are visited
 * (n (n - 1) / 2 per step, compared by their squares first: a square root only when a pair
 * may have come closer than ever). */
#include <math.h>
#include <stddef.h>

#include "summary.h"

static void pair_minima(Summary *s, const double *row, double t) {
    const long n = s->n_quads;
    double *x = s->xyz, *y = s->xyz + n, *z = s->xyz + 2 * n;
    for (long i = 0; i < n; ++i) {
        x[i] = row[s->position[3 * i]];
        y[i] = row[s->position[3 * i + 1]];
        z[i] = row[s->position[3 * i + 2]];
    }
    long p = 0;
    for (long i = 0; i < n; ++i) {
        for (long j = i + 1; j < n; ++j, ++p) {
            const double dx = x[i] - x[j], dy = y[i] - y[j], dz = z[i] - z[j];
            const double sq = dx * dx + dy * dy + dz * dz;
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
}

static int switches(Summary *s, const double *row, double t) {
    int status = 0;
    for (long q = 0; q < s->n_active; ++q) {
        const unsigned char on = row[s->active_column[q]] != 0.0;
        if (on == s->active_on[q]) continue;
        s->active_on[q] = on;
        if (s->n_events == s->max_events) {
            status = -1;
            continue;
        }
        s->event_supervisor[s->n_events] = q;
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

static void formation_error(Summary *s, const double *row, double t) {
    if (s->have_previous && s->previous_time >= s->settle_time) {
        for (long f = 0; f < s->n_followers; ++f) {
            double square = 0.0;
            for (int a = 0; a < 3; ++a) {
                const double e = s->previous_state[3 * f + a] - row[s->reference[3 * f + a]];
                square += e * e;
            }
            add_compensated(&s->sum[f], &s->compensation[f], square);
            if (s->count[f]++ == 0) s->from_time[f] = s->previous_time;
        }
    }
    for (long f = 0; f < s->n_followers; ++f)
        for (int a = 0; a < 3; ++a) s->previous_state[3 * f + a] = row[s->follower_position[3 * f + a]];
    s->have_previous = 1;
    s->previous_time = t;
}

int quadfmi_summary_row(Summary *s, const double *row, double t) {
    pair_minima(s, row, t);
    const int status = switches(s, row, t);
    formation_error(s, row, t);
    s->last_time = t;
    return status;
}

int quadfmi_summary_rows(Summary *s, const double *rows, long n_rows, long n_columns,
                         const double *times) {
    int status = 0;
    for (long r = 0; r < n_rows; ++r)
        if (quadfmi_summary_row(s, rows + r * n_columns, times[r]) < 0) status = -1;
    return status;
}
