/* The run summary inside the compiled step loop: see summary.h.
 *
 * Distances are computed as NumPy's norm computes them, sqrt((dx^2 + dy^2) + dz^2) without
 * fused multiply-adds (-ffp-contract=off), so the minima are bitwise those of
 * quadfmi.master.summary.summarize over a result recorded at every step. Without a reach all
 * pairs are visited (n (n - 1) / 2 per step, compared by their squares first: a square root only
 * when a pair may have come closer than ever); with one, the pairs a cell grid finds within
 * reach, each with the same arithmetic, so a pair's minimum is bitwise the same whenever it is at
 * most the reach (cells are exact for positions within 10^9 reach of the origin). */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "summary.h"

static void pair_minima(Summary *s, const double *x, const double *y, const double *z, double t) {
    const long n = s->n_quads;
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

/* The cell grid (reach > 0). A cell is CELL_SCALE reach on a side: two quads at most `reach`
 * apart, as computed, are in the same or adjacent cells whatever the rounding of x / cell. */
#define CELL_SCALE (1.0 + 0x1p-20)
/* Cell indices are clamped to +-2^40 (positions beyond 10^12 reach share the border cells) */
#define CELL_LIMIT 1099511627776.0

static long cell_index(double coordinate, double cell) {
    const double c = floor(coordinate / cell);
    if (c >= -CELL_LIMIT && c <= CELL_LIMIT) return (long)c;
    return c > 0.0 ? (long)CELL_LIMIT : -(long)CELL_LIMIT;  /* and NaN: a position never near */
}

static unsigned long cell_hash(long cx, long cy, long cz, long n_buckets) {
    const unsigned long h = (unsigned long)cx * 73856093UL ^ (unsigned long)cy * 19349663UL
                            ^ (unsigned long)cz * 83492791UL;
    return (h ^ (h >> 29)) & (unsigned long)(n_buckets - 1);
}

static unsigned long key_hash(long key, long n_slots) {
    unsigned long h = (unsigned long)key * 0x9E3779B97F4A7C15UL;
    return (h ^ (h >> 31)) & (unsigned long)(n_slots - 1);
}

/* Room for one more pair within reach: the entries' arrays and the hash of their keys grown by
 * doubling. Returns 0, or -2 when out of memory. */
static int grow_near(Summary *s) {
    if (s->n_near < s->near_capacity && 2 * (s->n_near + 1) <= s->n_slots) return 0;
    const long capacity = s->near_capacity ? 2 * s->near_capacity : 1024;
    long *key = realloc(s->near_key, sizeof *key * (size_t)capacity);
    if (key) s->near_key = key;
    double *values[3] = {s->near_min, s->near_min_sq, s->near_time};
    for (int v = 0; v < 3 && key; ++v) {
        double *grown = realloc(values[v], sizeof *grown * (size_t)capacity);
        if (!grown) key = NULL;
        else values[v] = grown;
    }
    s->near_min = values[0], s->near_min_sq = values[1], s->near_time = values[2];
    long *slot = key ? calloc((size_t)(2 * capacity), sizeof *slot) : NULL;
    if (!slot) return -2;
    s->near_capacity = capacity;
    free(s->near_slot);
    s->near_slot = slot;
    s->n_slots = 2 * capacity;
    for (long e = 0; e < s->n_near; ++e) {
        unsigned long h = key_hash(s->near_key[e], s->n_slots);
        while (slot[h]) h = (h + 1) & (unsigned long)(s->n_slots - 1);
        slot[h] = e + 1;
    }
    return 0;
}

/* The pair `key` at distance d (its square sq) at time t, as pair_minima does for every pair */
static int near_pair(Summary *s, long key, double sq, double d, double t) {
    if (grow_near(s) < 0) return -2;
    unsigned long h = key_hash(key, s->n_slots);
    while (s->near_slot[h] && s->near_key[s->near_slot[h] - 1] != key)
        h = (h + 1) & (unsigned long)(s->n_slots - 1);
    if (!s->near_slot[h]) {
        const long e = s->n_near++;
        s->near_slot[h] = e + 1;
        s->near_key[e] = key, s->near_min[e] = d, s->near_min_sq[e] = sq, s->near_time[e] = t;
        return 0;
    }
    const long e = s->near_slot[h] - 1;
    if (sq < s->near_min_sq[e] && d < s->near_min[e])
        s->near_min[e] = d, s->near_min_sq[e] = sq, s->near_time[e] = t;
    return 0;
}

/* The quads into their cells' buckets (a counting sort by bucket). Returns 0, or -2. */
static int fill_grid(Summary *s, const double *x, const double *y, const double *z) {
    const long n = s->n_quads;
    if (!s->cell) {
        s->n_buckets = 1;
        while (s->n_buckets < n) s->n_buckets *= 2;
        s->cell = malloc(sizeof *s->cell * (size_t)(3 * n));
        s->bucket_start = malloc(sizeof *s->bucket_start * (size_t)(s->n_buckets + 1));
        s->bucket_quads = malloc(sizeof *s->bucket_quads * (size_t)n);
        if (!s->cell || !s->bucket_start || !s->bucket_quads) return -2;
    }
    const double cell = s->reach * CELL_SCALE;
    long *start = s->bucket_start;
    memset(start, 0, sizeof *start * (size_t)(s->n_buckets + 1));
    for (long i = 0; i < n; ++i) {
        long *c = s->cell + 3 * i;
        c[0] = cell_index(x[i], cell), c[1] = cell_index(y[i], cell), c[2] = cell_index(z[i], cell);
        ++start[cell_hash(c[0], c[1], c[2], s->n_buckets) + 1];
    }
    for (long b = 0; b < s->n_buckets; ++b) start[b + 1] += start[b];
    for (long i = 0; i < n; ++i) {   /* start[b] runs up to the end of bucket b, then back below */
        const long *c = s->cell + 3 * i;
        s->bucket_quads[start[cell_hash(c[0], c[1], c[2], s->n_buckets)]++] = i;
    }
    for (long b = s->n_buckets; b > 0; --b) start[b] = start[b - 1];
    start[0] = 0;
    return 0;
}

/* Every pair at most `reach` apart in this row, from each quad's own and adjacent cells */
static int near_minima(Summary *s, const double *x, const double *y, const double *z, double t) {
    if (fill_grid(s, x, y, z) < 0) return -2;
    const double bound = s->reach * s->reach * CELL_SCALE;   /* sq above it: sqrt(sq) > reach */
    for (long i = 0; i < s->n_quads; ++i) {
        const long *c = s->cell + 3 * i;
        for (int o = 0; o < 27; ++o) {
            const long cx = c[0] + o % 3 - 1, cy = c[1] + o / 3 % 3 - 1, cz = c[2] + o / 9 - 1;
            const unsigned long b = cell_hash(cx, cy, cz, s->n_buckets);
            for (long k = s->bucket_start[b]; k < s->bucket_start[b + 1]; ++k) {
                const long j = s->bucket_quads[k];
                const long *cj = s->cell + 3 * j;
                if (j <= i || cj[0] != cx || cj[1] != cy || cj[2] != cz) continue;
                const double dx = x[i] - x[j], dy = y[i] - y[j], dz = z[i] - z[j];
                const double sq = dx * dx + dy * dy + dz * dz;
                if (sq > bound) continue;
                const double d = sqrt(sq);
                if (d <= s->reach && near_pair(s, i * s->n_quads + j, sq, d, t) < 0) return -2;
            }
        }
    }
    return 0;
}

void quadfmi_summary_release(Summary *s) {
    free(s->near_key), free(s->near_min), free(s->near_min_sq), free(s->near_time);
    free(s->near_slot), free(s->cell), free(s->bucket_start), free(s->bucket_quads);
    s->near_key = s->near_slot = s->cell = s->bucket_start = s->bucket_quads = NULL;
    s->near_min = s->near_min_sq = s->near_time = NULL;
    s->n_near = s->near_capacity = s->n_slots = s->n_buckets = 0;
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
    const long n = s->n_quads;
    double *x = s->xyz, *y = s->xyz + n, *z = s->xyz + 2 * n;
    for (long i = 0; i < n; ++i) {
        x[i] = row[s->position[3 * i]];
        y[i] = row[s->position[3 * i + 1]];
        z[i] = row[s->position[3 * i + 2]];
    }
    int status = 0;
    if (s->reach > 0.0)
        status = near_minima(s, x, y, z, t);
    else
        pair_minima(s, x, y, z, t);
    if (switches(s, row, t) < 0 && status == 0) status = -1;
    formation_error(s, row, t);
    s->last_time = t;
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
