/* Compiled kernels of the MPC step (plain C99, no library but libm), loaded by
 * controller_fmu/kernels.py with ctypes. Each function is the C form of a numpy reference in
 * the same package, which the tests compare it with:
 *
 *   tabulated_terms   TabulatedModel._evaluate (tabulated_model.py): the sixteen configuration
 *                     terms from the Chebyshev patches, the dynamics and their Jacobians;
 *   condense          DaqpCondensedQP's condensing (qp.py): the states eliminated, the dense
 *                     QP's Hessian factorised (H = R'R) and the QP written in DAQP's
 *                     least-distance form;
 *   recover           the plan (inputs, states, slacks) from DAQP's least-distance solution;
 *   linearise_and_condense
 *                     one MPC step up to the solve: tabulated_terms, forward Euler
 *                     (NominalModel.discretize), the stage tremor (controller.stage_tremor)
 *                     and condense, in one call from Python instead of some twenty.
 *
 * Matrices are row-major doubles. The sizes are small (N <= 50 stages, 4 states, 2 inputs and
 * up to 256 BMFLC amplitudes), so straight loops that skip the structural zeros beat calls
 * into BLAS from Python, whose cost is mostly the calls themselves.
 */
#include <math.h>
#include <string.h>

#define NX 4   /* states [q_rud, q_fe, dq_rud, dq_fe] */
#define NU 2   /* inputs [u_rud, u_fe] */
#define NT 16  /* tabulated terms: M (3), g (2), D (3), J_u^T (4), B (4) */
#define MAX_POINTS 64

/* y += a x over n entries (restrict: the compiler vectorises it) */
static void axpy(int n, double a, const double *restrict x, double *restrict y)
{
    for (int j = 0; j < n; j++) y[j] += a * x[j];
}

/* T_k, dT_k/dx and d2T_k/dx2 at value (clamped to the patch as the numpy code does,
 * NaN to the lower edge) for k < n. */
static void chebyshev_basis(double value, double lower, double scale, int n,
                            double *t, double *dt, double *ddt)
{
    double s = (value - lower) * scale - 1.0;
    s = s > -1.0 ? s : -1.0;
    s = s < 1.0 ? s : 1.0;
    t[0] = 1.0; dt[0] = 0.0; ddt[0] = 0.0;
    if (n > 1) { t[1] = s; dt[1] = 1.0; ddt[1] = 0.0; }
    for (int k = 1; k < n - 1; k++) {
        t[k + 1] = 2.0 * s * t[k] - t[k - 1];
        dt[k + 1] = 2.0 * t[k] + 2.0 * s * dt[k] - dt[k - 1];
        ddt[k + 1] = 4.0 * dt[k] + 2.0 * s * ddt[k] - ddt[k - 1];
    }
    for (int k = 0; k < n; k++) { dt[k] *= scale; ddt[k] *= scale * scale; }
}

/* The patch index along one axis: numpy's searchsorted(edges, v) - 1, clamped. */
static int patch_index(const double *edges, int count, double v)
{
    int below = 0;
    while (below < count && edges[below] < v) below++;
    int i = below - 1;
    if (i > count - 2) i = count - 2;
    return i < 0 ? 0 : i;
}

/* The table: [count_x, count_y, points, edges_x (count_x), edges_y (count_y), then per patch
 * (x-major) its coefficients (points, points, NT)]. Writes the derivatives of the sixteen
 * terms at (x, y): d[0] f, d[1] df/dx, d[2] df/dy, d[3] d2f/dx2, d[4] d2f/dxdy, d[5] d2f/dy2. */
