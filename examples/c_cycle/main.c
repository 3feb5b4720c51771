/* LMT's control cycle called from C: the paper's two-link arm, a few cycles on a fixed state.
 *
 * Build and run with `python examples/c_cycle/build.py --run`, which finds the generated
 * header and library and prints the gcc line. Every name of the library carries its
 * prefix (cycle_<hash>); the build line passes it as PFX and the header's name as
 * CYCLE_HEADER, so this file does not change when the hash does.
 */
#include <stdio.h>

#include CYCLE_HEADER /* <prefix>_cycle.h: sizes, structs, return codes, documented */

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define API(name) CAT(PFX, name) /* API(_cycle) is <prefix>_cycle */

enum { NX = API(_nx), NU = API(_nu), N = API(_horizon) };

int main(void) {
    if (NX != 4 || NU != 2) {
        fprintf(stderr, "this example is for the paper's arm (4 states, 2 torques), the library has %d, %d\n", NX, NU);
        return 2;
    }
    /* The settings robotmpc's ControllerConfig() uses: weights, limits, tolerances, input bounds. */
    CAT(PFX, _settings) s = {0};
    s.controller = RMPC_LMT;
    const double q_diag[4] = {1500.0, 20.0, 500.0, 5.0}, pi = 3.141592653589793;
    for (int i = 0; i < NX; ++i) {
        s.Q[i * NX + i] = q_diag[i];
        s.state_bound[i] = i % 2 ? 50.0 : 3.0 * pi; /* |dq| <= 50 rad/s, |q| <= 3 pi rad */
        s.deviation_bound[i] = 2.0 * s.state_bound[i];
    }
    s.R[0] = s.R[NU + 1] = 0.1;
    s.u_max[0] = 90.0; /* N m */
    s.u_max[1] = 15.0;
    s.ml_factor = 1000.0;
    s.riccati_tol = 1e-8;
    s.simplex_tol = 1e-6;
    s.constraint_tol = 1e-6;
    s.torque_bound = 1e4;
    s.model_bound = 1e6;
    s.deadline_us = 1000.0;

    CAT(PFX, _context) * ctx;
    int32_t err = 0;
    if (API(_create)(&s, &ctx, &err) != RMPC_OK) { /* the only allocation */
        fprintf(stderr, "the settings were refused: rmpc_error %d\n", err);
        return 1;
    }
    /* A measured state x [rad, rad/s], its deviation from the plan dx = x - x_N, the last
     * torque and the next N nominal torques U_N (row-major, N x NU) [N m]. */
    double x[NX] = {0.3, 0.0, -0.4, 0.0}, dx[NX] = {0.3, 2.0, 0.3, 2.0}, u_prev[NU] = {35.0, 9.0};
    double U[N * NU];
    for (int i = 0; i < N; ++i) U[i * NU] = 35.0, U[i * NU + 1] = 9.0;

    CAT(PFX, _result) r;
    for (int k = 0; k < 5; ++k) {
        const int code = API(_cycle)(ctx, dx, x, u_prev, U, NULL, &r);
        if (code == RMPC_BAD_INPUT) {
            fprintf(stderr, "cycle %d: argument %d refused (reason %d, element %d)\n", k, r.bad_argument,
                    r.bad_reason, r.bad_index);
            break;
        }
        if (code == RMPC_INTERNAL_ERROR) {
            fprintf(stderr, "cycle %d: no command, rmpc_error %d\n", k, r.error);
            break;
        }
        /* RMPC_OK or RMPC_RECOVERED: r.du is a checked command, r.u = clip(U_N,k + du). */
        printf("cycle %d code %d status %d alpha %.17g beta %.17g du %.17g %.17g\n", k, code, r.status, r.alpha,
               r.beta, r.du[0], r.du[1]);
        u_prev[0] = r.u[0], u_prev[1] = r.u[1]; /* the torque applied over this period */
    }
    API(_destroy)(ctx);
    return 0;
}
