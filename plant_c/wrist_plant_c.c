/*
 * WristPlantC: the forearm-wrist plant as a C source FMU (FMI 2.0 co-simulation), the
 * non-Python counterpart of WristPlant.fmu with the same variables.
 *
 * Model (the rigid-body equations of wrist_model.hand on the kinematics of
 * wrist_model.wrist_kinematics; W the wrist base frame, E the distal frame, both axes
 * through one joint centre). The state is q = [q_rud, q_fe] = [dev, flex], the ZYX Euler
 * angles of the hand's rotation R_WE = Rz(dev) Ry(sup) Rx(flex), and their rates:
 *
 *     M(q) q'' = B(q) tau - c(q, q') - D(q) q' + tau_g(q) + tau_stop(q, q')
 *
 * wrist_kinematics = "split" (the default, the authors' wrist: the rotation divided evenly
 * between two z-x joint pairs): the induced supination sup(dev, flex) is the root of
 * g = (1 + w) y - x z near -dev*flex/4 for the quaternion (w, x, y, z) of R_WE (the square
 * root of R_WE has no ZYX pitch), found by Newton's method; its gradient and Hessian follow
 * from the implicit function theorem. "serial": RUD about z of W, then FE about the rotated
 * x axis, sup = 0. The hand's angular velocity in W is J q' with
 * J = [e_z, Rz e_y, Rz Ry e_x] [[1, 0], grad sup, [0, 1]]; M = J_b^T K J_b with
 * J_b = R_WE^T J and K the hand inertia about the joint centre (in E); c the Christoffel
 * terms of M (analytic dM/dq); tau_g the gravity torque of the hand's centre of mass;
 * B = [[1, -sin sup], [-sin sup, 1]] maps the body torques (RUD about the base z axis, FE
 * about the hand's x axis; the identity on the serial wrist); D = diag(d_rud, d_fe)
 * + d_sup grad sup grad sup^T the viscous damping of the three Euler rates; tau_stop the
 * soft end stops, a spring-damper beyond each stop, on the split wrist acting on the joint
 * pair's angles p (R_WE = (Rz(p0) Rx(p1))^2) at half the stop angles with four times the
 * stiffness and damping, as the Exudyn plant applies them (mapped by (dp/dq)^T).
 * tau = tau_exo + tau_user + tau_tremor, the tremor torque held over a step (tremor_hold =
 * "zero_order") or ramped with dtau_tremor (tremor_hold = "first_order"; each internal step
 * at its midpoint value). A communication step is ceil(h / internal_step) RK4 steps of
 * equal length. The hand presets (mass, centre of mass, inertia, wrist base frame) come
 * from wrist_model.hand through the generated header wrist_plant_c_presets.h.
 *
 * Standard behaviour: the outputs are values at the current communication point (no
 * direct feedthrough); a bad parameter is an fmi2Error at exitInitializationMode and a
 * non-finite input an fmi2Error at its setReal, each with a message; FMU state functions
 * are not supported and return fmi2Error.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "wrist_plant_c_presets.h"

/* plain C99 (no POSIX or compiler extensions: M_PI, strdup), so that any host's tool that
 * compiles source FMUs builds it */
#define PI 3.14159265358979323846

enum {
    VR_TAU_EXO_RUD, VR_TAU_EXO_FE, VR_TAU_TREMOR_RUD, VR_TAU_TREMOR_FE, VR_TAU_USER_RUD,
    VR_TAU_USER_FE, VR_DTAU_TREMOR_RUD, VR_DTAU_TREMOR_FE,
    VR_Q_RUD, VR_Q_FE, VR_DQ_RUD, VR_DQ_FE, VR_Q_SUP,
    VR_MASS_SCALE, VR_DAMPING_RUD, VR_DAMPING_FE, VR_Q0_RUD, VR_Q0_FE, VR_DQ0_RUD, VR_DQ0_FE,
    VR_INTERNAL_STEP, VR_GRAVITY_X, VR_GRAVITY_Y, VR_GRAVITY_Z, VR_STOP_RUD_LOWER,
    VR_STOP_RUD_UPPER, VR_STOP_FE_LOWER, VR_STOP_FE_UPPER, VR_STOP_STIFFNESS, VR_STOP_DAMPING,
    VR_DAMPING_SUP, N_REALS
};
enum { VB_END_STOPS, N_BOOLEANS };
enum { VS_HAND_PRESET, VS_TREMOR_HOLD, VS_WRIST_KINEMATICS, N_STRINGS };
#define N_INPUTS 8   /* value references 0..7 are the inputs, 8..12 the outputs */
#define FIRST_PARAMETER VR_MASS_SCALE

