/* furuta_ref.c: brute-force C reference of furuta-jax's closed loop (benchmarks/c_ref.py builds and runs it).
 *
 * The same closed loop as benchmarks/numpy_ref.py and benchmarks/numba_ref.py: the NDO-SMC of the paper
 * (consistent compensation, observer in error coordinates) on the physically consistent Furuta plant whose
 * constants come in (the varied plant of the benchmarks), the paper's sinusoidal disturbances times a
 * per-trajectory switch, IAE / ITAE / ISE / ITSE of phi1 and phi2 accumulated alongside, the status rules
 * of furuta_jax.simulation (divergence / non-finite state freeze a trajectory at its last good state and,
 * with early_exit, stop it; unsettled at the horizon). Two steppers: classic RK4 and the Lawson RK4 step of
 * furuta_jax.solvers.LawsonRK4 (observer propagators H = exp(L dt/2), F = exp(L dt), computed by the Python
 * side, as for numba_ref).
 *
 * Two layouts (the header's `lanes`):
 *   1: one trajectory per OpenMP loop iteration, its state in scalar locals (like numba_ref);
 *   8: eight trajectories per OpenMP iteration, one per element of a SIMD vector (GCC/clang vector
 *      extension; one AVX-512 register), sin/cos/exp/log from glibc's vector math (libmvec) where it
 *      exists; a block stops early once all its eight trajectories had their event. The step is the
 *      same source text for both (the second half of this file, compiled once per number type).
 *
 * C99 + OpenMP (+ the GCC vector extension for lanes = 8):
 *   cc -O3 -march=native -fopenmp -std=c99 furuta_ref.c -o furuta_ref -lmvec -lm
 *   (without glibc's libmvec: add -DFURUTA_NO_MVEC and drop -lmvec; the lanes then call scalar libm)
 *
 * Usage:  furuta_ref IN OUT
 *
 * IN (native-endian binary, what c_ref.py writes):
 *   int64  n, n_steps, solver (0: RK4, 1: Lawson RK4), early_exit (0/1), threads (0: OpenMP default),
 *          n_constants (must be NC = 44), lanes (1 or 8)
 *   double dt (s)
 *   double c[44]   the constants vector of numpy_ref.constants (layout numpy_ref._NAMES)
 *   double H[8], F[8]   Lawson propagators: the two 2 x 2 observer-channel blocks row-major (zeros for RK4)
 *   double z0[n][4]     initial plant states (phi1, phi1dot, phi2, phi2dot) (rad, rad/s)
 *   double enabled[n]   disturbance switch per trajectory (1: on, 0: off)
 * OUT:
 *   int64  status[n]    0 stabilized, 1 diverged, 2 singular (never here), 3 non-finite, 4 unsettled
 *   double metrics[n][8]   IAE, ITAE, ISE, ITSE of phi1, then of phi2
 *   double final_z[n][4]
 * stdout: one line "table_s=<s> compute_s=<s> total_s=<s> threads=<k> lanes=<l> mvec=<0|1>": the wall times
 *   of the disturbance table, of the trajectory loop alone, and of main() from its start to OUT written.
 * Exit status 0, or 2 with one line on stderr for bad input.
 */
#ifndef FURUTA_STEP_BODY /* ======================== first pass: the program ======================== */
#include <float.h>
#include <math.h>
#include <omp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#define NC 44
#define LANES 8
enum { STABILIZED, DIVERGED, SINGULAR, NONFINITE, UNSETTLED };

/* Scalar operations of the step (NaN-propagating clip and max, as np.minimum / np.maximum). */
static inline double abs_1(double v) { return fabs(v); }
static inline double clip_1(double v) { return v > 1.0 ? 1.0 : v < -1.0 ? -1.0 : v; }
static inline double sin_1(double v) { return sin(v); }
static inline double cos_1(double v) { return cos(v); }
static inline double exp_1(double v) { return exp(v); }
static inline double log_1(double v) { return log(v); }
#define MAX(a, b) ((a) >= (b) || (a) != (a) ? (a) : (b))

