/* The pure-C floor: replay recorded cycle inputs through the generated C cycle, no Python.
 *
 * `make bench-c` (robotmpc/bench/floor.py) records the inputs of the six
 * paper runs, compiles this file against the generated header and shared
 * object (gcc -O2 -std=c99 -Igenerated -DCYCLE_HEADER='"<prefix>_cycle.h"'
 * -DPFX=<prefix> ... -l:lib<prefix>.so) and runs
 *   cycle_bench CYCLES.bin [PASSES] [OUTPUTS.bin]
 *
 * Input file (little-endian, written by cycle_floor.py): int64 version (4),
 * count, nx, nu, horizon; the settings as doubles: Q (nx*nx), R (nu*nu),
 * u_max (nu), ml_factor, riccati_tol, simplex_tol, constraint_tol,
 * state_bound (nx), deviation_bound (nx), torque_bound, model_bound,
 * deadline_us; then per
 * cycle, as doubles: controller (0 LQ, 1 LM, 2 LMT), reset (1 on a run's
 * first cycle), has_tail, tail[nx] (the context's tail before the cycle),
 * dx[nx], x[nx], u_prev[nu], u_nominal[horizon * nu].
 *
 * One context per controller. The whole recording is replayed PASSES times
 * (default 1), resetting a context where its run starts, as the runs did: so
 * the warm starts and tails are the recorded run's, and every pass gives the
 * same outputs. Each cycle call is timed with CLOCK_MONOTONIC. Pass 1
 * checks every context's tail against the recording and, if OUTPUTS.bin is
 * given, writes per cycle du[nu], alpha, beta, status (doubles) so a test
 * can compare them with the Python calls of the same C cycle, bit for bit.
 * Prints JSON: per controller the percentiles of all timed calls [us].
 */
#define _POSIX_C_SOURCE 199309L
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include CYCLE_HEADER

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define API(name) CAT(PFX, name)

static int64_t now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000LL + t.tv_nsec;
}

static int cmp_i64(const void* a, const void* b) {
    int64_t x = *(const int64_t*)a, y = *(const int64_t*)b;
    return (x > y) - (x < y);
}

static double pct(const int64_t* v, size_t n, double p) {
    size_t i = (size_t)(p / 100.0 * (double)(n - 1) + 0.5);
    return (double)v[i < n ? i : n - 1] / 1e3;
}

static int read_doubles(FILE* f, double* out, size_t n) { return fread(out, sizeof *out, n, f) == n; }