static int table_derivatives(const double *table, double x, double y, double d[6][NT])
{
    int cx = (int)table[0], cy = (int)table[1], n = (int)table[2];
    if (n < 1 || n > MAX_POINTS || cx < 2 || cy < 2) return 1;
    const double *ex = table + 3, *ey = ex + cx;
    int i = patch_index(ex, cx, x), j = patch_index(ey, cy, y);
    const double *coef = ey + cy + (size_t)(i * (cy - 1) + j) * n * n * NT;
    double bx[3][MAX_POINTS], by[3][MAX_POINTS];
    chebyshev_basis(x, ex[i], 2.0 / (ex[i + 1] - ex[i]), n, bx[0], bx[1], bx[2]);
    chebyshev_basis(y, ey[j], 2.0 / (ey[j + 1] - ey[j]), n, by[0], by[1], by[2]);
    /* partial[a][b * NT + q] = sum_r bx[a][r] coef[r][b][q] */
    double partial[3][n * NT];
    memset(partial, 0, sizeof partial);
    for (int a = 0; a < 3; a++)
        for (int r = 0; r < n; r++) axpy(n * NT, bx[a][r], coef + (size_t)r * n * NT, partial[a]);
    static const int orders[6][2] = {{0, 0}, {1, 0}, {0, 1}, {2, 0}, {1, 1}, {0, 2}};
    for (int o = 0; o < 6; o++) {
        int a = orders[o][0], b = orders[o][1];
        memset(d[o], 0, NT * sizeof(double));
        for (int c = 0; c < n; c++) axpy(NT, by[b][c], partial[a] + c * NT, d[o]);
    }
    return 0;
}

/* The sixteen terms' indices: M, D symmetric; J_u^T, B row-major. */
static const int M_IDX[2][2] = {{0, 1}, {1, 2}};
static const int D_IDX[2][2] = {{5, 6}, {6, 7}};
static const int J_IDX[2][2] = {{8, 9}, {10, 11}};
static const int B_IDX[2][2] = {{12, 13}, {14, 15}};

/* The tabulated model at state x (4), commands u (2), tremor torques tau (2). ``what``: 0, out =
 * f (4); 1, out = [A (16), B (8), E (8), K (4)] of the continuous linearisation, as
 * TabulatedModel._evaluate; 2, out = the sixteen terms at the angles (TabulatedModel.terms).
 * Returns 0, or 1 for a broken table. */