typedef enum { INSTANTIATED, INITIALIZING, STEPPING, FAILED } Phase;

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    int logging;
    Phase phase;
    double r[N_REALS];
    fmi2Boolean b[N_BOOLEANS];
    char s[N_STRINGS][32];
    /* derived at exitInitializationMode */
    double K[3][3], com[3], mg_W[3];
    int first_hold, split;
    double t0, h_last;
    long long k;             /* steps of h_last since t_base */
    double t_base, time;
} Plant;

static void logf_(Plant *p, fmi2Status status, const char *category, const char *format, ...) {
    char text[512];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    if (p->cb.logger == NULL || (status < fmi2Warning && !p->logging)) return;
    /* hand over the text as data: escape '%' (the host reads the message as a format) */
    char escaped[2 * sizeof text];
    size_t j = 0;
    for (size_t i = 0; text[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    p->cb.logger(p->cb.componentEnvironment, p->name, status, category, escaped);
}

#define FAIL(p, ...) (logf_((p), fmi2Error, "logStatusError", __VA_ARGS__), fmi2Error)

/* --- dynamics ---------------------------------------------------------------------------- */

typedef struct { double sup, grad[2], hess[2][2]; } Supination;

/* The quaternion of a rotation by angle about axis (0 x, 1 y, 2 z), and its first and
 * second derivatives with respect to the angle. */
static void axis_quaternions(double angle, int axis, double q[3][4]) {
    double c = cos(0.5 * angle), s = sin(0.5 * angle);
    memset(q, 0, 12 * sizeof(double));
    q[0][0] = c;
    q[0][1 + axis] = s;
    q[1][0] = -0.5 * s;
    q[1][1 + axis] = 0.5 * c;
    for (int i = 0; i < 4; i++) q[2][i] = -0.25 * q[0][i];
}

static void qmul(const double a[4], const double b[4], double out[4]) {
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

/* Root of the split constraint in sup near -dev*flex/4 (Newton's method). */
static double solve_supination(double dev, double flex) {
    double cd = cos(0.5 * dev), sd = sin(0.5 * dev), cf = cos(0.5 * flex), sf = sin(0.5 * flex);
    double sup = -0.25 * dev * flex;
    for (int it = 0; it < 20; it++) {
        double cs = cos(0.5 * sup), ss = sin(0.5 * sup);
        double w = cd * cs * cf + sd * ss * sf, x = cd * cs * sf - sd * ss * cf;
        double y = cd * ss * cf + sd * cs * sf, z = sd * cs * cf - cd * ss * sf;
        double dw = 0.5 * (-cd * ss * cf + sd * cs * sf), dx = 0.5 * (-cd * ss * sf - sd * cs * cf);
        double dy = 0.5 * (cd * cs * cf - sd * ss * sf), dz = 0.5 * (-sd * ss * cf - cd * cs * sf);
        double step = ((1.0 + w) * y - x * z) / (dw * y + (1.0 + w) * dy - dx * z - x * dz);
        sup -= step;
        if (fabs(step) <= 1e-16 + 1e-15 * fabs(sup)) break;
    }
    return sup;
}

/* sup(dev, flex), its gradient and Hessian (the implicit function theorem on
 * g(dev, sup, flex) = 0 with g's analytic derivatives). */
static void supination_derivatives(double dev, double flex, Supination *out) {
    double sup = solve_supination(dev, flex);
    double f[3][3][4];  /* per angle (dev about z, sup about y, flex about x): value, d, d2 */
    axis_quaternions(dev, 2, f[0]);
    axis_quaternions(sup, 1, f[1]);
    axis_quaternions(flex, 0, f[2]);
    /* Q[i][j][k]: d^(i+j+k) q / d dev^i d sup^j d flex^k, for orders up to two in total */
    double Q[3][3][3][4], tmp[4];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j + i < 3; j++)
            for (int k = 0; i + j + k < 3; k++) {
                qmul(f[0][i], f[1][j], tmp);
                qmul(tmp, f[2][k], Q[i][j][k]);
            }
    static const int unit[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    const double *q0 = Q[0][0][0];
    double g[3], h[3][3];
    for (int a = 0; a < 3; a++) {
        const double *qa = Q[unit[a][0]][unit[a][1]][unit[a][2]];
        g[a] = qa[0] * q0[2] + (1.0 + q0[0]) * qa[2] - qa[1] * q0[3] - q0[1] * qa[3];
        for (int b = a; b < 3; b++) {
            const double *qb = Q[unit[b][0]][unit[b][1]][unit[b][2]];
            const double *qab = Q[unit[a][0] + unit[b][0]][unit[a][1] + unit[b][1]][unit[a][2] + unit[b][2]];
            h[a][b] = h[b][a] = qab[0] * q0[2] + qa[0] * qb[2] + qb[0] * qa[2] + (1.0 + q0[0]) * qab[2]
                              - qab[1] * q0[3] - qa[1] * qb[3] - qb[1] * qa[3] - q0[1] * qab[3];
        }
    }
    static const int free_[2] = {0, 2};
    out->sup = sup;
    for (int a = 0; a < 2; a++) out->grad[a] = -g[free_[a]] / g[1];
    for (int a = 0; a < 2; a++)
        for (int b = 0; b < 2; b++) {
            int i = free_[a], j = free_[b];
            out->hess[a][b] = -(h[i][j] + h[i][1] * out->grad[b] + h[1][j] * out->grad[a]
                                + h[1][1] * out->grad[a] * out->grad[b]) / g[1];
        }
}

/* The split wrist's joint-pair angles p (R_WE = (Rz(p0) Rx(p1))^2) and dp/dq (2x2) at the
 * Euler angles q, through the principal square root of R_WE's quaternion. */
static void half_angles(double dev, double flex, double sup, double p[2], double dp_dq[2][2]) {
    double f[3][3][4], tmp[4], q[4];
    axis_quaternions(dev, 2, f[0]);
    axis_quaternions(sup, 1, f[1]);
    axis_quaternions(flex, 0, f[2]);
    qmul(f[0][0], f[1][0], tmp);
    qmul(tmp, f[2][0], q);
    double n = sqrt((1.0 + q[0]) * (1.0 + q[0]) + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    double w = (1.0 + q[0]) / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
    p[0] = atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
    p[1] = atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
    /* the hand's angular velocity per unit p': (I + S) [e_z, Rz(p0) e_x], S = Rz(p0) Rx(p1) */
    double ca = cos(p[0]), sa = sin(p[0]), cb = cos(p[1]), sb = sin(p[1]);
    double S[3][3] = {{ca, -sa * cb, sa * sb}, {sa, ca * cb, -ca * sb}, {0.0, sb, cb}};
    double axes[3][2] = {{0.0, ca}, {0.0, sa}, {1.0, 0.0}};
    double Wp[3][2];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 2; k++) {
            Wp[i][k] = axes[i][k];
            for (int j = 0; j < 3; j++) Wp[i][k] += S[i][j] * axes[j][k];
        }
    /* Euler rates per unit p': in Rz(dev)'s frame omega = (flex' cos sup, sup', dev' - flex' sin sup) */
    double cd = cos(dev), sd = sin(dev), Phi[2][2];
    for (int k = 0; k < 2; k++) {
        double local0 = cd * Wp[0][k] + sd * Wp[1][k], local2 = Wp[2][k];
        double flex_rate = local0 / cos(sup);
        Phi[0][k] = local2 + flex_rate * sin(sup);
        Phi[1][k] = flex_rate;
    }
    double det = Phi[0][0] * Phi[1][1] - Phi[0][1] * Phi[1][0];
    dp_dq[0][0] = Phi[1][1] / det;
    dp_dq[0][1] = -Phi[0][1] / det;
    dp_dq[1][0] = -Phi[1][0] / det;
    dp_dq[1][1] = Phi[0][0] / det;
}

static void end_stop_torques(const Plant *p, const double x[4], double sup, double b[2]) {
    const double lower[2] = {p->r[VR_STOP_RUD_LOWER], p->r[VR_STOP_FE_LOWER]};
    const double upper[2] = {p->r[VR_STOP_RUD_UPPER], p->r[VR_STOP_FE_UPPER]};
    double k = p->r[VR_STOP_STIFFNESS], d = p->r[VR_STOP_DAMPING];
    if (!p->split) {
        for (int i = 0; i < 2; i++) {
            double q = x[i], over = q > upper[i] ? q - upper[i] : (q < lower[i] ? q - lower[i] : 0.0);
            if (over != 0.0) b[i] -= k * over + d * x[2 + i];
        }
        return;
    }
    double angle[2], J[2][2];
    half_angles(x[0], x[1], sup, angle, J);
    double force[2] = {0.0, 0.0};
    for (int i = 0; i < 2; i++) {
        double a = angle[i], lo = 0.5 * lower[i], hi = 0.5 * upper[i];
        double over = a > hi ? a - hi : (a < lo ? a - lo : 0.0);
        if (over != 0.0) {
            double rate = J[i][0] * x[2] + J[i][1] * x[3];
            force[i] = -4.0 * (k * over + d * rate);
        }
    }
    for (int j = 0; j < 2; j++) b[j] += J[0][j] * force[0] + J[1][j] * force[1];
}

static void derivatives(const Plant *p, const double x[4], const double tau[2], double dx[4], double *sup_out) {
    const double (*K)[3] = p->K;
    double dev = x[0], flex = x[1], dq[2] = {x[2], x[3]};
    Supination s = {0.0, {0.0, 0.0}, {{0.0, 0.0}, {0.0, 0.0}}};
    if (p->split) supination_derivatives(dev, flex, &s);
    double cd = cos(dev), sd = sin(dev), cs = cos(s.sup), ss = sin(s.sup), cf = cos(flex), sf = sin(flex);
    /* the Euler rates' axes in W (columns e_z, Rz e_y, Rz Ry e_x) and their derivatives */
    double E[3][3] = {{0.0, -sd, cd * cs}, {0.0, cd, sd * cs}, {1.0, 0.0, -ss}};
    double E_dev[3][3] = {{0.0, -cd, -sd * cs}, {0.0, -sd, cd * cs}, {0.0, 0.0, 0.0}};
    double E_sup[3][3] = {{0.0, 0.0, -cd * ss}, {0.0, 0.0, -sd * ss}, {0.0, 0.0, -cs}};
    double T[3][2] = {{1.0, 0.0}, {s.grad[0], s.grad[1]}, {0.0, 1.0}};
    double J[3][2], dJ[2][3][2];
    for (int i = 0; i < 3; i++)
        for (int c = 0; c < 2; c++) {
            J[i][c] = E[i][0] * T[0][c] + E[i][1] * T[1][c] + E[i][2] * T[2][c];
            for (int k = 0; k < 2; k++) {
                double v = 0.0;
                for (int j = 0; j < 3; j++) v += (E_sup[i][j] * s.grad[k] + (k == 0 ? E_dev[i][j] : 0.0)) * T[j][c];
                dJ[k][i][c] = v + E[i][1] * s.hess[c][k];   /* dT_k has only its row 1: hess[:, k] */
            }
        }
    /* R_WE = Rz(dev) Ry(sup) Rx(flex) */
    double R[3][3] = {
        {cd * cs, cd * ss * sf - sd * cf, cd * ss * cf + sd * sf},
        {sd * cs, sd * ss * sf + cd * cf, sd * ss * cf - cd * sf},
        {-ss, cs * sf, cs * cf}};
    /* J_b = R^T J; dJ_b_k = R^T (dJ_k - [J_k]x J) */
    double Jb[3][2], dJb[2][3][2];
    for (int k = 0; k < 2; k++) {
        double wx = J[0][k], wy = J[1][k], wz = J[2][k];
        double Wx[3][3] = {{0.0, -wz, wy}, {wz, 0.0, -wx}, {-wy, wx, 0.0}};
        double A[3][2];
        for (int i = 0; i < 3; i++)
            for (int c = 0; c < 2; c++)
                A[i][c] = dJ[k][i][c] - (Wx[i][0] * J[0][c] + Wx[i][1] * J[1][c] + Wx[i][2] * J[2][c]);
        for (int i = 0; i < 3; i++)
            for (int c = 0; c < 2; c++) {
                dJb[k][i][c] = R[0][i] * A[0][c] + R[1][i] * A[1][c] + R[2][i] * A[2][c];
                if (k == 0) Jb[i][c] = R[0][i] * J[0][c] + R[1][i] * J[1][c] + R[2][i] * J[2][c];
            }
    }
    double KJb[3][2], M[2][2], dM[2][2][2];   /* dM[k][i][j] = dM_ij / dq_k */
    for (int i = 0; i < 3; i++)
        for (int c = 0; c < 2; c++) KJb[i][c] = K[i][0] * Jb[0][c] + K[i][1] * Jb[1][c] + K[i][2] * Jb[2][c];
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++) {
            M[i][j] = Jb[0][i] * KJb[0][j] + Jb[1][i] * KJb[1][j] + Jb[2][i] * KJb[2][j];
            for (int k = 0; k < 2; k++) {  /* dJb^T K Jb + Jb^T K dJb (K symmetric) */
                double v = 0.0;
                for (int m = 0; m < 3; m++) v += dJb[k][m][i] * KJb[m][j] + KJb[m][i] * dJb[k][m][j];
                dM[k][i][j] = v;
            }
        }
    /* Christoffel terms: c_i = sum_jk (dM_ij/dq_k - 0.5 dM_jk/dq_i) dq_j dq_k */
    double c[2];
    for (int i = 0; i < 2; i++) {
        c[i] = 0.0;
        for (int j = 0; j < 2; j++)
            for (int k = 0; k < 2; k++)
                c[i] += 0.5 * (dM[k][i][j] + dM[j][i][k] - dM[i][j][k]) * dq[j] * dq[k];
    }
    /* gravity: (J_i x r) . m g, all in W */
    double com[3] = {p->com[0], p->com[1], p->com[2]}, r[3], tg[2];
    for (int i = 0; i < 3; i++) r[i] = R[i][0] * com[0] + R[i][1] * com[1] + R[i][2] * com[2];
    for (int k = 0; k < 2; k++) {
        double v0 = J[1][k] * r[2] - J[2][k] * r[1], v1 = J[2][k] * r[0] - J[0][k] * r[2],
               v2 = J[0][k] * r[1] - J[1][k] * r[0];
        tg[k] = v0 * p->mg_W[0] + v1 * p->mg_W[1] + v2 * p->mg_W[2];
    }
    double sin_sup = sin(s.sup), d_sup = p->r[VR_DAMPING_SUP] * (s.grad[0] * dq[0] + s.grad[1] * dq[1]);
    double b[2] = {
        tau[0] - sin_sup * tau[1] - p->r[VR_DAMPING_RUD] * dq[0] - d_sup * s.grad[0] - c[0] + tg[0],
        tau[1] - sin_sup * tau[0] - p->r[VR_DAMPING_FE] * dq[1] - d_sup * s.grad[1] - c[1] + tg[1]};
    if (p->b[VB_END_STOPS]) end_stop_torques(p, x, s.sup, b);
    double det = M[0][0] * M[1][1] - M[0][1] * M[1][0];
    dx[0] = dq[0];
    dx[1] = dq[1];
    dx[2] = (M[1][1] * b[0] - M[0][1] * b[1]) / det;
    dx[3] = (-M[1][0] * b[0] + M[0][0] * b[1]) / det;
    if (sup_out != NULL) *sup_out = s.sup;
}

static void rk4(const Plant *p, double x[4], const double tau[2], double dt) {
    double k1[4], k2[4], k3[4], k4[4], y[4];
    derivatives(p, x, tau, k1, NULL);
    for (int i = 0; i < 4; i++) y[i] = x[i] + 0.5 * dt * k1[i];
    derivatives(p, y, tau, k2, NULL);
    for (int i = 0; i < 4; i++) y[i] = x[i] + 0.5 * dt * k2[i];
    derivatives(p, y, tau, k3, NULL);
    for (int i = 0; i < 4; i++) y[i] = x[i] + dt * k3[i];
    derivatives(p, y, tau, k4, NULL);
    for (int i = 0; i < 4; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static void integrate(Plant *p, double h) {
    double *r = p->r;
    double x[4] = {r[VR_Q_RUD], r[VR_Q_FE], r[VR_DQ_RUD], r[VR_DQ_FE]};
    int n = (int)ceil(h / r[VR_INTERNAL_STEP] - 1e-9);
    if (n < 1) n = 1;
    double dt = h / n;
    double wrist[2] = {r[VR_TAU_TREMOR_RUD] + r[VR_TAU_USER_RUD], r[VR_TAU_TREMOR_FE] + r[VR_TAU_USER_FE]};
    double ramp[2] = {r[VR_DTAU_TREMOR_RUD], r[VR_DTAU_TREMOR_FE]};
    int ramped = p->first_hold && (ramp[0] != 0.0 || ramp[1] != 0.0);
    for (int j = 0; j < n; j++) {
        double at = ramped ? (j + 0.5) * dt : 0.0;
        double tau[2] = {wrist[0] + at * ramp[0] + r[VR_TAU_EXO_RUD], wrist[1] + at * ramp[1] + r[VR_TAU_EXO_FE]};
        rk4(p, x, tau, dt);
    }
    r[VR_Q_RUD] = x[0];
    r[VR_Q_FE] = x[1];
    r[VR_DQ_RUD] = x[2];
    r[VR_DQ_FE] = x[3];
    r[VR_Q_SUP] = p->split ? solve_supination(x[0], x[1]) : 0.0;
}

/* --- parameters ---------------------------------------------------------------------------- */

static void set_defaults(Plant *p) {
    memcpy(p->r, WRIST_PLANT_C_REAL_STARTS, sizeof p->r);
    p->b[VB_END_STOPS] = WRIST_PLANT_C_END_STOPS_START;
    snprintf(p->s[VS_HAND_PRESET], sizeof p->s[0], "%s", WRIST_PLANT_C_PRESETS[0].name);
    snprintf(p->s[VS_TREMOR_HOLD], sizeof p->s[0], "zero_order");
    snprintf(p->s[VS_WRIST_KINEMATICS], sizeof p->s[0], "split");
}

static fmi2Status check_range(Plant *p, const char *name, double value, double low, double high, int low_open) {
    if (!isfinite(value) || value > high || value < low || (low_open && value == low)) {
        char text[200];
        snprintf(text, sizeof text, "%s must be in %s%g, %g] (SI units), got %g", name, low_open ? "(" : "[", low,
                 high, value);
        logf_(p, fmi2Error, "logStatusError", "%s", text);
        return fmi2Error;
    }
    return fmi2OK;
}

static fmi2Status derive(Plant *p) {
    double *r = p->r;
    fmi2Status status = fmi2OK;
    const WristPlantPreset *preset = NULL;
    for (int i = 0; i < WRIST_PLANT_C_N_PRESETS; i++)
        if (strcmp(p->s[VS_HAND_PRESET], WRIST_PLANT_C_PRESETS[i].name) == 0) preset = &WRIST_PLANT_C_PRESETS[i];
    if (preset == NULL) {
        logf_(p, fmi2Error, "logStatusError", "hand_preset must be one of %s, got '%s'", WRIST_PLANT_C_PRESET_NAMES,
              p->s[VS_HAND_PRESET]);
        status = fmi2Error;
    }
    if (strcmp(p->s[VS_TREMOR_HOLD], "zero_order") != 0 && strcmp(p->s[VS_TREMOR_HOLD], "first_order") != 0) {
        logf_(p, fmi2Error, "logStatusError", "tremor_hold must be one of zero_order, first_order, got '%s'", p->s[VS_TREMOR_HOLD]);
        status = fmi2Error;
    }
    if (strcmp(p->s[VS_WRIST_KINEMATICS], "split") != 0 && strcmp(p->s[VS_WRIST_KINEMATICS], "serial") != 0) {
        logf_(p, fmi2Error, "logStatusError", "wrist_kinematics must be one of split, serial, got '%s'",
              p->s[VS_WRIST_KINEMATICS]);
        status = fmi2Error;
    }
    struct { const char *name; int vr; double low, high; int low_open; } ranges[] = {
        {"mass_scale", VR_MASS_SCALE, 0.0, 10.0, 1}, {"damping_rud", VR_DAMPING_RUD, 0.0, 10.0, 0},
        {"damping_fe", VR_DAMPING_FE, 0.0, 10.0, 0}, {"damping_sup", VR_DAMPING_SUP, 0.0, 10.0, 0}, {"dq0_rud", VR_DQ0_RUD, -50.0, 50.0, 0},
        {"dq0_fe", VR_DQ0_FE, -50.0, 50.0, 0}, {"internal_step", VR_INTERNAL_STEP, 0.0, 1e-3, 1},
        {"gravity_x", VR_GRAVITY_X, -100.0, 100.0, 0}, {"gravity_y", VR_GRAVITY_Y, -100.0, 100.0, 0},
        {"gravity_z", VR_GRAVITY_Z, -100.0, 100.0, 0}, {"stop_rud_lower", VR_STOP_RUD_LOWER, -PI, 0.0, 0},
        {"stop_rud_upper", VR_STOP_RUD_UPPER, 0.0, PI, 0}, {"stop_fe_lower", VR_STOP_FE_LOWER, -PI, 0.0, 0},
        {"stop_fe_upper", VR_STOP_FE_UPPER, 0.0, PI, 0}, {"stop_stiffness", VR_STOP_STIFFNESS, 0.0, 1e4, 1},
        {"stop_damping", VR_STOP_DAMPING, 0.0, 100.0, 0},
        {"q0_rud", VR_Q0_RUD, r[VR_STOP_RUD_LOWER], r[VR_STOP_RUD_UPPER], 0},
        {"q0_fe", VR_Q0_FE, r[VR_STOP_FE_LOWER], r[VR_STOP_FE_UPPER], 0},
    };
    for (size_t i = 0; i < sizeof ranges / sizeof ranges[0]; i++)
        if (check_range(p, ranges[i].name, r[ranges[i].vr], ranges[i].low, ranges[i].high, ranges[i].low_open))
            status = fmi2Error;
    if (status != fmi2OK) return status;
    double m = preset->mass * r[VR_MASS_SCALE];
    const double *c = preset->com_E;
    double cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
    for (int i = 0; i < 3; i++) {
        p->com[i] = c[i];
        for (int j = 0; j < 3; j++)  /* inertia about the joint centre (parallel axes) */
            p->K[i][j] = preset->inertia_E[i][j] * r[VR_MASS_SCALE] + m * ((i == j ? cc : 0.0) - c[i] * c[j]);
    }
    double g[3] = {r[VR_GRAVITY_X], r[VR_GRAVITY_Y], r[VR_GRAVITY_Z]};
    for (int i = 0; i < 3; i++)   /* m R_FW^T g */
        p->mg_W[i] = m * (preset->R_FW[0][i] * g[0] + preset->R_FW[1][i] * g[1] + preset->R_FW[2][i] * g[2]);
    p->first_hold = strcmp(p->s[VS_TREMOR_HOLD], "first_order") == 0;
    p->split = strcmp(p->s[VS_WRIST_KINEMATICS], "split") == 0;
    r[VR_Q_RUD] = r[VR_Q0_RUD];
    r[VR_Q_FE] = r[VR_Q0_FE];
    r[VR_DQ_RUD] = r[VR_DQ0_RUD];
    r[VR_DQ_FE] = r[VR_DQ0_FE];
    r[VR_Q_SUP] = p->split ? solve_supination(r[VR_Q0_RUD], r[VR_Q0_FE]) : 0.0;
    return fmi2OK;
}

/* --- FMI 2.0 ------------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) return NULL;
    Plant tmp = {.cb = *functions, .name = (char *)(instanceName ? instanceName : "")};
    if (fmuType != fmi2CoSimulation || fmuGUID == NULL || strcmp(fmuGUID, WRIST_PLANT_C_GUID) != 0) {
        logf_(&tmp, fmi2Error, "logStatusError", "WristPlantC is a co-simulation FMU with GUID %s, got %s",
              WRIST_PLANT_C_GUID, fmuGUID ? fmuGUID : "(null)");
        return NULL;
    }
    Plant *p = (Plant *)calloc(1, sizeof(Plant));
    if (p == NULL) return NULL;
    p->cb = *functions;
    size_t length = strlen(tmp.name) + 1;
    p->name = (char *)malloc(length);
    if (p->name == NULL) {
        free(p);
        return NULL;
    }
    memcpy(p->name, tmp.name, length);
    p->logging = loggingOn;
    p->phase = INSTANTIATED;
    set_defaults(p);
    return p;
}

void fmi2FreeInstance(fmi2Component c) {
    Plant *p = (Plant *)c;
    if (p == NULL) return;
    free(p->name);
    free(p);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    (void)n;
    (void)categories;
    ((Plant *)c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    Plant *p = (Plant *)c;
    p->t0 = p->time = p->t_base = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ((Plant *)c)->phase = INITIALIZING;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Plant *p = (Plant *)c;
    if (derive(p) != fmi2OK) {
        p->phase = FAILED;
        return fmi2Error;
    }
    p->phase = STEPPING;
    p->h_last = 0.0;
    p->k = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Plant *p = (Plant *)c;
    p->phase = INSTANTIATED;
    set_defaults(p);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Plant *p = (Plant *)c;
    if (p->phase == INITIALIZING && derive(p) != fmi2OK) return fmi2Error;  /* initial outputs */
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS) return FAIL(p, "no Real variable with value reference %u", vr[i]);
        value[i] = p->r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Plant *p = (Plant *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS || (vr[i] >= N_INPUTS && vr[i] < FIRST_PARAMETER))
            return FAIL(p, "value reference %u is not a Real input or parameter", vr[i]);
        if (vr[i] >= FIRST_PARAMETER && p->phase == STEPPING)
            return FAIL(p, "parameters are fixed after initialisation (value reference %u)", vr[i]);
        if (!isfinite(value[i])) return FAIL(p, "input %u must be a finite number, got %g", vr[i], value[i]);
        p->r[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)value;
    return nvr ? FAIL((Plant *)c, "no Integer variable (value reference %u)", vr[0]) : fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)value;
    return nvr ? FAIL((Plant *)c, "no Integer variable (value reference %u)", vr[0]) : fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Plant *p = (Plant *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_BOOLEANS) return FAIL(p, "no Boolean variable with value reference %u", vr[i]);
        value[i] = p->b[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Plant *p = (Plant *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_BOOLEANS) return FAIL(p, "no Boolean variable with value reference %u", vr[i]);
        if (p->phase == STEPPING) return FAIL(p, "parameters are fixed after initialisation (value reference %u)", vr[i]);
        p->b[vr[i]] = value[i] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Plant *p = (Plant *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_STRINGS) return FAIL(p, "no String variable with value reference %u", vr[i]);
        value[i] = p->s[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Plant *p = (Plant *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_STRINGS) return FAIL(p, "no String variable with value reference %u", vr[i]);
        if (p->phase == STEPPING) return FAIL(p, "parameters are fixed after initialisation (value reference %u)", vr[i]);
        if (value[i] == NULL || strlen(value[i]) >= sizeof p->s[0])
            return FAIL(p, "%s must be a name of at most 31 characters",
                        vr[i] == VS_HAND_PRESET ? "hand_preset" : vr[i] == VS_TREMOR_HOLD ? "tremor_hold"
                                                                                          : "wrist_kinematics");
        snprintf(p->s[vr[i]], sizeof p->s[0], "%s", value[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    Plant *p = (Plant *)c;
    if (p->phase != STEPPING) return FAIL(p, "doStep before exitInitializationMode or after an error (t = %g s)", t);
    if (!(h > 0.0) || !isfinite(h)) return FAIL(p, "communicationStepSize must be a finite number > 0 s, got %g", h);
    if (fabs(t - p->time) > 1e-9 * fmax(1.0, fabs(t)))
        return FAIL(p, "currentCommunicationPoint must equal the plant time %.9g s (no jumps), got %.9g s", p->time, t);
    if (h != p->h_last) {  /* integer step counter for each run of equal steps */
        p->t_base = p->time;
        p->k = 0;
        p->h_last = h;
    }
    integrate(p, h);
    p->k += 1;
    p->time = p->t_base + (double)p->k * h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return FAIL((Plant *)c, "fmi2CancelStep is not supported (doStep is synchronous)");
}

static fmi2Status unsupported(fmi2Component c, const char *function) {
    return FAIL((Plant *)c, "%s is not supported by this FMU", function);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return unsupported(c, "fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n;
    return unsupported(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)s; (void)b; (void)n;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[]) {
    (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Plant *p = (Plant *)c;
    if (s == fmi2LastSuccessfulTime) {
        *value = p->time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus (other than fmi2LastSuccessfulTime)");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
