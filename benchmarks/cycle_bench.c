/* The pure-C floor: replay recorded cycle inputs through the generated C cycle, no Python.
 *
 * `make bench-c` (benchmarks/cycle_floor.py) records the inputs of the paper's
 * LQ runs, compiles this file against the generated header and shared object
 * (gcc -O2 -std=c99 -Igenerated -DCYCLE_HEADER='"<prefix>_cycle.h"'
 * -DPFX=<prefix> ... -l:lib<prefix>.so) and runs
 *   cycle_bench CYCLES.bin [REPEATS] [OUTPUTS.bin]
 *
 * Input file (little-endian, written by record_cycles.py): int64 count,
 * int64 nx, int64 nu, int64 controller, then per cycle dx[nx], x[nx],
 * u_prev[nu] as doubles. Each recorded cycle is replayed `repeats` times
 * (default 1), timed with CLOCK_MONOTONIC; percentiles of all timed calls
 * are printed. If outputs.bin is given, the du of each cycle's first replay
 * is written there (count x nu doubles) so a test can compare it with the
 * Python call of the same C cycle, bit for bit.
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
#define T(name) CAT(PFX, name)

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

int main(int argc, char** argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s CYCLES.bin [REPEATS] [OUTPUTS.bin]\n", argv[0]);
        return 2;
    }
    int repeats = argc > 2 ? atoi(argv[2]) : 1;
    if (repeats < 1) repeats = 1;
    FILE* f = fopen(argv[1], "rb");
    if (!f) { perror(argv[1]); return 2; }
    int64_t head[4];
    if (fread(head, sizeof head[0], 4, f) != 4) { fprintf(stderr, "%s: truncated header\n", argv[1]); return 2; }
    int64_t count = head[0], nx = head[1], nu = head[2];
    if (nx != CAT(PFX, _nx) || nu != CAT(PFX, _nu)) {
        fprintf(stderr, "%s: recorded for nx=%lld nu=%lld, this library has other sizes\n", argv[1],
                (long long)nx, (long long)nu);
        return 2;
    }
    size_t per = (size_t)(2 * nx + nu);
    double* data = malloc(sizeof(double) * per * (size_t)count);
    if (!data || fread(data, sizeof(double), per * (size_t)count, f) != per * (size_t)count) {
        fprintf(stderr, "%s: truncated data\n", argv[1]);
        return 2;
    }
    fclose(f);

    T(_settings) s;
    memset(&s, 0, sizeof s);
    s.controller = (int32_t)head[3];
    /* The paper's weights (eq. 20) and limits (eq. 19). */
    const double Q[16] = {1500, 0, 0, 0, 0, 20, 0, 0, 0, 0, 500, 0, 0, 0, 0, 5};
    const double R[4] = {0.1, 0, 0, 0.1};
    memcpy(s.Q, Q, sizeof Q);
    memcpy(s.R, R, sizeof R);
    s.u_max[0] = 90.0;
    s.u_max[1] = 15.0;
    s.riccati_tol = 1e-8;
    T(_context)* ctx = NULL;
    int32_t err = 0;
    if (API(_create)(&s, &ctx, &err) != RMPC_OK) { fprintf(stderr, "create failed: error %d\n", err); return 1; }

    int64_t* ns = malloc(sizeof(int64_t) * (size_t)count * (size_t)repeats);
    double* du = malloc(sizeof(double) * (size_t)count * (size_t)nu);
    T(_result) r;
    size_t k = 0;
    int failures = 0;
    for (int64_t i = 0; i < count; ++i) {
        const double* in = data + per * (size_t)i;
        for (int rep = 0; rep < repeats; ++rep) {
            int64_t t0 = now_ns();
            int code = API(_cycle)(ctx, in, in + nx, in + 2 * nx, NULL, NULL, &r);
            ns[k++] = now_ns() - t0;
            if (code != RMPC_OK && code != RMPC_RECOVERED) ++failures;
            if (rep == 0) memcpy(du + (size_t)i * (size_t)nu, r.du, sizeof(double) * (size_t)nu);
        }
    }
    if (argc > 3) {
        FILE* o = fopen(argv[3], "wb");
        if (!o || fwrite(du, sizeof(double), (size_t)count * (size_t)nu, o) != (size_t)count * (size_t)nu) {
            perror(argv[3]);
            return 2;
        }
        fclose(o);
    }
    qsort(ns, k, sizeof ns[0], cmp_i64);
    printf("{\"schema\": \"robotmpc.bench-c/1\", \"cycles\": %zu, \"failures\": %d, \"min_us\": %.3f, "
           "\"p50_us\": %.3f, \"p99_us\": %.3f, \"p99.9_us\": %.3f, \"max_us\": %.3f}\n",
           k, failures, pct(ns, k, 0), pct(ns, k, 50), pct(ns, k, 99), pct(ns, k, 99.9), (double)ns[k - 1] / 1e3);
    API(_destroy)(ctx);
    free(data);
    free(ns);
    free(du);
    return failures ? 1 : 0;
}