#if defined(__GNUC__)
#define HAVE_LANES 1
typedef double real8 __attribute__((vector_size(8 * LANES)));
typedef int64_t mask8 __attribute__((vector_size(8 * LANES))); /* comparisons give -1 (true) or 0 per lane */
static const real8 ZERO8 = {0};
static inline real8 sel8(mask8 m, real8 a, real8 b) { return (real8)(((mask8)a & m) | ((mask8)b & ~m)); }
static inline real8 abs_8(real8 v) { return (real8)((mask8)v & ((mask8){0} + INT64_MAX)); } /* clear the sign bit */
static inline real8 clip_8(real8 v) {
    const real8 one = ZERO8 + 1.0;
    return sel8((mask8)(v > one), one, sel8((mask8)(v < -one), -one, v));
}
#if defined(__AVX512F__) && defined(__GLIBC__) && !defined(FURUTA_NO_MVEC)
#define MVEC 1
extern real8 _ZGVeN8v_sin(real8), _ZGVeN8v_cos(real8), _ZGVeN8v_exp(real8), _ZGVeN8v_log(real8); /* libmvec */
static inline real8 sin_8(real8 v) { return _ZGVeN8v_sin(v); }
static inline real8 cos_8(real8 v) { return _ZGVeN8v_cos(v); }
static inline real8 exp_8(real8 v) { return _ZGVeN8v_exp(v); }
static inline real8 log_8(real8 v) { return _ZGVeN8v_log(v); }
#else
#define MVEC 0
#define LANEWISE(name)                                                    \
    static inline real8 name##_8(real8 v) {                               \
        real8 r;                                                          \
        for (int i = 0; i < LANES; i++) r[i] = name(v[i]);                \
        return r;                                                         \
    }
LANEWISE(sin) LANEWISE(cos) LANEWISE(exp) LANEWISE(log)
#endif
#endif

/* The step, compiled once per number type: `real` double (suffix _1) and, with the vector extension,
 * LANES doubles (suffix _8). */
#define FURUTA_STEP_BODY
#define real double
#define S(name) name##_1
#include __FILE__
#undef real
#undef S
#ifdef HAVE_LANES
#define real real8
#define S(name) name##_8
#include __FILE__
#undef real
#undef S
#endif
#undef FURUTA_STEP_BODY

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
        const double u = lawson ? lawson_step_1(c, t, dt, x, q, d, H, F, xn, qn) : rk4_step_1(c, t, dt, x, q, d, xn, qn);
        int finite = isfinite(u);
        for (int i = 0; i < 8; i++) finite = finite && isfinite(xn[i]) && isfinite(qn[i]);
        const int diverged = fabs(xn[2]) > c[39] || fabs(xn[0]) > c[38] || MAX(fabs(xn[1]), fabs(xn[3])) > c[40];
        if (!finite || diverged) {
            if (alive) { st = finite ? DIVERGED : NONFINITE; alive = 0; }
            if (early_exit) break;
            continue;
        }
        if (alive)
            for (int i = 0; i < 8; i++) { x[i] = xn[i]; q[i] = qn[i]; }
    }
    if (alive && !(fabs(x[0]) <= c[41] && fabs(x[2]) <= c[42] && MAX(fabs(x[1]), fabs(x[3])) <= c[43]))
        st = UNSETTLED;
    for (int i = 0; i < 8; i++) metrics[i] = q[i];
    for (int i = 0; i < 4; i++) final_z[i] = x[i];
    return st;
}

#ifdef HAVE_LANES
static inline mask8 finite_8(real8 v) { return (mask8)(abs_8(v) <= ZERO8 + DBL_MAX); } /* false for inf, NaN */
static inline mask8 selm(mask8 m, mask8 a, mask8 b) { return (a & m) | (b & ~m); }

/* nl <= LANES trajectories side by side, one per vector element, the same arithmetic per lane as
 * trajectory(); an event freezes its lane, and with early_exit the block stops once no lane is alive. */