int tabulated_terms(const double *table, double q0, double q1, double v0, double v1,
                    double u0, double u1, double tau0, double tau1, int what, double *out)
{
    double d[6][NT];
    if (table_derivatives(table, q0, q1, d)) return 1;
    if (what == 2) {
        memcpy(out, d[0], NT * sizeof(double));
        return 0;
    }
    const double *f = d[0];
    const double v[2] = {v0, v1}, u[2] = {u0, u1}, tau[2] = {tau0, tau1}, x[4] = {q0, q1, v0, v1};
    double dM[2][2][2];  /* dM[i][j][k] = dM_ij / dq_k */
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++)
            for (int k = 0; k < 2; k++) dM[i][j][k] = d[1 + k][M_IDX[i][j]];
    double chr[2][2][2];
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++)
            for (int k = 0; k < 2; k++) chr[i][j][k] = 0.5 * (dM[i][j][k] + dM[i][k][j] - dM[j][k][i]);
    double M00 = f[0], M01 = f[1], M11 = f[2];
    double det = M00 * M11 - M01 * M01;
    double Mi[2][2] = {{M11 / det, -M01 / det}, {-M01 / det, M00 / det}};
    double rhs[2], acc[2];
    for (int i = 0; i < 2; i++) {
        double c = 0.0, dv = 0.0, ju = 0.0, bt = 0.0;
        for (int j = 0; j < 2; j++) {
            for (int k = 0; k < 2; k++) c += chr[i][j][k] * v[j] * v[k];
            dv += f[D_IDX[i][j]] * v[j];
            ju += f[J_IDX[i][j]] * u[j];
            bt += f[B_IDX[i][j]] * tau[j];
        }
        rhs[i] = f[3 + i] - dv - c + ju + bt;
    }
    for (int i = 0; i < 2; i++) acc[i] = Mi[i][0] * rhs[0] + Mi[i][1] * rhs[1];
    if (what == 0) {
        out[0] = v0; out[1] = v1; out[2] = acc[0]; out[3] = acc[1];
        return 0;
    }
    /* second derivatives of the terms: sec[k][l] points at d2/dq_k dq_l */
    const double *sec[2][2] = {{d[3], d[4]}, {d[4], d[5]}};
    double ddM[2][2][2][2];
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++)
            for (int k = 0; k < 2; k++)
                for (int l = 0; l < 2; l++) ddM[i][j][k][l] = sec[k][l][M_IDX[i][j]];
    double db[2][4];  /* d b / d [q, q'], b = g - D q' - c + J u + B tau (minus dM/dq q'') */
    for (int i = 0; i < 2; i++) {
        for (int l = 0; l < 2; l++) {
            double s = d[1 + l][3 + i];
            for (int j = 0; j < 2; j++) {
                s -= d[1 + l][D_IDX[i][j]] * v[j];
                for (int k = 0; k < 2; k++)
                    s -= 0.5 * (ddM[i][j][k][l] + ddM[i][k][j][l] - ddM[j][k][i][l]) * v[j] * v[k];
                s += d[1 + l][J_IDX[i][j]] * u[j] + d[1 + l][B_IDX[i][j]] * tau[j];
                s -= dM[i][j][l] * acc[j];
            }
            db[i][l] = s;
        }
        for (int m = 0; m < 2; m++) {
            double s = -f[D_IDX[i][m]];
            for (int k = 0; k < 2; k++) s -= 2.0 * chr[i][m][k] * v[k];
            db[i][2 + m] = s;
        }
    }
    memset(out, 0, 36 * sizeof(double));
    out[2] = out[7] = 1.0;  /* A[0][2] = A[1][3] = 1 */
    for (int i = 0; i < 2; i++) {
        double *A_row = out + 4 * (2 + i), *B_row = out + 16 + 2 * (2 + i), *E_row = out + 24 + 2 * (2 + i);
        for (int c = 0; c < 4; c++) A_row[c] = Mi[i][0] * db[0][c] + Mi[i][1] * db[1][c];
        for (int c = 0; c < 2; c++) {
            B_row[c] = Mi[i][0] * f[J_IDX[0][c]] + Mi[i][1] * f[J_IDX[1][c]];
            E_row[c] = Mi[i][0] * f[B_IDX[0][c]] + Mi[i][1] * f[B_IDX[1][c]];
        }
        double k = acc[i];
        for (int c = 0; c < 4; c++) k -= A_row[c] * x[c];
        for (int c = 0; c < 2; c++) k -= B_row[c] * u[c] + E_row[c] * tau[c];
        out[34 + i] = k;
    }
    return 0;
}

/* The workspace of condense/recover, as pointers to the buffers of DaqpCondensedQP (one
 * array of addresses, set once; see kernels.CondensingKernel for the shapes). */
enum {
    P_A, P_B, P_X0, P_AFFINE, P_REFERENCE, P_PREVIOUS,                  /* inputs of a step */
    P_WEIGHTS, P_COST, P_RATE_HESSIAN, P_RATE_WEIGHTS, P_REGRESSORS,    /* constants */
    P_X_LOWER, P_X_UPPER,
    P_GT, P_C, P_H, P_R, P_RINV, P_ROWS, P_LINEAR, P_LOWER, P_UPPER,   /* results */
    P_Y, P_Z, P_X, P_SLACK,                                             /* recover */
    P_BJ, P_LAMBDA,                                                     /* scratch */
    P_TREMOR, P_BIAS, P_STATE_LOWER, P_STATE_UPPER, P_CONTINUOUS,       /* linearise_and_condense */
    P_LAG, P_LAG_RESPONSE, P_ACTUATOR,                                  /* the actuator lag */
    P_COUNT
};
/* dims: [N, n_phi, has_rate, first_order_hold, has_lag]. With has_lag the wrist is driven by
 * the actuator's mean torque v_k = c_a a_k + c_p p_k + c_u u_k, a_{k+1} = alpha a_k + beta_p p_k
 * + beta_u u_k, p_{k+1} = u_k (controller_fmu/actuator_model.py): p[P_LAG] holds [alpha,
 * beta_p, beta_u, c_a, c_p, c_u], p[P_LAG_RESPONSE] the mean torques m_0..m_{N-1} after a unit
 * command at stage 0 (v = M u + v_free, M Toeplitz with first column m), p[P_ACTUATOR] a_0;
 * p_0 is the previous command. */

