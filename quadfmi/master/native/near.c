/* The pairs of points within reach: see near.h. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "near.h"

/* A margin over rounding: a cell is CELL_SCALE (reach + skin) on a side and a candidate at most
 * (reach + skin) CELL_SCALE apart as computed, so two points at most reach + skin apart are
 * candidates, and two candidates in the same or adjacent cells, whatever the rounding. */
#define CELL_SCALE (1.0 + 0x1p-20)
/* Cell indices are clamped to +-2^40 (positions beyond share the border cells; NaN: cell 0) */
#define CELL_LIMIT 1099511627776.0

struct NearPairs {
    long n;
    double reach, skin;
    long n_entries, entry_capacity;   /* the pairs within reach so far */
    long *key;                        /* i n + j */
    double *min, *min_sq, *time;
    long *slot, n_slots;              /* open-addressing hash of the keys: entry + 1, 0 empty */
    long n_candidates, candidate_capacity;
    long *candidate;                  /* 2 per candidate: i < j */
    long *candidate_entry;            /* its entry, or -1 while it has not been within reach */
    double *listed_at;                /* 3 n: the positions when the candidates were listed */
    long listings;
    long *cell, *bucket_start, *bucket_points, n_buckets;
};

NearPairs *quadfmi_near_new(long n_points, double reach, double skin) {
    NearPairs *p = calloc(1, sizeof *p);
    if (!p) return NULL;
    p->n = n_points, p->reach = reach, p->skin = skin;
    p->n_buckets = 1;
    while (p->n_buckets < n_points) p->n_buckets *= 2;
    p->cell = malloc(sizeof *p->cell * (size_t)(3 * n_points + 1));
    p->bucket_start = malloc(sizeof *p->bucket_start * (size_t)(p->n_buckets + 1));
    p->bucket_points = malloc(sizeof *p->bucket_points * (size_t)(n_points + 1));
    p->listed_at = malloc(sizeof *p->listed_at * (size_t)(3 * n_points + 1));
    if (!p->cell || !p->bucket_start || !p->bucket_points || !p->listed_at) {
        quadfmi_near_free(p);
        return NULL;
    }
    return p;
}

void quadfmi_near_free(NearPairs *p) {
    if (!p) return;
    free(p->key), free(p->min), free(p->min_sq), free(p->time), free(p->slot);
    free(p->candidate), free(p->candidate_entry), free(p->listed_at);
    free(p->cell), free(p->bucket_start), free(p->bucket_points);
    free(p);
}

static unsigned long key_hash(long key, long n_slots) {
    const unsigned long h = (unsigned long)key * 0x9E3779B97F4A7C15UL;
    return (h ^ (h >> 31)) & (unsigned long)(n_slots - 1);
}

/* The hash slot of `key`: its entry's, or the empty one where it goes */
static unsigned long find_slot(const NearPairs *p, long key) {
    unsigned long h = key_hash(key, p->n_slots);
    while (p->slot[h] && p->key[p->slot[h] - 1] != key) h = (h + 1) & (unsigned long)(p->n_slots - 1);
    return h;
}

/* Room for one more entry: its arrays and the hash grown by doubling (0, or -2) */
static int grow_entries(NearPairs *p) {
    if (p->n_entries < p->entry_capacity) return 0;
    const long capacity = p->entry_capacity ? 2 * p->entry_capacity : 1024;
    long *key = realloc(p->key, sizeof *key * (size_t)capacity);
    if (!key) return -2;
    p->key = key;
    double **values[3] = {&p->min, &p->min_sq, &p->time};
    for (int v = 0; v < 3; ++v) {
        double *grown = realloc(*values[v], sizeof *grown * (size_t)capacity);
        if (!grown) return -2;
        *values[v] = grown;
    }
    long *slot = calloc((size_t)(2 * capacity), sizeof *slot);
    if (!slot) return -2;
    free(p->slot);
    p->slot = slot, p->n_slots = 2 * capacity, p->entry_capacity = capacity;
    for (long e = 0; e < p->n_entries; ++e) p->slot[find_slot(p, p->key[e])] = e + 1;
    return 0;
}

static int add_candidate(NearPairs *p, long i, long j) {
    if (p->n_candidates == p->candidate_capacity) {
        const long capacity = p->candidate_capacity ? 2 * p->candidate_capacity : 4096;
        long *candidate = realloc(p->candidate, sizeof *candidate * (size_t)(2 * capacity));
        if (!candidate) return -2;
        p->candidate = candidate;
        long *entry = realloc(p->candidate_entry, sizeof *entry * (size_t)capacity);
        if (!entry) return -2;
        p->candidate_entry = entry, p->candidate_capacity = capacity;
    }
    const long c = p->n_candidates++;
    p->candidate[2 * c] = i, p->candidate[2 * c + 1] = j;
    p->candidate_entry[c] = p->n_slots ? p->slot[find_slot(p, i * p->n + j)] - 1 : -1;
    return 0;
}

static long cell_index(double coordinate, double cell) {
    const double c = floor(coordinate / cell);
    if (c >= -CELL_LIMIT && c <= CELL_LIMIT) return (long)c;
    return c > 0.0 ? (long)CELL_LIMIT : c < 0.0 ? -(long)CELL_LIMIT : 0;
}