static void lanes_run(const double *c, const double *waves, const double *z0, const double *en, int nl, double dt,
                      int64_t n_steps, int early_exit, int lawson, const double *H, const double *F, int64_t *status,
                      double *metrics, double *final_z) {
    real8 x[8], q[8], xn[8], qn[8], d[6], a1 = ZERO8, a2 = ZERO8;
    mask8 alive = {0}, st = {0};
    for (int i = 0; i < 8; i++) x[i] = q[i] = ZERO8;
    for (int l = 0; l < LANES; l++) {
        const int j = l < nl ? l : 0; /* padding lanes repeat lane 0 and start frozen */
        for (int i = 0; i < 4; i++) x[i][l] = z0[4 * j + i];
        a1[l] = en[j] * c[33]; a2[l] = en[j] * c[34];
        alive[l] = l < nl ? -1 : 0;
    }
    const mask8 diverged_code = (mask8){0} + DIVERGED, nonfinite_code = (mask8){0} + NONFINITE;
    for (int64_t k = 0; k < n_steps; k++) {
        const double t = (double)k * dt, *w = waves + 6 * k;
        for (int j = 0; j < 6; j += 2) { d[j] = a1 * w[j]; d[j + 1] = a2 * w[j + 1]; }
        const real8 u = lawson ? lawson_step_8(c, t, dt, x, q, d, H, F, xn, qn) : rk4_step_8(c, t, dt, x, q, d, xn, qn);
        mask8 finite = finite_8(u);
        for (int i = 0; i < 8; i++) finite &= finite_8(xn[i]) & finite_8(qn[i]);
        const real8 r1 = abs_8(xn[1]), r3 = abs_8(xn[3]);
        const mask8 diverged = (mask8)(abs_8(xn[2]) > ZERO8 + c[39]) | (mask8)(abs_8(xn[0]) > ZERO8 + c[38])
                               | (mask8)(sel8((mask8)(r1 >= r3), r1, r3) > ZERO8 + c[40]);
        const mask8 event = alive & (~finite | diverged), keep = alive & ~event;
        st = selm(event, selm(finite, diverged_code, nonfinite_code), st);
        for (int i = 0; i < 8; i++) { x[i] = sel8(keep, xn[i], x[i]); q[i] = sel8(keep, qn[i], q[i]); }
        alive = keep;
        if (early_exit) {
            int64_t any = 0;
            for (int l = 0; l < LANES; l++) any |= alive[l];
            if (!any) break;
        }
    }
    for (int l = 0; l < nl; l++) {
        int64_t s = st[l];
        if (alive[l] && !(fabs(x[0][l]) <= c[41] && fabs(x[2][l]) <= c[42] && MAX(fabs(x[1][l]), fabs(x[3][l])) <= c[43]))
            s = UNSETTLED;
        status[l] = s;
        for (int i = 0; i < 8; i++) metrics[8 * l + i] = q[i][l];
        for (int i = 0; i < 4; i++) final_z[4 * l + i] = x[i][l];
    }
}
#endif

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
    int64_t hdr[7];
    double dt, c[NC], H[8], F[8];
    if (!read_all(in, hdr, sizeof(int64_t), 7)) return fail("input too short (header)");
    const int64_t n = hdr[0], n_steps = hdr[1];
    if (n < 1 || n_steps < 1) return fail("n and n_steps must be >= 1");
    if (hdr[2] != 0 && hdr[2] != 1) return fail("solver must be 0 (RK4) or 1 (Lawson RK4)");
    if (hdr[5] != NC) return fail("n_constants must be 44 (numpy_ref.N_CONSTANTS)");
#ifdef HAVE_LANES
    if (hdr[6] != 1 && hdr[6] != LANES) return fail("lanes must be 1 or 8");
#else
    if (hdr[6] != 1) return fail("lanes must be 1 (this build has no vector extension)");
#endif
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
    const double t_loop = omp_get_wtime();
    int threads = 1;