/* out = A x (4 x 4 times 4) */
static void apply_A(const double *A, const double *x, double *out)
{
    for (int i = 0; i < NX; i++) out[i] = A[4 * i] * x[0] + A[4 * i + 1] * x[1] + A[4 * i + 2] * x[2] + A[4 * i + 3] * x[3];
}

/* lambda_l = W_l g_l + A' lambda_{l+1} for l = N-1 .. 0 (lambda_N = 0), into lam (N x 4):
 * then sum_l g~_l' W_l g_l = sum_m b~_m' lambda_m for any g~ with g~_l = A g~_{l-1} + b~_l. */
static void backward(const double *A, const double *W, const double *g, int N, double *lam)
{
    double next[NX] = {0.0, 0.0, 0.0, 0.0};
    for (int l = N - 1; l >= 0; l--) {
        double *out = lam + NX * l;
        for (int s = 0; s < NX; s++)
            out[s] = W[NX * l + s] * g[NX * l + s] + A[s] * next[0] + A[4 + s] * next[1] + A[8 + s] * next[2] + A[12 + s] * next[3];
        memcpy(next, out, sizeof next);
    }
}

/* b~_m' lambda_m summed for decision variable i: an input (axis a, stage k) enters at stage k
 * through B[:, a]; an amplitude q at every stage through (B J_m)[:, q]. */
static double input_dot(int i, int N, int nu, int n_phi, const double *B, const double *BJ, const double *lam,
                        const double *lag_response)
{
    double sum = 0.0;
    if (i < nu) {
        int a = i / N, k = i % N;
        if (lag_response) {   /* through the actuator: the command of stage k drives stages k.. by m */
            for (int l = k; l < N; l++) {
                double at = 0.0;
                for (int s = 0; s < NX; s++) at += B[NU * s + a] * lam[NX * l + s];
                sum += lag_response[l - k] * at;
            }
            return sum;
        }
        for (int s = 0; s < NX; s++) sum += B[NU * s + a] * lam[NX * k + s];
        return sum;
    }
    for (int m = 0; m < N; m++)
        for (int s = 0; s < NX; s++) sum += BJ[((size_t)m * NX + s) * n_phi + (i - nu)] * lam[NX * m + s];
    return sum;
}

/* The inputs' block of G'WG (upper triangle of the z order [u_rud,0..N-1, u_fe,0..N-1]) from
 * the columns S_i = A^i B (the first input columns of Gt, stage i) with W = Q at stages 0..N-2
 * and P at stage N-1 (QpSetup.stage_weights): the block of stages j <= k, d = k - j, is
 *     sum_{i<N-1-k} S_{i+d}' Q S_i + S_{N-1-j}' P S_{N-1-k},
 * a prefix sum along each diagonal d, O(N^2) 2 x 2 blocks instead of a backward recursion per
 * column. */
static void input_hessian(const double *Gt, const double *W, int N, int nz, double *H)
{
    const int nx = N * NX;
    const double *Q = W, *P = W + NX * (N - 1);
    const double *S0 = Gt, *S1 = Gt + (size_t)N * nx;   /* S_i[:, a] = Sa + NX i */
    for (int d = 0; d < N; d++) {
        double acc[NU][NU] = {{0.0, 0.0}, {0.0, 0.0}};
        for (int n = 0; n < N - d; n++) {   /* stages k = N-1-n, j = k-d; S_{n+d} against S_n */
            const int k = N - 1 - n, j = k - d;
            const double *l0 = S0 + NX * (n + d), *l1 = S1 + NX * (n + d), *r0 = S0 + NX * n, *r1 = S1 + NX * n;
            double block[NU][NU], step[NU][NU];
            const double *left[NU] = {l0, l1}, *right[NU] = {r0, r1};
            for (int a = 0; a < NU; a++)
                for (int b = 0; b < NU; b++) {
                    double t = 0.0, q = 0.0;
                    for (int s = 0; s < NX; s++) {
                        const double prod = left[a][s] * right[b][s];
                        t += prod * P[s];
                        q += prod * Q[s];
                    }
                    block[a][b] = acc[a][b] + t;
                    step[a][b] = q;
                }
            for (int a = 0; a < NU; a++)
                for (int b = 0; b < NU; b++) acc[a][b] += step[a][b];
            H[(size_t)j * nz + k] = block[0][0];
            H[(size_t)(N + j) * nz + N + k] = block[1][1];
            H[(size_t)j * nz + N + k] = block[0][1];
            if (d) H[(size_t)k * nz + N + j] = block[1][0];
        }
    }
}

