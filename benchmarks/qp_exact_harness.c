/* The harness of benchmarks/qp_exact.py (which compiles it with daqp's sources): the embedded
   OSQP's <p>solve and daqp_quadprog on the recorded LMT QPs, timed with
   clock_gettime(CLOCK_MONOTONIC).
   usage: harness LIB PREFIX_0 PREFIX_1 INSTANCES OUT REPEATS */
#define _GNU_SOURCE /* dlinfo, dl_iterate_phdr */
#include <dlfcn.h>
#include <link.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "api.h"

#define N 2
#define KIND_FRESH 0
#define KIND_SOLVE 1
#define KIND_REFINE 2
#define KIND_RESET 3
#define NFIELDS 10

typedef int (*solve_t)(const double*, const double*, const double*, const double*, const double*, double*,
                       double*, int*, double*);
typedef int (*cold_start_t)(void);
typedef int (*set_eps_t)(double, double);
typedef void (*get_eps_t)(double*);
typedef void (*set_max_iter_t)(int);
typedef void (*dims_t)(int*);

typedef struct {
  solve_t solve, update_solve;
  cold_start_t cold_start;
  set_eps_t set_eps;
  get_eps_t get_eps;
  set_max_iter_t set_max_iter;
  int rows, m;
  double* y;
} Role;

typedef struct {
  int kind, role, cap;
  double eps;
  const double *H, *f, *G, *lo, *hi;
} Event;

static void* sym(void* lib, const char* prefix, const char* name) {
  char buf[512];
  void* p;
  snprintf(buf, sizeof buf, "%s%s", prefix, name);
  p = dlsym(lib, buf);
  if (!p) {
    fprintf(stderr, "harness: the library has no symbol %s\n", buf);
    exit(2);
  }
  return p;
}

static long long now_ns(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (long long)t.tv_sec * 1000000000LL + (long long)t.tv_nsec;
}

/* The library's state as loaded: its writable data past RELRO (.data, .bss: OSQP's workspaces and
   the wrapper's buffers), saved after dlopen and put back where the controller was reset (its
   instances set up anew, which is the state OSQP's codegen wrote). */
typedef struct {
  unsigned char* at;
  size_t bytes;
  unsigned char* copy;
} Span;
static Span spans[8];
static int n_spans;
static ElfW(Addr) lib_base;

static int find_spans(struct dl_phdr_info* info, size_t size, void* data) {
  ElfW(Addr) relro_end = 0;
  int i;
  (void)size;
  (void)data;
  if (info->dlpi_addr != lib_base) return 0;
  for (i = 0; i < info->dlpi_phnum; ++i)
    if (info->dlpi_phdr[i].p_type == PT_GNU_RELRO)
      relro_end = info->dlpi_addr + info->dlpi_phdr[i].p_vaddr + info->dlpi_phdr[i].p_memsz;
  for (i = 0; i < info->dlpi_phnum && n_spans < 8; ++i) {
    const ElfW(Phdr)* ph = &info->dlpi_phdr[i];
    ElfW(Addr) lo = info->dlpi_addr + ph->p_vaddr, hi = lo + ph->p_memsz;
    if (ph->p_type != PT_LOAD || !(ph->p_flags & PF_W)) continue;
    if (relro_end > lo && relro_end <= hi) lo = relro_end;
    if (hi > lo) {
      spans[n_spans].at = (unsigned char*)lo;
      spans[n_spans].bytes = (size_t)(hi - lo);
      spans[n_spans].copy = malloc((size_t)(hi - lo));
      memcpy(spans[n_spans].copy, spans[n_spans].at, spans[n_spans].bytes);
      ++n_spans;
    }
  }
  return 1;
}

static void restore_state(void) {
  int i;
  for (i = 0; i < n_spans; ++i) memcpy(spans[i].at, spans[i].copy, spans[i].bytes);
}

static double clip(double v) { return v > DAQP_INF ? DAQP_INF : (v < -DAQP_INF ? -DAQP_INF : v); }