#pragma omp parallel
    {
#pragma omp single
        threads = omp_get_num_threads();
        if (hdr[6] == 1) {
#pragma omp for schedule(dynamic, 1)
            for (int64_t i = 0; i < n; i++)
                status[i] = trajectory(c, waves, z0 + 4 * i, en[i], dt, n_steps, early_exit, lawson, H, F,
                                       metrics + 8 * i, final_z + 4 * i);
        }
#ifdef HAVE_LANES
        else {
#pragma omp for schedule(dynamic, 1)
            for (int64_t b = 0; b < (n + LANES - 1) / LANES; b++) {
                const int64_t i = b * LANES;
                lanes_run(c, waves, z0 + 4 * i, en + i, n - i < LANES ? (int)(n - i) : LANES, dt, n_steps, early_exit,
                          lawson, H, F, status + i, metrics + 8 * i, final_z + 4 * i);
            }
        }
#endif
    }
    const double compute = omp_get_wtime() - t_loop, table = t_loop - t0;

    FILE *out = fopen(argv[2], "wb");
    if (!out) return fail("cannot open the output file");
    if (fwrite(status, sizeof(int64_t), n, out) != (size_t)n || fwrite(metrics, sizeof(double), 8 * n, out) != (size_t)(8 * n)
        || fwrite(final_z, sizeof(double), 4 * n, out) != (size_t)(4 * n) || fclose(out) != 0)
        return fail("cannot write the output file");
#ifndef MVEC
#define MVEC 0
#endif
    printf("table_s=%.9f compute_s=%.9f total_s=%.9f threads=%d lanes=%d mvec=%d\n", table, compute,
           omp_get_wtime() - t_main, threads, (int)hdr[6], MVEC);
    return 0;
}

#else /* ================= second pass: the step for the number type `real`, names S(...) ================= */

/* Closed-loop derivative k[8] of y[8] = (plant z0..z3, observer e2, d1hat, e4, d2hat) with external
 * disturbances dc1, dc2; the metric integrands qk[8] at time tt; returns the control u (numpy_ref.rhs). */
static inline real S(deriv)(const double *restrict c, double tt, const real *restrict y, real dc1, real dc2,
                            real *restrict k, real *restrict qk) {
    const real z0 = y[0], z1 = y[1], z2 = y[2], z3 = y[3];
    const real s = c[6] * z0 + c[7] * z1 + c[8] * z2 + c[9] * z3;
    const real sat = S(clip)(s / c[32]);
    const real switching = -c[29] * S(exp)(c[31] * S(log)(S(abs)(s))) * sat - c[30] * s; /* log 0 = -inf gives 0 */
    const real kaz = c[10] * z0 + c[11] * z1 + c[12] * z2 + c[13] * z3;
    const real u = (-kaz + c[7] * y[5] + c[9] * y[7] + switching) / c[14];
    const double m2 = c[0], l1 = c[1], l2 = c[2], J1 = c[3], J2 = c[4], g = c[5];
    const real sn = S(sin)(z2), cs = S(cos)(z2);
    const double b = m2 * l1 * l2, d22 = J2 + m2 * l2 * l2;
    const real h = m2 * l2 * l2 * sn * cs;
    const real d11 = J1 + m2 * (l1 * l1 + l2 * l2 * sn * sn), d12 = b * cs;
    const real r1 = u - 2.0 * h * z1 * z3 + b * sn * z3 * z3, r2 = h * z1 * z1 + m2 * g * l2 * sn;
    const real det = d11 * d22 - d12 * d12;
    const real a1 = (d22 * r1 - d12 * r2) / det + dc1, a3 = (d11 * r2 - d12 * r1) / det + dc2;
    const real nom1 = c[15] * z0 + c[16] * z1 + c[17] * z2 + c[18] * z3 + c[23] * u;
    const real nom3 = c[19] * z0 + c[20] * z1 + c[21] * z2 + c[22] * z3 + c[24] * u;
    k[0] = z1; k[1] = a1; k[2] = z3; k[3] = a3;
    k[4] = nom1 - a1 - c[26] * y[4] - y[5]; k[5] = c[25] * y[4];
    k[6] = nom3 - a3 - c[28] * y[6] - y[7]; k[7] = c[27] * y[6];
    const real ab1 = S(abs)(z0), ab2 = S(abs)(z2), s1 = z0 * z0, s2 = z2 * z2;
    qk[0] = ab1; qk[1] = tt * ab1; qk[2] = s1; qk[3] = tt * s1;
    qk[4] = ab2; qk[5] = tt * ab2; qk[6] = s2; qk[7] = tt * s2;
    return u;
}