static unsigned long cell_hash(const long *c, long n_buckets) {
    const unsigned long h = (unsigned long)c[0] * 73856093UL ^ (unsigned long)c[1] * 19349663UL
                            ^ (unsigned long)c[2] * 83492791UL;
    return (h ^ (h >> 29)) & (unsigned long)(n_buckets - 1);
}

/* The points into their cells' buckets, a counting sort by bucket */
static void fill_grid(NearPairs *p, const double *x, const double *y, const double *z, double cell) {
    long *start = p->bucket_start;
    memset(start, 0, sizeof *start * (size_t)(p->n_buckets + 1));
    for (long i = 0; i < p->n; ++i) {
        long *c = p->cell + 3 * i;
        c[0] = cell_index(x[i], cell), c[1] = cell_index(y[i], cell), c[2] = cell_index(z[i], cell);
        ++start[cell_hash(c, p->n_buckets) + 1];
    }
    for (long b = 0; b < p->n_buckets; ++b) start[b + 1] += start[b];
    for (long i = 0; i < p->n; ++i)   /* start[b] runs to the end of bucket b, then moved back */
        p->bucket_points[start[cell_hash(p->cell + 3 * i, p->n_buckets)]++] = i;
    memmove(start + 1, start, sizeof *start * (size_t)p->n_buckets);
    start[0] = 0;
}

/* The candidates anew: every pair within reach + skin, from each point's own and adjacent cells */
static int list_candidates(NearPairs *p, const double *x, const double *y, const double *z) {
    const double limit = (p->reach + p->skin) * CELL_SCALE;
    const double bound = limit * limit;
    fill_grid(p, x, y, z, limit * CELL_SCALE);
    p->n_candidates = 0;
    ++p->listings;
    for (long i = 0; i < p->n; ++i) {
        const long *c = p->cell + 3 * i;
        p->listed_at[3 * i] = x[i], p->listed_at[3 * i + 1] = y[i], p->listed_at[3 * i + 2] = z[i];
        for (int o = 0; o < 27; ++o) {
            const long adjacent[3] = {c[0] + o % 3 - 1, c[1] + o / 3 % 3 - 1, c[2] + o / 9 - 1};
            const unsigned long b = cell_hash(adjacent, p->n_buckets);
            for (long k = p->bucket_start[b]; k < p->bucket_start[b + 1]; ++k) {
                const long j = p->bucket_points[k];
                const long *cj = p->cell + 3 * j;
                if (j <= i || cj[0] != adjacent[0] || cj[1] != adjacent[1] || cj[2] != adjacent[2]) continue;
                const double dx = x[i] - x[j], dy = y[i] - y[j], dz = z[i] - z[j];
                if (dx * dx + dy * dy + dz * dz <= bound && add_candidate(p, i, j) < 0) return -2;
            }
        }
    }
    return 0;
}

/* Whether a point moved more than skin / 2 since the candidates were listed */
static int moved_off(const NearPairs *p, const double *x, const double *y, const double *z) {
    const double half = 0.5 * p->skin / CELL_SCALE, limit = half * half;
    for (long i = 0; i < p->n; ++i) {
        const double dx = x[i] - p->listed_at[3 * i], dy = y[i] - p->listed_at[3 * i + 1],
                     dz = z[i] - p->listed_at[3 * i + 2];
        if (!(dx * dx + dy * dy + dz * dz <= limit)) return 1;  /* NaN too: listed anew */
    }
    return 0;
}

int quadfmi_near_row(NearPairs *p, const double *x, const double *y, const double *z, double t,
                     double *closest, long *key) {
    *closest = INFINITY, *key = -1;
    if ((!p->listings || moved_off(p, x, y, z)) && list_candidates(p, x, y, z) < 0) return -2;
    const double bound = p->reach * p->reach * CELL_SCALE;   /* sq above it: sqrt(sq) > reach */
    for (long c = 0; c < p->n_candidates; ++c) {
        const long i = p->candidate[2 * c], j = p->candidate[2 * c + 1];
        const double dx = x[i] - x[j], dy = y[i] - y[j], dz = z[i] - z[j];
        const double sq = dx * dx + dy * dy + dz * dz;
        if (sq > bound) continue;
        const double d = sqrt(sq);
        if (d > p->reach) continue;
        if (d < *closest || (d == *closest && i * p->n + j < *key)) *closest = d, *key = i * p->n + j;
        long e = p->candidate_entry[c];
        if (e < 0) {                    /* within reach for the first time */
            if (grow_entries(p) < 0) return -2;
            e = p->candidate_entry[c] = p->n_entries++;
            p->key[e] = i * p->n + j, p->min[e] = d, p->min_sq[e] = sq, p->time[e] = t;
            p->slot[find_slot(p, p->key[e])] = e + 1;
        } else if (sq < p->min_sq[e] && d < p->min[e]) {
            p->min[e] = d, p->min_sq[e] = sq, p->time[e] = t;
        }
    }
    return 0;
}

long quadfmi_near_count(const NearPairs *p) { return p ? p->n_entries : 0; }

long quadfmi_near_listings(const NearPairs *p) { return p ? p->listings : 0; }

void quadfmi_near_copy(const NearPairs *p, long *key, double *min_distance, double *time) {
    if (!p || !p->n_entries) return;
    memcpy(key, p->key, sizeof *key * (size_t)p->n_entries);
    memcpy(min_distance, p->min, sizeof *min_distance * (size_t)p->n_entries);
    memcpy(time, p->time, sizeof *time * (size_t)p->n_entries);
}