/* Condense the QP of one step and write DAQP's least-distance form (see DaqpCondensedQP):
 * with the dynamics x_{k+1} = A x_k + B (u_k + J_k phi) + e'_k, G's columns (stored as the rows
 * of Gt) and c follow forward recursions, H = 2 (G'WG + diag) (+ the rate term) and the
 * linear cost backward ones (``backward``), H = R'R, Rinv = R^-1, and the rows
 * [Rinv (input rows); G Rinv] the forward recursion again, applied to Rinv's rows. Also the
 * linear cost Rinv' f and the bounds of the soft rows. Returns 0, or 1 when H is not positive
 * definite (broken data). */
int condense(double **p, const int *dims)
{
    const int N = dims[0], n_phi = dims[1], has_rate = dims[2], has_lag = dims[4];
    const double *lag = p[P_LAG], *m = has_lag ? p[P_LAG_RESPONSE] : NULL;
    const int nu = N * NU, nz = nu + n_phi, nx = N * NX;
    const double *A = p[P_A], *B = p[P_B], *x0 = p[P_X0], *affine = p[P_AFFINE], *ref = p[P_REFERENCE];
    const double *W = p[P_WEIGHTS], *J = p[P_REGRESSORS];  /* J: (N, NU, n_phi) */
    double *Gt = p[P_GT], *c = p[P_C], *H = p[P_H], *R = p[P_R], *Ri = p[P_RINV], *rows = p[P_ROWS];
    double *linear = p[P_LINEAR], *BJ = p[P_BJ], *lam = p[P_LAMBDA];

    /* c: the free response, c_0 = e_0 + A x0, c_k = A c_{k-1} + e_k, plus with the lag the
     * response B v_free,k to the actuator's torque a_0 and the previous command p_0 */
    double torque[NU] = {0.0, 0.0}, held[NU] = {0.0, 0.0};
    if (has_lag)
        for (int a = 0; a < NU; a++) { torque[a] = p[P_ACTUATOR][a]; held[a] = p[P_PREVIOUS][a]; }
    for (int k = 0; k < N; k++) {
        if (k) apply_A(A, c + NX * (k - 1), c + NX * k);
        else apply_A(A, x0, c);
        for (int s = 0; s < NX; s++) c[NX * k + s] += affine[NX * k + s];
        if (has_lag) {
            double v[NU];
            for (int a = 0; a < NU; a++) {
                v[a] = lag[3] * torque[a] + lag[4] * held[a];
                torque[a] = lag[0] * torque[a] + lag[1] * held[a];
                held[a] = 0.0;
            }
            for (int s = 0; s < NX; s++) c[NX * k + s] += B[NU * s] * v[0] + B[NU * s + 1] * v[1];
        }
    }
    /* G's input columns (axis a, stage j): zero above stage j, then A^{k-j} B[:, a] */
    for (int a = 0; a < NU; a++) {
        double *first = Gt + (size_t)(a * N) * nx;   /* column (a, 0): B[:, a], A B[:, a], ... */
        for (int s = 0; s < NX; s++) first[s] = B[NU * s + a];
        for (int k = 1; k < N; k++) apply_A(A, first + NX * (k - 1), first + NX * k);
        /* through the actuator: the states after a unit command at stage 0 are the wrist's
         * impulse responses weighted by the mean torques m (in place, from the last stage) */
        for (int k = N - 1; k >= 0 && has_lag; k--)
            for (int s = 0; s < NX; s++) {
                double sum = 0.0;
                for (int l = 0; l <= k; l++) sum += m[l] * first[NX * (k - l) + s];
                first[NX * k + s] = sum;
            }
        for (int j = 1; j < N; j++) {
            double *column = Gt + (size_t)(a * N + j) * nx;
            memset(column, 0, (size_t)NX * j * sizeof(double));
            memcpy(column + NX * j, first, (size_t)(nx - NX * j) * sizeof(double));
        }
    }
    /* the amplitudes' columns: B J_k per stage, then x_{k+1} gains sum_{j<=k} A^{k-j} B J_j phi */
    for (int k = 0; k < N && n_phi; k++)
        for (int s = 0; s < NX; s++)
            for (int q = 0; q < n_phi; q++)
                BJ[((size_t)k * NX + s) * n_phi + q] = B[NU * s] * J[(size_t)(k * NU) * n_phi + q]
                                                       + B[NU * s + 1] * J[(size_t)(k * NU + 1) * n_phi + q];
    for (int q = 0; q < n_phi; q++) {
        double *col = Gt + (size_t)(nu + q) * nx;
        for (int k = 0; k < N; k++) {
            if (k) apply_A(A, col + NX * (k - 1), col + NX * k);
            else memset(col, 0, NX * sizeof(double));
            for (int s = 0; s < NX; s++) col[NX * k + s] += BJ[((size_t)k * NX + s) * n_phi + q];
        }
    }
    /* H's upper triangle and the linear cost 2 G'W (c - r): the inputs' block from the
     * Toeplitz structure (``input_hessian``), the amplitudes' columns by backward recursions */
    const double *cost = p[P_COST];
    input_hessian(Gt, W, N, nz, H);
    for (int j = nu; j < nz; j++) {
        backward(A, W, Gt + (size_t)j * nx, N, lam);
        for (int i = 0; i <= j; i++) H[(size_t)i * nz + j] = input_dot(i, N, nu, n_phi, B, BJ, lam, m);
    }
    for (int j = 0; j < nz; j++) H[(size_t)j * nz + j] += cost[j];
    double residual[nx];
    for (int r = 0; r < nx; r++) residual[r] = c[r] - ref[r];
    backward(A, W, residual, N, lam);
    for (int i = 0; i < nz; i++) linear[i] = input_dot(i, N, nu, n_phi, B, BJ, lam, m);
    if (has_rate) {
        const double *rate = p[P_RATE_HESSIAN], *rate_w = p[P_RATE_WEIGHTS], *prev = p[P_PREVIOUS];
        for (int i = 0; i < nu; i++)
            for (int j = i; j < nu; j++) H[(size_t)i * nz + j] += rate[(size_t)i * nu + j];
        linear[0] -= 2.0 * rate_w[0] * prev[0];   /* u_rud,0 */
        linear[N] -= 2.0 * rate_w[1] * prev[1];   /* u_fe,0 */
    }
    /* Cholesky H = R'R, R upper (right-looking, by rows) */
    for (int k = 0; k < nz; k++) {
        double *rk = R + (size_t)k * nz;
        memset(rk, 0, (size_t)k * sizeof(double));
        memcpy(rk + k, H + (size_t)k * nz + k, (size_t)(nz - k) * sizeof(double));
    }
    for (int k = 0; k < nz; k++) {
        double *rk = R + (size_t)k * nz;
        double pivot = rk[k];
        if (!(pivot > 0.0) || !isfinite(pivot)) return 1;
        pivot = sqrt(pivot);
        rk[k] = pivot;
        for (int j = k + 1; j < nz; j++) rk[j] /= pivot;
        for (int i = k + 1; i < nz; i++) axpy(nz - i, -rk[i], rk + i, R + (size_t)i * nz + i);
    }
    /* Rinv = R^-1 (upper), row by row from the last */
    memset(Ri, 0, (size_t)nz * nz * sizeof(double));
    for (int i = nz - 1; i >= 0; i--) {
        const double *ri = R + (size_t)i * nz;
        double *xi = Ri + (size_t)i * nz;
        for (int k = i + 1; k < nz; k++) axpy(nz - k, ri[k], Ri + (size_t)k * nz + k, xi + k);
        double inv = 1.0 / ri[i];
        for (int j = i + 1; j < nz; j++) xi[j] *= -inv;
        xi[i] = inv;
    }
    /* rows: the inputs' rows of Rinv, then G Rinv by the forward recursion on z = Rinv y:
     * block k = A block_{k-1} + B V_k, V_k = Rinv's rows of u_k plus J_k times its rows of phi;
     * with the lag, V_k has the mean torque c_a a_k + c_p u_{k-1} + c_u u_k in place of u_k,
     * with the rows of a_k from their own recursion (a_0 = 0: its value is in c) */
    memcpy(rows, Ri, (size_t)nu * nz * sizeof(double));
    double V[NU][nz], act[NU][has_lag ? nz : 1];
    if (has_lag) memset(act, 0, sizeof act);
    const double *Phi = Ri + (size_t)nu * nz;
    for (int k = 0; k < N; k++) {
        for (int a = 0; a < NU; a++) {
            const double *now = Ri + (size_t)(a * N + k) * nz, *before = k ? now - nz : NULL;
            if (has_lag) {
                for (int j = 0; j < nz; j++) {
                    const double prior = before ? before[j] : 0.0;
                    V[a][j] = lag[3] * act[a][j] + lag[4] * prior + lag[5] * now[j];
                    act[a][j] = lag[0] * act[a][j] + lag[1] * prior + lag[2] * now[j];
                }
            } else {
                memcpy(V[a], now, (size_t)nz * sizeof(double));
            }
            for (int q = 0; q < n_phi; q++)
                axpy(n_phi - q, J[(size_t)(k * NU + a) * n_phi + q], Phi + (size_t)q * nz + nu + q, V[a] + nu + q);
        }
        double *block = rows + (size_t)(nu + NX * k) * nz;
        const double *prior = block - (size_t)NX * nz;
        for (int s = 0; s < NX; s++) {
            double *out = block + (size_t)s * nz;
            const double b0 = B[NU * s], b1 = B[NU * s + 1];
            if (k == 0) {
                for (int j = 0; j < nz; j++) out[j] = b0 * V[0][j] + b1 * V[1][j];
                continue;
            }
            const double a0 = A[4 * s], a1 = A[4 * s + 1], a2 = A[4 * s + 2], a3 = A[4 * s + 3];
            for (int j = 0; j < nz; j++)
                out[j] = a0 * prior[j] + a1 * prior[nz + j] + a2 * prior[2 * nz + j] + a3 * prior[3 * nz + j]
                         + b0 * V[0][j] + b1 * V[1][j];
        }
    }
    /* linear cost of y = R z: Rinv' f */
    double fy[nz];
    memset(fy, 0, sizeof fy);
    for (int i = 0; i < nz; i++) axpy(nz - i, linear[i], Ri + (size_t)i * nz + i, fy + i);
    memcpy(linear, fy, sizeof fy);
    double *lower = p[P_LOWER], *upper = p[P_UPPER];
    const double *xl = p[P_X_LOWER], *xu = p[P_X_UPPER];
    for (int r = 0; r < nx; r++) {
        lower[nu + r] = xl[r] - c[r];
        upper[nu + r] = xu[r] - c[r];
    }
    return 0;
}