/* The Lawson stages' derivative: the closed loop less the observer's linear part L y,
 * L = [[-kz, -1], [kd, 0]] per channel (furuta_jax.observer.observer_matrix). */
static inline real S(nonlinear)(const double *restrict c, double tt, const real *restrict y, real dc1, real dc2,
                                real *restrict k, real *restrict qk) {
    const real u = S(deriv)(c, tt, y, dc1, dc2, k, qk);
    k[4] -= -c[26] * y[4] - y[5]; k[5] -= c[25] * y[4];
    k[6] -= -c[28] * y[6] - y[7]; k[7] -= c[27] * y[6];
    return u;
}

/* out = x with its observer part x[4:8] multiplied by the block-diagonal propagator M (8,). */
static inline void S(block)(const double *restrict M, const real *restrict x, real *restrict out) {
    out[0] = x[0]; out[1] = x[1]; out[2] = x[2]; out[3] = x[3];
    out[4] = M[0] * x[4] + M[1] * x[5]; out[5] = M[2] * x[4] + M[3] * x[5];
    out[6] = M[4] * x[6] + M[5] * x[7]; out[7] = M[6] * x[6] + M[7] * x[7];
}

static inline void S(axpy)(const real *restrict x, double h, const real *restrict k, real *restrict out) {
    for (int i = 0; i < 8; i++) out[i] = x[i] + h * k[i];
}

static inline void S(combine)(const real *restrict x, double h, const real *restrict k1, const real *restrict k2,
                              const real *restrict k3, const real *restrict k4, real *restrict out) {
    for (int i = 0; i < 8; i++) out[i] = x[i] + h * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* One RK4 step of (x, q) from t; d[0..5]: the two disturbances at t, t + dt/2, t + dt. Returns u(t). */
static inline real S(rk4_step)(const double *c, double t, double dt, const real *x, const real *q, const real *d,
                               real *xn, real *qn) {
    real k1[8], k2[8], k3[8], k4[8], q1[8], q2[8], q3[8], q4[8], y[8];
    const double th = t + dt / 2, t1 = t + dt;
    const real u = S(deriv)(c, t, x, d[0], d[1], k1, q1);
    S(axpy)(x, dt / 2, k1, y); S(deriv)(c, th, y, d[2], d[3], k2, q2);
    S(axpy)(x, dt / 2, k2, y); S(deriv)(c, th, y, d[2], d[3], k3, q3);
    S(axpy)(x, dt, k3, y); S(deriv)(c, t1, y, d[4], d[5], k4, q4);
    S(combine)(x, dt / 6, k1, k2, k3, k4, xn);
    S(combine)(q, dt / 6, q1, q2, q3, q4, qn);
    return u;
}

/* One Lawson RK4 step (furuta_jax.solvers.LawsonRK4) with H = exp(L dt/2), F = exp(L dt). */
static inline real S(lawson_step)(const double *c, double t, double dt, const real *x, const real *q, const real *d,
                                  const double *H, const double *F, real *xn, real *qn) {
    real k1[8], k2[8], k3[8], k4[8], q1[8], q2[8], q3[8], q4[8], y[8], hx[8], fx[8], b1[8], b2[8], b3[8];
    const double th = t + dt / 2, t1 = t + dt;
    S(block)(H, x, hx); S(block)(F, x, fx);
    const real u = S(nonlinear)(c, t, x, d[0], d[1], k1, q1);
    S(block)(H, k1, b1); S(axpy)(hx, dt / 2, b1, y); S(nonlinear)(c, th, y, d[2], d[3], k2, q2);
    S(axpy)(hx, dt / 2, k2, y); S(nonlinear)(c, th, y, d[2], d[3], k3, q3);
    S(block)(H, k3, b3); S(axpy)(fx, dt, b3, y); S(nonlinear)(c, t1, y, d[4], d[5], k4, q4);
    S(block)(F, k1, b1); S(block)(H, k2, b2); S(block)(H, k3, b3);
    S(combine)(fx, dt / 6, b1, b2, b3, k4, xn);
    S(combine)(q, dt / 6, q1, q2, q3, q4, qn);
    return u;
}
#endif
