/* The pairs of points within reach, found by a cell grid (near.c; used by summary.c above a size).
 *
 * Per row, every pair (i < j) whose distance, computed as summary.c computes every pair's,
 * sqrt((dx^2 + dy^2) + dz^2), is at most `reach`: its minimum and the first time reached, the
 * same, bitwise, as every pair's loop finds whenever that minimum is at most the reach.
 *
 * A cell grid (cells a little over reach + skin on a side; a point's partners in its own and
 * the 26 adjacent cells) lists the candidates, the pairs within reach + skin; the rows after
 * it visit only those, until a point has moved more than skin / 2 from where it was when they
 * were listed (then no pair off the list can be within reach yet: it is listed anew). O(n) a row
 * for points of bounded density. Exact for positions within 10^9 cells of the origin. */
#ifndef QUADFMI_NEAR_H
#define QUADFMI_NEAR_H

typedef struct NearPairs NearPairs;

/* A table for n_points points (NULL when out of memory); reach > 0, skin >= 0. */
NearPairs *quadfmi_near_new(long n_points, double reach, double skin);
void quadfmi_near_free(NearPairs *near);

/* Account for the positions x[], y[], z[] at time t: 0, or -2 when out of memory. The row's
 * closest pair within reach into *closest and *key (the lowest key on a tie; +inf and -1 when no
 * pair is within reach). */
int quadfmi_near_row(NearPairs *near, const double *x, const double *y, const double *z, double t,
                     double *closest, long *key);

/* The pairs within reach so far, and their key i n_points + j, minimum and time (in no order). */
long quadfmi_near_count(const NearPairs *near);
void quadfmi_near_copy(const NearPairs *near, long *key, double *min_distance, double *time);

/* How often the candidates were listed (the grid filled), for the benchmarks. */
long quadfmi_near_listings(const NearPairs *near);

#endif
