/* furuta_ref.c: brute-force C reference of furuta-jax's closed loop (benchmarks/c_ref.py builds and runs it).
 *
 * The same closed loop as benchmarks/numpy_ref.py and benchmarks/numba_ref.py: the NDO-SMC of the paper
 * (consistent compensation, observer in error coordinates) on the physically consistent Furuta plant whose
 * constants come in (the varied plant of the benchmarks), the paper's sinusoidal disturbances times a
 * per-trajectory switch, IAE / ITAE / ISE / ITSE of phi1 and phi2 accumulated alongside, the status rules
 * of furuta_jax.simulation (divergence / non-finite state freeze a trajectory at its last good state and,
 * with early_exit, stop it; unsettled at the horizon). Two steppers: classic RK4 and the Lawson RK4 step of
 * furuta_jax.solvers.LawsonRK4 (observer propagators H = exp(L dt/2), F = exp(L dt), computed by the Python
 * side, as for numba_ref). One trajectory per OpenMP loop iteration, its state in locals.
 *
 * Plain C99 + OpenMP, no other dependency:  cc -O3 -march=native -fopenmp furuta_ref.c -o furuta_ref -lm
 *
 * Usage:  furuta_ref IN OUT
 *
 * IN (native-endian binary, what c_ref.py writes):
 *   int64  n, n_steps, solver (0: RK4, 1: Lawson RK4), early_exit (0/1), threads (0: OpenMP default),
 *          n_constants (must be NC = 44)
 *   double dt (s)
 *   double c[44]   the constants vector of numpy_ref.constants (layout numpy_ref._NAMES)
 *   double H[8], F[8]   Lawson propagators: the two 2 x 2 observer-channel blocks row-major (zeros for RK4)
 *   double z0[n][4]     initial plant states (phi1, phi1dot, phi2, phi2dot) (rad, rad/s)
 *   double enabled[n]   disturbance switch per trajectory (1: on, 0: off)
 * OUT:
 *   int64  status[n]    0 stabilized, 1 diverged, 2 singular (never here), 3 non-finite, 4 unsettled
 *   double metrics[n][8]   IAE, ITAE, ISE, ITSE of phi1, then of phi2
 *   double final_z[n][4]
 * stdout: one line "compute_s=<s> total_s=<s> threads=<k>": the wall time of the trajectory loop alone
 *   (disturbance table included) and of main() from its start to OUT written.
 * Exit status 0, or 2 with one line on stderr for bad input.
 */
#include <math.h>
#include <omp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#define NC 44
enum { STABILIZED, DIVERGED, SINGULAR, NONFINITE, UNSETTLED };

/* Closed-loop derivative k[8] of y[8] = (plant z0..z3, observer e2, d1hat, e4, d2hat) with external
 * disturbances dc1, dc2; the metric integrands qk[8] at time tt; returns the control u (numpy_ref.rhs). */
static inline double deriv(const double *restrict c, double tt, const double *restrict y, double dc1, double dc2,
                           double *restrict k, double *restrict qk) {
    const double z0 = y[0], z1 = y[1], z2 = y[2], z3 = y[3];
    const double s = c[6] * z0 + c[7] * z1 + c[8] * z2 + c[9] * z3;
    const double sat = fmin(fmax(s / c[32], -1.0), 1.0);
    const double switching = -c[29] * exp(c[31] * log(fabs(s))) * sat - c[30] * s; /* log 0 = -inf gives 0 */
    const double kaz = c[10] * z0 + c[11] * z1 + c[12] * z2 + c[13] * z3;
    const double u = (-kaz + c[7] * y[5] + c[9] * y[7] + switching) / c[14];
    const double m2 = c[0], l1 = c[1], l2 = c[2], J1 = c[3], J2 = c[4], g = c[5];
    const double sn = sin(z2), cs = cos(z2);
    const double b = m2 * l1 * l2, h = m2 * l2 * l2 * sn * cs;
    const double d11 = J1 + m2 * (l1 * l1 + l2 * l2 * sn * sn), d12 = b * cs, d22 = J2 + m2 * l2 * l2;
    const double r1 = u - 2.0 * h * z1 * z3 + b * sn * z3 * z3, r2 = h * z1 * z1 + m2 * g * l2 * sn;
    const double det = d11 * d22 - d12 * d12;
    const double a1 = (d22 * r1 - d12 * r2) / det + dc1, a3 = (d11 * r2 - d12 * r1) / det + dc2;
    const double nom1 = c[15] * z0 + c[16] * z1 + c[17] * z2 + c[18] * z3 + c[23] * u;
    const double nom3 = c[19] * z0 + c[20] * z1 + c[21] * z2 + c[22] * z3 + c[24] * u;
    k[0] = z1; k[1] = a1; k[2] = z3; k[3] = a3;
    k[4] = nom1 - a1 - c[26] * y[4] - y[5]; k[5] = c[25] * y[4];
    k[6] = nom3 - a3 - c[28] * y[6] - y[7]; k[7] = c[27] * y[6];
    const double ab1 = fabs(z0), ab2 = fabs(z2), s1 = z0 * z0, s2 = z2 * z2;
    qk[0] = ab1; qk[1] = tt * ab1; qk[2] = s1; qk[3] = tt * s1;
    qk[4] = ab2; qk[5] = tt * ab2; qk[6] = s2; qk[7] = tt * s2;
    return u;
}

