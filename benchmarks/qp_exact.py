"""The LMT (alpha, beta) QP: the embedded OSQP next to an exact active-set solve (daqp), both timed in C.

Usage: python benchmarks/qp_exact.py [--repeats 50] [--scenarios lmt-early lmt-late]
                                     [--daqp-src CSRC] [--cache-dir DIR] [--json OUT.json]

Runs the paper's LMT scenarios on the Python pipeline (``backend="python"``)
and records every QP the controller hands to OSQP: each first solve's
(H, f, G, lo, hi) and iteration cap as passed to `SimplexQP.solve` (whose
answers `EmbeddedSimplexQP.solve` reproduces bit for bit), plus the
refinements and rebuilds between them, so that the warm starts can be
replayed. A C harness (written into a temporary directory, gcc -O3 -std=c99)
then times, per instance and repeat, with clock_gettime(CLOCK_MONOTONIC):

* the embedded OSQP of the layout's ``generated/libqp_*.so`` (dlopen'ed;
  the role, compact or full, the controller used): ``<p>set_max_iter(cap)``
  untimed, then ``<p>solve`` (packing, data update, solve, polish), the
  entry point `robotmpc.control.qp_embedded` calls. Warm-started exactly as
  in the controller: a repeat replays the whole recorded sequence in order,
  so each solve starts from its instance's previous solve (or refinement).
  Where the controller was reset (every run starts so: its OSQP instances
  set up anew) the harness puts back the library's writable data as dlopen
  left it, the state OSQP's codegen wrote, which is a fresh setup's; where
  one instance was rebuilt or cold-started on its own, ``<p>cold_start()``.
  Both untimed. Every repeat is checked to reproduce the first, and the
  first the recorded solves (status, iterations, point);
* daqp's one-shot ``daqp_quadprog`` (setup, solve, free) on the same
  problem: the simplex rows the embedded QP adds to G (theta >= 0 as
  daqp's simple bounds, sum(theta) <= 1 as a row) and the horizon rows, the
  infinite bounds as +-DAQP_INF (OSQP clips them to +-1e30 too); H is the
  upper triangle OSQP reads, mirrored. Building daqp's arrays from
  (H, f, G, lo, hi) is inside its timing, as the packing is inside OSQP's.

Printed: the instance count, per solver the median / p99 / max over
instances of the per-instance median time over repeats, the median of the
paired (per-instance) OSQP / daqp ratios, the median iterations, and the
agreement: max |theta_osqp - theta_daqp| where both report solved and the
instances where one reports infeasible and the other does not. daqp's C
sources come from its PyPI sdist (``--daqp-src`` names an unpacked ``csrc``
directory; otherwise pip downloads the sdist into ``--cache-dir``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np
import platformdirs

from robotmpc.bench.tables import rerun_command, table_record
from robotmpc.control.qp_embedded import QPLibrary
from robotmpc.experiments.bundled_scenarios import PAPER_SCENARIO_DIR
from robotmpc.experiments.runs import make_controller
from robotmpc.experiments.scenarios import load_scenario
from robotmpc.native.arm import Arm
from robotmpc.problem.qp import DATA_REJECTED, Status
from robotmpc.problem.settings import InfeasibilityPolicy
from robotmpc.runtime.files import write_text
from robotmpc.sim.plants import make_plant
from robotmpc.sim.simulation import simulate

DAQP_VERSION = "0.11.0"
DEFAULT_SCENARIOS = tuple(sorted(p.stem for p in PAPER_SCENARIO_DIR.glob("lmt-*.toml")))
CFLAGS = ("-O3", "-std=c99")
N = 2  # LMT: theta = (alpha, beta)
# Event kinds of the instance file (the harness's KIND_*).
FRESH, SOLVE, REFINE, RESET = 0, 1, 2, 3
DAQP_EXIT = {
    5: "FEASIBLE",
    4: "OPTIMAL_INEXACT",
    3: "CONSTRAINED_POINT",
    2: "SOFT_OPTIMAL",
    1: "OPTIMAL",
    -1: "INFEASIBLE",
    -2: "CYCLE",
    -3: "UNBOUNDED",
    -4: "ITERLIMIT",
    -5: "NONCONVEX",
    -6: "OVERDETERMINED_INITIAL",
    -7: "TIMELIMIT",
    -8: "UNSUPPORTED",
}
OSQP_INFEASIBLE = (Status.OSQP_PRIMAL_INFEASIBLE, Status.OSQP_PRIMAL_INFEASIBLE_INACCURATE)
RESULT_FIELDS = 10  # per solve in the harness's output, before the 2 x repeats times

HARNESS_C = r"""/* Written by benchmarks/qp_exact.py: the embedded OSQP's <p>solve and daqp_quadprog
   on the recorded LMT QPs, timed with clock_gettime(CLOCK_MONOTONIC).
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
"""


# ------------------------------------------------------------------ recording
def _scenario(name: str):
    path = Path(name)
    if not path.suffix:
        path = PAPER_SCENARIO_DIR / f"{name}.toml"
    return load_scenario(path)


def record(names) -> tuple[list[dict], QPLibrary]:
    """Fly each scenario on the Python pipeline and record its LMT controller's QP events.

    Returns the runs (name, events) and the QP library of their (common) layout.
    An event is ``(RESET, 0)`` (the controller reset: every instance set up
    anew), ``(FRESH, role)`` (one instance rebuilt or cold-started on its
    own), ``(SOLVE, role, cap, (H, f, G, lo, hi), QPSolution)`` or ``(REFINE,
    role, cap, eps)``.
    """
    runs, library = [], None
    for name in names:
        sc = _scenario(name)
        cfg = sc.controller_config
        if sc.controller != "lmt":
            raise SystemExit(f"{sc.name}: controller {sc.controller!r}, not lmt")
        if cfg.policy is not InfeasibilityPolicy.SATURATE:
            raise SystemExit(f"{sc.name}: policy {cfg.policy.value}; only the saturate policy's hard QP is compared")
        lib = QPLibrary(cfg, N)  # the layout's embedded OSQP (NotBuiltError if `make codegen` has not built it)
        if library is None:
            library = lib
        elif lib.path != library.path:
            raise SystemExit(f"{sc.name}: its QP layout is {lib.path}, the others' {library.path}: run them apart")
        arm = Arm(sc.arm, build="never")
        plant = make_plant(sc.plant, sc.arm, arm=arm, urdf=sc.urdf)
        ctrl = make_controller(sc.controller, sc, arm, backend="python")
        ctrl = getattr(ctrl, "inner", ctrl)  # OffsetFree wraps the LMT controller
        if ctrl.backend != "python":
            raise SystemExit(f"{sc.name}: the controller runs the {ctrl.backend} backend")
        events: list[tuple] = []
        resetting = [False]
        for role, qp in (("compact", ctrl._qp_small), ("full", ctrl._qp)):
            _wrap(qp, library.roles.index(role), events, resetting)
        _wrap_reset(ctrl, events, resetting)
        result = simulate(arm, ctrl, sc.trajectory, sc.disturbance, sc.duration, sc.stability, plant, sc.supervisor)
        if result.backend not in (None, "python"):
            raise SystemExit(f"{sc.name}: ran on the {result.backend} backend")
        runs.append({"name": sc.name, "events": events})
    return runs, library


def _wrap_reset(ctrl, events: list, resetting: list) -> None:
    """Record ``ctrl.reset`` (`simulate` calls it first) as one RESET event."""
    reset = ctrl.reset

    def reset_():
        events.append((RESET, 0))
        resetting[0] = True
        try:
            reset()
        finally:
            resetting[0] = False

    ctrl.reset = reset_


def _wrap(qp, role: int, events: list, resetting: list) -> None:
    """Record ``qp``'s solves (the arguments, copied, and the answer), refinements and rebuilds."""
    solve, refine, rebuild, cold_start = qp.solve, qp.refine, qp.rebuild, qp.cold_start

    def cap_of(max_iter):
        return qp.max_iter if max_iter is None else min(int(max_iter), qp.max_iter)

    def solve_(H, f, G, lo, hi, max_iter=None):
        data = tuple(np.array(a, dtype=float) for a in (H, f, G, lo, hi))
        at = len(events)
        events.append(None)  # its place: a broken solve's rebuild comes after it
        sol = solve(H, f, G, lo, hi, max_iter=max_iter)
        if sol.status is DATA_REJECTED:  # answered without calling OSQP: not an instance
            del events[at]
        else:
            events[at] = (SOLVE, role, cap_of(max_iter), data, sol)
        return sol

    def refine_(eps=1e-10, max_iter=None):
        events.append((REFINE, role, cap_of(max_iter), float(eps)))
        return refine(eps, max_iter=max_iter)

    def rebuild_():
        if not resetting[0]:
            events.append((FRESH, role))
        rebuild()

    def cold_start_():
        if not resetting[0]:
            events.append((FRESH, role))
        cold_start()

    qp.solve, qp.refine, qp.rebuild, qp.cold_start = solve_, refine_, rebuild_, cold_start_


def write_instances(path: Path, runs: list[dict], library: QPLibrary) -> list[tuple]:
    """The harness's input file; returns the solves in file order: (run, role, data, recorded solution)."""
    rows = [library.instances[r].rows for r in library.roles]
    parts, solves, n_events = [], [], 0
    for run in runs:
        for ev in run["events"]:
            kind, role = ev[0], ev[1]
            cap = ev[2] if kind in (SOLVE, REFINE) else 0
            eps = ev[3] if kind == REFINE else 0.0
            parts.append(np.array([kind, role, cap, eps], dtype=float))
            n_events += 1
            if kind == SOLVE:
                H, f, G, lo, hi = ev[3]
                if H.shape != (N, N) or G.shape != (rows[role], N):
                    raise SystemExit(f"{run['name']}: a QP of shape {G.shape}, the instance's is {(rows[role], N)}")
                parts += [H.ravel(), f.ravel(), G.ravel(), lo.ravel(), hi.ravel()]
                solves.append((run["name"], library.roles[role], ev[3], ev[4]))
    head = np.array([n_events, len(solves)], dtype=float)
    np.concatenate([head, *parts]).astype("<f8").tofile(path)
    return solves


# ---------------------------------------------------------------------- daqp
def daqp_sources(csrc: Path | None, cache: Path) -> Path:
    """daqp's ``csrc`` directory: the one given, or the PyPI sdist's, downloaded into ``cache`` once."""
    if csrc is None:
        csrc = cache / f"daqp-{DAQP_VERSION}" / "csrc"
        if not (csrc / "include" / "api.h").is_file():
            cache.mkdir(parents=True, exist_ok=True)
            sdist = cache / f"daqp-{DAQP_VERSION}.tar.gz"
            if not sdist.is_file():
                cmd = [sys.executable, "-m", "pip", "download", f"daqp=={DAQP_VERSION}"]
                cmd += ["--no-binary", ":all:", "--no-deps", "-d", str(cache)]
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            with tarfile.open(sdist) as tar:
                tar.extractall(cache, filter="data")
    if not (csrc / "include" / "api.h").is_file() or not list((csrc / "src").glob("*.c")):
        raise SystemExit(f"{csrc}: not daqp's csrc directory (include/api.h, src/*.c)")
    return csrc


def daqp_version(csrc: Path) -> str:
    """The version the sdist's PKG-INFO (next to ``csrc``) gives, or "unknown"."""
    try:
        for line in (csrc.parent / "PKG-INFO").read_text().splitlines():
            if line.startswith("Version:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def build_harness(tmp: Path, csrc: Path) -> Path:
    src = tmp / "qp_exact_harness.c"
    src.write_text(HARNESS_C)
    exe = tmp / "qp_exact_harness"
    daqp = sorted(str(p) for p in (csrc / "src").glob("*.c"))
    cmd = ["gcc", *CFLAGS, f"-I{csrc / 'include'}", str(src), *daqp, "-o", str(exe), "-lm", "-ldl"]
    subprocess.run(cmd, check=True)
    return exe


# --------------------------------------------------------------------- report
def _machine() -> str:
    name = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name or platform.machine()} ({os.cpu_count()} CPUs, {platform.system()} {platform.release()})"


def _gcc() -> str:
    return subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]


def _dist(us: np.ndarray) -> dict:
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
    }


def analyse(solves: list[tuple], out: np.ndarray, repeats: int) -> dict:
    F = RESULT_FIELDS
    osqp_us = np.median(out[:, F : F + repeats], axis=1) / 1e3
    daqp_us = np.median(out[:, F + repeats : F + 2 * repeats], axis=1) / 1e3
    o_status = [Status(int(s)) for s in out[:, 0]]
    d_exit = out[:, 5].astype(int)
    o_theta, d_theta = out[:, 2:4], out[:, 7:9]
    # The replay against the recorded (Python pipeline) solves.
    replay_ok, replay_dtheta = 0, 0.0
    for (_, _, _, sol), st, it, th in zip(solves, o_status, out[:, 1], o_theta):
        same = sol.status == st and sol.iterations == int(it) and sol.theta is not None
        replay_ok += same
        if same:
            replay_dtheta = max(replay_dtheta, float(np.abs(sol.theta - th).max()))
    both = np.array([s is Status.OSQP_SOLVED and e == 1 for s, e in zip(o_status, d_exit)], dtype=bool)
    dtheta = np.abs(o_theta - d_theta).max(axis=1)
    gaps = []
    for (_, _, (H, f, *_), _), a, b in zip(solves, o_theta, d_theta):
        Hs = np.array([[H[0, 0], H[0, 1]], [H[0, 1], H[1, 1]]])
        ja, jb = 0.5 * a @ Hs @ a + f @ a, 0.5 * b @ Hs @ b + f @ b
        gaps.append((ja - jb) / max(1.0, abs(jb)))
    gaps = np.array(gaps)
    o_inf = np.array([s in OSQP_INFEASIBLE for s in o_status], dtype=bool)
    d_inf = d_exit == -1
    disagree = [
        {"scenario": s[0], "index": i, "osqp": o_status[i].name, "daqp": DAQP_EXIT.get(int(d_exit[i]), str(d_exit[i]))}
        for i, s in enumerate(solves)
        if o_inf[i] != d_inf[i]
    ]

    def tally(names):
        out_ = {}
        for n in names:
            out_[n] = out_.get(n, 0) + 1
        return out_

    return {
        "instances": len(solves),
        "by_scenario": tally(s[0] for s in solves),
        "by_role": tally(s[1] for s in solves),
        "repeats": repeats,
        "osqp": {
            **_dist(osqp_us),
            "iterations_median": float(np.median(out[:, 1])),
            "status": tally(s.name for s in o_status),
            "repeats_not_reproducing": int(out[:, 4].sum()),
        },
        "daqp": {
            **_dist(daqp_us),
            "iterations_median": float(np.median(out[:, 6])),
            "status": tally(DAQP_EXIT.get(int(e), str(e)) for e in d_exit),
            "repeats_not_reproducing": int(out[:, 9].sum()),
        },
        "ratio_osqp_over_daqp_median": float(np.median(osqp_us / daqp_us)),
        "ratio_osqp_over_daqp_min": float((osqp_us / daqp_us).min()),
        "ratio_osqp_over_daqp_max": float((osqp_us / daqp_us).max()),
        "both_solved": int(both.sum()),
        "max_abs_theta_diff": float(dtheta[both].max()) if both.any() else None,
        "max_rel_objective_gap_osqp_minus_daqp": float(gaps[both].max()) if both.any() else None,
        "min_rel_objective_gap_osqp_minus_daqp": float(gaps[both].min()) if both.any() else None,
        "infeasible_disagreements": len(disagree),
        "infeasible_disagreement_list": disagree,
        "replay_matches_recorded": replay_ok,
        "replay_max_abs_theta_diff": replay_dtheta,
        "per_instance": [
            {
                "scenario": s[0],
                "role": s[1],
                "osqp_us": round(float(a), 3),
                "daqp_us": round(float(b), 3),
                "osqp_iter": int(oi),
                "daqp_iter": int(di),
                "abs_theta_diff": float(d),
                "osqp_repeats_differing": int(r),
            }
            for s, a, b, oi, di, d, r in zip(solves, osqp_us, daqp_us, out[:, 1], out[:, 6], dtheta, out[:, 4])
        ],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50, help="timed solves per instance and solver")
    ap.add_argument(
        "--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS), help="LMT scenario names or files (saturate policy)"
    )
    ap.add_argument("--daqp-src", type=Path, help="daqp's csrc directory (default: the PyPI sdist, downloaded)")
    ap.add_argument(
        "--cache-dir",
        type=Path,
        default=Path(platformdirs.user_cache_dir("robotmpc")) / "benchmarks",
        help="where the daqp sdist is downloaded and unpacked",
    )
    ap.add_argument(
        "--json", type=Path, dest="json_out", help="write the table and the numbers here (robotmpc.table/1)"
    )
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    command = shlex.join(sys.orig_argv if argv is None else ["benchmarks/qp_exact.py", *argv])
    csrc = daqp_sources(args.daqp_src, args.cache_dir)
    runs, library = record(args.scenarios)
    with tempfile.TemporaryDirectory(prefix="qp_exact.") as tmp:
        tmp = Path(tmp)
        solves = write_instances(tmp / "instances.f64", runs, library)
        if not solves:
            raise SystemExit("the scenarios made no QP solve")
        exe = build_harness(tmp, csrc)
        prefixes = [library.entry["functions"][r]["prefix"] for r in library.roles]
        if len(prefixes) != 2:
            raise SystemExit(f"{library.path}: roles {library.roles}, expected compact and full")
        subprocess.run(
            [str(exe), library.path, *prefixes, str(tmp / "instances.f64"), str(tmp / "out.f64"), str(args.repeats)],
            check=True,
        )
        out = np.fromfile(tmp / "out.f64", dtype="<f8").reshape(len(solves), RESULT_FIELDS + 2 * args.repeats)
    res = analyse(solves, out, args.repeats)
    res.update(
        {
            "scenarios": [r["name"] for r in runs],
            "library": library.path,
            "daqp_version": daqp_version(csrc),
            "daqp_src": str(csrc),
            "cflags": list(CFLAGS),
            "compiler": _gcc(),
            "machine": _machine(),
            "command": command,
        }
    )
    o, d = res["osqp"], res["daqp"]
    roles = ", ".join(f"{k} {v}" for k, v in res["by_role"].items())
    per = ", ".join(f"{k} {v}" for k, v in res["by_scenario"].items())
    print(f"LMT (alpha, beta) QP: {res['instances']} first solves from {per} (roles: {roles}); {args.repeats} repeats")
    used = ", ".join(f"{library.entry['functions'][r]['prefix']}solve" for r in res["by_role"])
    print(
        f"embedded OSQP: {library.path}: {used}; warm-started as in the controller (the recorded sequence replayed, "
        "the library's initial state restored where the controller was reset)"
    )
    print(
        f"  replay = recorded Python solves on {res['replay_matches_recorded']}/{res['instances']} (status, "
        f"iterations), max |dtheta| {res['replay_max_abs_theta_diff']:.1e}; repeats differing from the first: "
        f"OSQP {o['repeats_not_reproducing']}, daqp {d['repeats_not_reproducing']}"
    )
    print(f"daqp {res['daqp_version']}: daqp_quadprog one-shot (setup + solve + free), {csrc}")
    print("time per solve [us]: per instance the median over repeats, then over instances")
    print(f"  {'solver':<15} {'median':>8} {'p99':>8} {'max':>8} {'iterations (median)':>21}")
    for name, s in (("embedded OSQP", o), ("daqp", d)):
        print(
            f"  {name:<15} {s['median_us']:>8.2f} {s['p99_us']:>8.2f} {s['max_us']:>8.2f} {s['iterations_median']:>21.0f}"
        )
    print(
        f"paired ratio OSQP / daqp: median {res['ratio_osqp_over_daqp_median']:.2f} "
        f"(min {res['ratio_osqp_over_daqp_min']:.2f}, max {res['ratio_osqp_over_daqp_max']:.2f})"
    )
    both = res["both_solved"]
    if both:
        agree = (
            f"max |theta_osqp - theta_daqp| = {res['max_abs_theta_diff']:.2e}, objective (J_osqp - J_daqp) / "
            f"max(1, |J_daqp|) in [{res['min_rel_objective_gap_osqp_minus_daqp']:.1e}, "
            f"{res['max_rel_objective_gap_osqp_minus_daqp']:.1e}]"
        )
    else:
        agree = "no instance both solved"
    print(f"agreement: both solved on {both}/{res['instances']}: {agree}")
    print(f"  one infeasible and the other not: {res['infeasible_disagreements']}")
    for x in res["infeasible_disagreement_list"]:
        print(f"    {x['scenario']} solve {x['index']}: OSQP {x['osqp']}, daqp {x['daqp']}")
    print(f"  statuses: OSQP {o['status']}; daqp {d['status']}")
    print(f"machine: {res['machine']}; {res['compiler']}, {' '.join(CFLAGS)}")
    print(f"command: {command}")
    if args.json_out:
        rows = [
            [name, f"{s['median_us']:.2f}", f"{s['p99_us']:.2f}", f"{s['max_us']:.2f}", f"{s['iterations_median']:.0f}"]
            for name, s in (("embedded OSQP", o), (f"daqp {res['daqp_version']}", d))
        ]
        notes = [
            f"{res['instances']} first solves from {per}, {args.repeats} repeats each; time per solve: per instance "
            "the median over repeats, then over instances. Paired ratio OSQP / daqp: median "
            f"{res['ratio_osqp_over_daqp_median']:.2f} (min {res['ratio_osqp_over_daqp_min']:.2f}, max "
            f"{res['ratio_osqp_over_daqp_max']:.2f}). Agreement: both solved on {both}/{res['instances']}: {agree}."
        ]
        columns = ["solver", "median [us]", "p99 [us]", "max [us]", "iterations (median)"]
        table = table_record(rerun_command("benchmarks/qp_exact.py", argv), columns, rows, notes, data=res)
        write_text(args.json_out, json.dumps(table, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
