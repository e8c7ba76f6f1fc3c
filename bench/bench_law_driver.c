/* Benchmark driver for a generated controller law: the cost of one law_step call from C.
 *
 *   cc -std=c99 -O2 bench_law_driver.c <Model>_law.c -lm -o driver
 *   driver CALLS REPEATS < inputs
 *
 * `inputs` (text): nu np, then t, the nu inputs and the np parameters.  Calls law_step (CasADi's
 * calling convention, see quadfmi/fmu/codegen.py) CALLS times, best of REPEATS, feeding the first
 * output back into t so that no call can be hoisted.  Prints one JSON line.
 */
#define _POSIX_C_SOURCE 199309L  /* clock_gettime under -std=c99 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

int law_step(const double** arg, double** res, long long* iw, double* w, int mem);
int law_step_work(long long* sz_arg, long long* sz_res, long long* sz_iw, long long* sz_w);

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char** argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: %s CALLS REPEATS < inputs\n", argv[0]);
        return 2;
    }
    long calls = atol(argv[1]);
    int repeats = atoi(argv[2]);
    int nu, np;
    if (scanf("%d %d", &nu, &np) != 2) return 2;
    double t, *u = calloc(nu + 1, sizeof(double)), *p = calloc(np + 1, sizeof(double));
    if (scanf("%lf", &t) != 1) return 2;
    for (int k = 0; k < nu; ++k) if (scanf("%lf", &u[k]) != 1) return 2;
    for (int k = 0; k < np; ++k) if (scanf("%lf", &p[k]) != 1) return 2;
    long long sz_arg, sz_res, sz_iw, sz_w;
    law_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    /* the work sizes the law asks for (a run-time switch between laws needs a work vector) */
    double y[64];
    const double** arg = calloc(sz_arg > 3 ? sz_arg : 3, sizeof *arg);
    double** res = calloc(sz_res > 1 ? sz_res : 1, sizeof *res);
    long long* iw = calloc(sz_iw + 1, sizeof *iw);
    double* w = calloc(sz_w + 1, sizeof *w);
    if (!arg || !res || !iw || !w) return 3;
    arg[0] = &t;
    arg[1] = u;
    arg[2] = p;
    res[0] = y;
    double best = 1e300, checksum = 0.0;
    const double t0 = t;
    for (int r = 0; r < repeats; ++r) {
        double start = now();
        for (long k = 0; k < calls; ++k) {
            law_step(arg, res, iw, w, 0);
            t = t0 + 1e-300 * y[0];      /* a data dependence on the previous call */
        }
        double per = (now() - start) / (double)calls;
        if (per < best) best = per;
        checksum += y[0];
    }
    printf("{\"ns_per_call\": %.2f, \"checksum\": %.17g}\n", best * 1e9, checksum);
    free(u);
    free(p);
    free(arg);
    free(res);
    free(iw);
    free(w);
    return 0;
}