/* The Lawson stages' derivative: the closed loop less the observer's linear part L y,
 * L = [[-kz, -1], [kd, 0]] per channel (furuta_jax.observer.observer_matrix). */
static inline double nonlinear(const double *restrict c, double tt, const double *restrict y, double dc1, double dc2,
                               double *restrict k, double *restrict qk) {
    const double u = deriv(c, tt, y, dc1, dc2, k, qk);
    k[4] -= -c[26] * y[4] - y[5]; k[5] -= c[25] * y[4];
    k[6] -= -c[28] * y[6] - y[7]; k[7] -= c[27] * y[6];
    return u;
}

/* out = x with its observer part x[4:8] multiplied by the block-diagonal propagator M (8,). */
static inline void block(const double *restrict M, const double *restrict x, double *restrict out) {
    out[0] = x[0]; out[1] = x[1]; out[2] = x[2]; out[3] = x[3];
    out[4] = M[0] * x[4] + M[1] * x[5]; out[5] = M[2] * x[4] + M[3] * x[5];
    out[6] = M[4] * x[6] + M[5] * x[7]; out[7] = M[6] * x[6] + M[7] * x[7];
}

static inline void axpy(const double *restrict x, double h, const double *restrict k, double *restrict out) {
    for (int i = 0; i < 8; i++) out[i] = x[i] + h * k[i];
}

static inline void combine(const double *restrict x, double h, const double *restrict k1, const double *restrict k2,
                           const double *restrict k3, const double *restrict k4, double *restrict out) {
    for (int i = 0; i < 8; i++) out[i] = x[i] + h * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
}

/* d[0..5]: the two disturbances at t, t + dt/2, t + dt. */
static inline double rk4_step(const double *c, double t, double dt, const double *x, const double *q, const double *d,
                              double *xn, double *qn) {
    double k1[8], k2[8], k3[8], k4[8], q1[8], q2[8], q3[8], q4[8], y[8];
    const double th = t + dt / 2, t1 = t + dt;
    const double u = deriv(c, t, x, d[0], d[1], k1, q1);
    axpy(x, dt / 2, k1, y); deriv(c, th, y, d[2], d[3], k2, q2);
    axpy(x, dt / 2, k2, y); deriv(c, th, y, d[2], d[3], k3, q3);
    axpy(x, dt, k3, y); deriv(c, t1, y, d[4], d[5], k4, q4);
    combine(x, dt / 6, k1, k2, k3, k4, xn);
    combine(q, dt / 6, q1, q2, q3, q4, qn);
    return u;
}

static inline double lawson_step(const double *c, double t, double dt, const double *x, const double *q,
                                 const double *d, const double *H, const double *F, double *xn, double *qn) {
    double k1[8], k2[8], k3[8], k4[8], q1[8], q2[8], q3[8], q4[8], y[8], hx[8], fx[8], b1[8], b2[8], b3[8];
    const double th = t + dt / 2, t1 = t + dt;
    block(H, x, hx); block(F, x, fx);
    const double u = nonlinear(c, t, x, d[0], d[1], k1, q1);
    block(H, k1, b1); axpy(hx, dt / 2, b1, y); nonlinear(c, th, y, d[2], d[3], k2, q2);
    axpy(hx, dt / 2, k2, y); nonlinear(c, th, y, d[2], d[3], k3, q3);
    block(H, k3, b3); axpy(fx, dt, b3, y); nonlinear(c, t1, y, d[4], d[5], k4, q4);
    block(F, k1, b1); block(H, k2, b2); block(H, k3, b3);
    combine(fx, dt / 6, b1, b2, b3, k4, xn);
    combine(q, dt / 6, q1, q2, q3, q4, qn);
    return u;
}