/* From DAQP's solution y: z = Rinv y, the states X = (G Rinv) y + c and the slacks (the
 * violations of the soft bounds). */
void recover(double **p, const int *dims)
{
    const int N = dims[0], n_phi = dims[1];
    const int nu = N * NU, nz = nu + n_phi, nx = N * NX;
    const double *Ri = p[P_RINV], *rows = p[P_ROWS] + (size_t)nu * nz, *y = p[P_Y], *c = p[P_C];
    const double *xl = p[P_X_LOWER], *xu = p[P_X_UPPER];
    double *z = p[P_Z], *X = p[P_X], *slack = p[P_SLACK];
    for (int i = 0; i < nz; i++) {
        const double *xi = Ri + (size_t)i * nz;
        double s = 0.0;
        for (int j = i; j < nz; j++) s += xi[j] * y[j];
        z[i] = s;
    }
    for (int r = 0; r < nx; r++) {
        const double *row = rows + (size_t)r * nz;
        double s = c[r];
        for (int j = 0; j < nz; j++) s += row[j] * y[j];
        X[r] = s;
        double over = s - xu[r], under = xl[r] - s, v = over > under ? over : under;
        slack[r] = v > 0.0 ? v : 0.0;
    }
}

/* One MPC step up to the QP solve, in one call: the tabulated model linearised at the state
 * and the last command and discretised by forward Euler (NominalModel.discretize), the tremor
 * torque of each stage (controller.stage_tremor) plus the bias, the affine terms
 * e_k = K + E tau_k, then ``condense``. ``state`` is [x0 (4), u_{-1} (2), h]; x0, u_{-1}
 * and A, B, E, K (continuous, in p[P_CONTINUOUS]) are left in their buffers. Returns 0; 1
 * when H is not positive definite; 2 for a broken table; 3 for a non-finite reference or
 * tremor preview or bias; 4 for a state outside [state_lower, state_upper] or not finite (the
 * caller holds its command and does not solve). */