int main(int argc, char** argv) {
  FILE* fp;
  long size, nd, pos;
  double *data, *out;
  Event* ev;
  Role roles[2];
  int n_events, n_solves, R, e, k, r, rep, rc, max_rows = 0;
  double x[N], xd[N], eps0[2], dstat[4], *lam, *A, *bu, *bl;
  int istat[4];
  DAQPSettings settings;
  void* lib;

  if (argc != 7) {
    fprintf(stderr, "usage: %s LIB PREFIX_0 PREFIX_1 INSTANCES OUT REPEATS\n", argv[0]);
    return 2;
  }
  R = atoi(argv[6]);
  lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  if (!lib) {
    fprintf(stderr, "harness: %s\n", dlerror());
    return 2;
  }
  {
    struct link_map* lm;
    if (dlinfo(lib, RTLD_DI_LINKMAP, &lm) != 0) {
      fprintf(stderr, "harness: %s\n", dlerror());
      return 2;
    }
    lib_base = lm->l_addr;
    if (!dl_iterate_phdr(find_spans, NULL) || n_spans == 0) {
      fprintf(stderr, "harness: found no writable segment of %s\n", argv[1]);
      return 2;
    }
  }
  for (r = 0; r < 2; ++r) {
    const char* p = argv[2 + r];
    int dims[6];
    Role* q = &roles[r];
    ((dims_t)sym(lib, p, "dims"))(dims);
    q->solve = (solve_t)sym(lib, p, "solve");
    q->update_solve = (solve_t)sym(lib, p, "update_solve");
    q->cold_start = (cold_start_t)sym(lib, p, "cold_start");
    q->set_eps = (set_eps_t)sym(lib, p, "set_eps");
    q->get_eps = (get_eps_t)sym(lib, p, "get_eps");
    q->set_max_iter = (set_max_iter_t)sym(lib, p, "set_max_iter");
    if (dims[0] != N || dims[4] != N) {
      fprintf(stderr, "harness: %s is not a 2-parameter (LMT) instance\n", p);
      return 2;
    }
    q->m = dims[1];
    q->rows = dims[5];
    q->y = malloc(sizeof(double) * (size_t)q->m);
    if (q->rows > max_rows) max_rows = q->rows;
  }

  /* The instances: doubles, [n_events, n_solves] then per event [kind, role, cap, eps]
     and, for a solve, H (N x N, C order), f (N), G (rows x N, C order), lo, hi (rows). */
  fp = fopen(argv[4], "rb");
  if (!fp) {
    perror(argv[4]);
    return 2;
  }
  fseek(fp, 0, SEEK_END);
  size = ftell(fp);
  fseek(fp, 0, SEEK_SET);
  nd = size / (long)sizeof(double);
  data = malloc((size_t)size);
  if (fread(data, sizeof(double), (size_t)nd, fp) != (size_t)nd) {
    fprintf(stderr, "harness: short read of %s\n", argv[4]);
    return 2;
  }
  fclose(fp);
  n_events = (int)data[0];
  n_solves = (int)data[1];
  ev = malloc(sizeof(Event) * (size_t)n_events);
  for (e = 0, pos = 2; e < n_events; ++e) {
    Event* v = &ev[e];
    int rows;
    v->kind = (int)data[pos];
    v->role = (int)data[pos + 1];
    v->cap = (int)data[pos + 2];
    v->eps = data[pos + 3];
    pos += 4;
    if (v->role < 0 || v->role > 1) {
      fprintf(stderr, "harness: bad role in event %d\n", e);
      return 2;
    }
    if (v->kind != KIND_SOLVE) continue;
    rows = roles[v->role].rows;
    v->H = data + pos;
    v->f = v->H + N * N;
    v->G = v->f + N;
    v->lo = v->G + rows * N;
    v->hi = v->lo + rows;
    pos += N * N + N + rows * N + 2 * rows;
  }
  if (pos != nd) {
    fprintf(stderr, "harness: %s has %ld doubles, the events describe %ld\n", argv[4], nd, pos);
    return 2;
  }

  /* Per solve: NFIELDS results, then R OSQP times and R daqp times (ns). */
  out = calloc((size_t)n_solves * (size_t)(NFIELDS + 2 * R), sizeof(double));

  /* (a) the embedded OSQP, the recorded sequence replayed R times. */
  for (rep = 0; rep < R; ++rep) {
    for (e = 0, k = 0; e < n_events; ++e) {
      Event* v = &ev[e];
      Role* q = &roles[v->role];
      if (v->kind == KIND_RESET) {
        restore_state();
      } else if (v->kind == KIND_FRESH) { /* one instance rebuilt (or cold-started): its cold start */
        if ((rc = q->cold_start())) {
          fprintf(stderr, "harness: cold_start failed (%d)\n", rc);
          return 3;
        }
      } else if (v->kind == KIND_REFINE) { /* as EmbeddedSimplexQP.refine, untimed */
        q->set_max_iter(v->cap);
        q->get_eps(eps0);
        q->set_eps(v->eps, v->eps);
        rc = q->update_solve(NULL, NULL, NULL, NULL, NULL, x, q->y, istat, dstat);
        q->set_eps(eps0[0], eps0[1]);
        if (rc) {
          fprintf(stderr, "harness: refine failed (%d)\n", rc);
          return 3;
        }
      } else {
        double* o = out + (size_t)k * (size_t)(NFIELDS + 2 * R);
        long long t0, t1;
        q->set_max_iter(v->cap);
        t0 = now_ns();
        rc = q->solve(v->H, v->f, v->G, v->lo, v->hi, x, q->y, istat, dstat);
        t1 = now_ns();
        if (rc) {
          fprintf(stderr, "harness: solve %d failed (%d)\n", k, rc);
          return 3;
        }
        o[NFIELDS + rep] = (double)(t1 - t0);
        if (rep == 0) {
          o[0] = istat[0];
          o[1] = istat[1];
          o[2] = x[0];
          o[3] = x[1];
        } else if (o[0] != istat[0] || o[1] != istat[1] || memcmp(&o[2], x, sizeof x) != 0) {
          o[4] += 1; /* a repeat that did not reproduce the first */
        }
        ++k;
      }
    }
  }

  /* (b) daqp_quadprog, one-shot, on the same problems. */
  daqp_default_settings(&settings);
  lam = malloc(sizeof(double) * (size_t)(N + 1 + max_rows));
  A = malloc(sizeof(double) * (size_t)(N * (1 + max_rows)));
  bu = malloc(sizeof(double) * (size_t)(N + 1 + max_rows));
  bl = malloc(sizeof(double) * (size_t)(N + 1 + max_rows));
  for (rep = 0; rep < R; ++rep) {
    for (e = 0, k = 0; e < n_events; ++e) {
      Event* v = &ev[e];
      if (v->kind != KIND_SOLVE) continue;
      {
        double* o = out + (size_t)k * (size_t)(NFIELDS + 2 * R);
        int rows = roles[v->role].rows, i;
        double H[N * N], f[N];
        DAQPProblem qp;
        DAQPResult res;
        long long t0, t1;
        t0 = now_ns();
        /* H: the upper triangle, as OSQP reads it */
        H[0] = v->H[0];
        H[1] = v->H[1];
        H[2] = v->H[1];
        H[3] = v->H[3];
        f[0] = v->f[0];
        f[1] = v->f[1];
        /* theta >= 0: simple bounds; sum(theta) <= 1 and the horizon rows: A */
        bl[0] = 0.0;
        bl[1] = 0.0;
        bu[0] = DAQP_INF;
        bu[1] = DAQP_INF;
        A[0] = 1.0;
        A[1] = 1.0;
        bl[2] = -DAQP_INF;
        bu[2] = 1.0;
        for (i = 0; i < rows; ++i) {
          A[N + N * i] = v->G[N * i];
          A[N + N * i + 1] = v->G[N * i + 1];
          bl[3 + i] = clip(v->lo[i]);
          bu[3 + i] = clip(v->hi[i]);
        }
        memset(&qp, 0, sizeof qp);
        qp.n = N;
        qp.m = N + 1 + rows;
        qp.ms = N;
        qp.H = H;
        qp.f = f;
        qp.A = A;
        qp.bupper = bu;
        qp.blower = bl;
        memset(&res, 0, sizeof res);
        res.x = xd;
        res.lam = lam;
        daqp_quadprog(&res, &qp, &settings);
        t1 = now_ns();
        o[NFIELDS + R + rep] = (double)(t1 - t0);
        if (rep == 0) {
          o[5] = res.exitflag;
          o[6] = res.iter;
          o[7] = xd[0];
          o[8] = xd[1];
        } else if (o[5] != res.exitflag || o[6] != res.iter || memcmp(&o[7], xd, sizeof xd) != 0) {
          o[9] += 1;
        }
        ++k;
      }
    }
  }

  fp = fopen(argv[5], "wb");
  if (!fp || fwrite(out, sizeof(double), (size_t)n_solves * (size_t)(NFIELDS + 2 * R), fp)
                 != (size_t)n_solves * (size_t)(NFIELDS + 2 * R)) {
    perror(argv[5]);
    return 2;
  }
  fclose(fp);
  return 0;
}