static inline int all_finite(const double *v) {
    for (int i = 0; i < 8; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* One trajectory; waves: sin(omega t + phase) at t, t + dt/2, t + dt of every step, (n_steps, 3, 2). */
static int64_t trajectory(const double *c, const double *waves, const double *z0, double en, double dt,
                          int64_t n_steps, int early_exit, int lawson, const double *H, const double *F,
                          double *metrics, double *final_z) {
    const double a1 = en * c[33], a2 = en * c[34];
    double x[8] = {z0[0], z0[1], z0[2], z0[3], 0, 0, 0, 0}, q[8] = {0}, xn[8], qn[8], d[6];
    int alive = 1;
    int64_t st = STABILIZED;
    for (int64_t k = 0; k < n_steps; k++) {
        const double t = (double)k * dt, *w = waves + 6 * k;
        for (int j = 0; j < 6; j += 2) { d[j] = a1 * w[j]; d[j + 1] = a2 * w[j + 1]; }
        const double u = lawson ? lawson_step(c, t, dt, x, q, d, H, F, xn, qn) : rk4_step(c, t, dt, x, q, d, xn, qn);
        const int finite = isfinite(u) && all_finite(xn) && all_finite(qn);
        const int diverged = fabs(xn[2]) > c[39] || fabs(xn[0]) > c[38] || fmax(fabs(xn[1]), fabs(xn[3])) > c[40];
        if (!finite || diverged) {
            if (alive) { st = finite ? DIVERGED : NONFINITE; alive = 0; }
            if (early_exit) break;
            continue;
        }
        if (alive)
            for (int i = 0; i < 8; i++) { x[i] = xn[i]; q[i] = qn[i]; }
    }
    if (alive && !(fabs(x[0]) <= c[41] && fabs(x[2]) <= c[42] && fmax(fabs(x[1]), fabs(x[3])) <= c[43]))
        st = UNSETTLED;
    for (int i = 0; i < 8; i++) metrics[i] = q[i];
    for (int i = 0; i < 4; i++) final_z[i] = x[i];
    return st;
}

static int fail(const char *msg) {
    fprintf(stderr, "furuta_ref: %s\n", msg);
    return 2;
}

static int read_all(FILE *f, void *p, size_t size, size_t n) { return fread(p, size, n, f) == n; }

int main(int argc, char **argv) {
    const double t_main = omp_get_wtime();
    if (argc != 3) return fail("usage: furuta_ref IN OUT (layout at the top of furuta_ref.c)");
    FILE *in = fopen(argv[1], "rb");
    if (!in) return fail("cannot open the input file");
    int64_t hdr[6];
    double dt, c[NC], H[8], F[8];
    if (!read_all(in, hdr, sizeof(int64_t), 6)) return fail("input too short (header)");
    const int64_t n = hdr[0], n_steps = hdr[1];
    if (n < 1 || n_steps < 1) return fail("n and n_steps must be >= 1");
    if (hdr[2] != 0 && hdr[2] != 1) return fail("solver must be 0 (RK4) or 1 (Lawson RK4)");
    if (hdr[5] != NC) return fail("n_constants must be 44 (numpy_ref.N_CONSTANTS)");
    if (!read_all(in, &dt, sizeof dt, 1) || !read_all(in, c, sizeof(double), NC) || !read_all(in, H, sizeof(double), 8)
        || !read_all(in, F, sizeof(double), 8))
        return fail("input too short (dt, constants, propagators)");
    if (!(dt > 0 && isfinite(dt))) return fail("dt must be finite and > 0");
    double *z0 = malloc(sizeof(double) * 4 * n), *en = malloc(sizeof(double) * n);
    double *waves = malloc(sizeof(double) * 6 * n_steps);
    double *metrics = malloc(sizeof(double) * 8 * n), *final_z = malloc(sizeof(double) * 4 * n);
    int64_t *status = malloc(sizeof(int64_t) * n);
    if (!z0 || !en || !waves || !metrics || !final_z || !status) return fail("out of memory");
    if (!read_all(in, z0, sizeof(double), 4 * n) || !read_all(in, en, sizeof(double), n))
        return fail("input too short (initial states, switches)");
    fclose(in);
    if (hdr[4] > 0) omp_set_num_threads((int)hdr[4]);
    const int early_exit = hdr[3] != 0, lawson = hdr[2] == 1;

    const double t0 = omp_get_wtime();
    /* The sines depend on t only: one table shared by all trajectories (numpy_ref.disturbance_table). */
#pragma omp parallel for schedule(static)
    for (int64_t k = 0; k < n_steps; k++) {
        const double t = (double)k * dt, times[3] = {t, t + dt / 2, t + dt};
        for (int j = 0; j < 3; j++) {
            waves[6 * k + 2 * j] = sin(c[35] * times[j] + c[36]);
            waves[6 * k + 2 * j + 1] = sin(c[35] * times[j] + c[37]);
        }
    }
    int threads = 1;
#pragma omp parallel
    {
#pragma omp single
        threads = omp_get_num_threads();
#pragma omp for schedule(dynamic, 1)
        for (int64_t i = 0; i < n; i++)
            status[i] = trajectory(c, waves, z0 + 4 * i, en[i], dt, n_steps, early_exit, lawson, H, F,
                                   metrics + 8 * i, final_z + 4 * i);
    }
    const double compute = omp_get_wtime() - t0;

    FILE *out = fopen(argv[2], "wb");
    if (!out) return fail("cannot open the output file");
    if (fwrite(status, sizeof(int64_t), n, out) != (size_t)n || fwrite(metrics, sizeof(double), 8 * n, out) != (size_t)(8 * n)
        || fwrite(final_z, sizeof(double), 4 * n, out) != (size_t)(4 * n) || fclose(out) != 0)
        return fail("cannot write the output file");
    printf("compute_s=%.9f total_s=%.9f threads=%d\n", compute, omp_get_wtime() - t_main, threads);
    return 0;
}