int linearise_and_condense(double **p, const int *dims, const double *table, const double *state)
{
    const int N = dims[0], first_order = dims[3];
    const double *ref = p[P_REFERENCE], *tremor = p[P_TREMOR], *bias = p[P_BIAS];
    const double *box_lower = p[P_STATE_LOWER], *box_upper = p[P_STATE_UPPER];
    double *A = p[P_A], *B = p[P_B], *x0 = p[P_X0], *previous = p[P_PREVIOUS], *affine = p[P_AFFINE];
    double *lin = p[P_CONTINUOUS];
    double finite = 0.0;   /* 0 * (a non-finite value) is NaN */
    for (int r = 0; r < N * NX; r++) finite += 0.0 * ref[r];
    for (int r = 0; r < N * NU; r++) finite += 0.0 * tremor[r];
    finite += 0.0 * bias[0] + 0.0 * bias[1];
    if (finite != 0.0) return 3;
    for (int s = 0; s < NX; s++) {
        x0[s] = state[s];
        if (!(x0[s] >= box_lower[s] && x0[s] <= box_upper[s])) return 4;
    }
    previous[0] = state[NX];
    previous[1] = state[NX + 1];
    const double h = state[NX + 2];
    if (tabulated_terms(table, x0[0], x0[1], x0[2], x0[3], previous[0], previous[1], 0.0, 0.0, 1, lin)) return 2;
    const double *Ac = lin, *Bc = lin + 16, *Ec = lin + 24, *Kc = lin + 32;
    for (int r = 0; r < NX * NX; r++) A[r] = Ac[r] * h + (r % (NX + 1) == 0 ? 1.0 : 0.0);
    for (int r = 0; r < NX * NU; r++) B[r] = Bc[r] * h;
    double E[NX * NU], K[NX];
    for (int r = 0; r < NX * NU; r++) E[r] = Ec[r] * h;
    for (int r = 0; r < NX; r++) K[r] = Kc[r] * h;
    /* tau_k: the samples t, t + h, .., t + (N-1) h (t extrapolated), or with the first-order
     * hold the mean of each ramp to the next sample */
    for (int k = 0; k < N; k++) {
        double tau[NU];
        for (int a = 0; a < NU; a++) {
            double start = k ? tremor[NU * (k - 1) + a] : (N > 1 ? 2.0 * tremor[a] - tremor[NU + a] : tremor[a]);
            if (first_order) start = (start + tremor[NU * k + a]) * 0.5;
            tau[a] = start + bias[a];
        }
        for (int s = 0; s < NX; s++) affine[NX * k + s] = K[s] + (tau[0] * E[NU * s] + tau[1] * E[NU * s + 1]);
    }
    return condense(p, dims);
}