int main(int argc, char** argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s CYCLES.bin [PASSES] [OUTPUTS.bin]\n", argv[0]);
        return 2;
    }
    int passes = argc > 2 ? atoi(argv[2]) : 1;
    if (passes < 1) passes = 1;
    FILE* f = fopen(argv[1], "rb");
    if (!f) {
        perror(argv[1]);
        return 2;
    }
    int64_t head[5];
    if (fread(head, sizeof head[0], 5, f) != 5 || head[0] != 4) {
        fprintf(stderr, "%s: not a version-4 recording\n", argv[1]);
        return 2;
    }
    const int64_t count = head[1], nx = head[2], nu = head[3], N = head[4];
    if (nx != API(_nx) || nu != API(_nu) || N != API(_horizon)) {
        fprintf(stderr, "%s: recorded for nx=%lld nu=%lld N=%lld, this library has other sizes\n", argv[1],
                (long long)nx, (long long)nu, (long long)N);
        return 2;
    }
    CAT(PFX, _settings) s;
    memset(&s, 0, sizeof s);
    double tol[4], bounds[3];
    if (!read_doubles(f, s.Q, nx * nx) || !read_doubles(f, s.R, nu * nu) || !read_doubles(f, s.u_max, nu)
        || !read_doubles(f, tol, 4) || !read_doubles(f, s.state_bound, nx) || !read_doubles(f, s.deviation_bound, nx)
        || !read_doubles(f, bounds, 3)) {
        fprintf(stderr, "%s: truncated settings\n", argv[1]);
        return 2;
    }
    s.ml_factor = tol[0];
    s.riccati_tol = tol[1];
    s.simplex_tol = tol[2];
    s.constraint_tol = tol[3];
    s.torque_bound = bounds[0];
    s.model_bound = bounds[1];
    s.deadline_us = bounds[2];
    const size_t per = (size_t)(3 + nx + nx + nx + nu + N * nu);
    double* rec = malloc(sizeof(double) * per * (size_t)count);
    if (!rec || !read_doubles(f, rec, per * (size_t)count)) {
        fprintf(stderr, "%s: truncated cycles\n", argv[1]);
        return 2;
    }
    fclose(f);

    CAT(PFX, _context)* ctx[3] = {NULL, NULL, NULL};
    for (int k = 0; k < 3; ++k) {
        int32_t err = 0;
        s.controller = k;
        if (API(_create)(&s, &ctx[k], &err) != RMPC_OK) {
            fprintf(stderr, "create failed for controller %d: error %d\n", k, err);
            return 1;
        }
    }
    int64_t* ns[3];
    size_t n_ns[3] = {0, 0, 0};
    for (int k = 0; k < 3; ++k) ns[k] = malloc(sizeof(int64_t) * (size_t)count * (size_t)passes);
    double* outputs = calloc((size_t)count * (nu + 3), sizeof(double));
    int failures = 0, tail_mismatches = 0;
    CAT(PFX, _result) r;
    double tail[64];
    for (int p = 0; p < passes; ++p)
        for (int64_t i = 0; i < count; ++i) {
            const double* c = rec + per * (size_t)i;
            const int k = (int)c[0];
            if (c[1] != 0.0) API(_reset)(ctx[k]);
            if (p == 0) {
                const int has = API(_tail)(ctx[k], tail);
                if (has != (c[2] != 0.0) || (has && memcmp(tail, c + 3, sizeof(double) * nx) != 0))
                    ++tail_mismatches;
            }
            const double* dx = c + 3 + nx;
            const double* x = dx + nx;
            const double* u_prev = x + nx;
            const double* U = u_prev + nu;
            const int64_t t0 = now_ns();
            const int code = API(_cycle)(ctx[k], dx, x, u_prev, U, NULL, &r);
            const int64_t t1 = now_ns();
            ns[k][n_ns[k]++] = t1 - t0;
            if (code != RMPC_OK && code != RMPC_RECOVERED) ++failures;
            if (p == 0) {
                double* o = outputs + (nu + 3) * (size_t)i;
                for (int j = 0; j < nu; ++j) o[j] = r.du[j];
                o[nu] = r.alpha;
                o[nu + 1] = r.beta;
                o[nu + 2] = (double)r.status;
            }
        }
    if (argc > 3) {
        FILE* out = fopen(argv[3], "wb");
        if (!out || fwrite(outputs, sizeof(double) * (nu + 3), (size_t)count, out) != (size_t)count) {
            perror(argv[3]);
            return 2;
        }
        fclose(out);
    }
    static const char* names[3] = {"lq", "lm", "lmt"};
    printf("{\"schema\": \"robotmpc.bench.latency-c/2\", \"cycles\": %lld, \"passes\": %d, \"failures\": %d, "
           "\"tail_mismatches\": %d, \"controllers\": {", (long long)count, passes, failures, tail_mismatches);
    int first = 1;
    for (int k = 0; k < 3; ++k) {
        if (!n_ns[k]) continue;
        qsort(ns[k], n_ns[k], sizeof(int64_t), cmp_i64);
        printf("%s\"%s\": {\"calls\": %zu, \"min_us\": %.3f, \"p50_us\": %.3f, \"p99_us\": %.3f, "
               "\"p99.9_us\": %.3f, \"max_us\": %.3f}", first ? "" : ", ", names[k], n_ns[k], pct(ns[k], n_ns[k], 0),
               pct(ns[k], n_ns[k], 50), pct(ns[k], n_ns[k], 99), pct(ns[k], n_ns[k], 99.9),
               pct(ns[k], n_ns[k], 100));
        first = 0;
    }
    printf("}}\n");
    for (int k = 0; k < 3; ++k) {
        API(_destroy)(ctx[k]);
        free(ns[k]);
    }
    free(rec);
    free(outputs);
    return failures ? 1 : 0;
}
