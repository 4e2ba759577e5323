/*
 * Condensed QP of an OCP with one input per stage and squared-hinge soft constraints.
 *
 *   min  sum_{k<n} [ 1/2 dx_k' diag(qd) dx_k + q_k' dx_k + 1/2 r_k du_k^2 + s_k du_k
 *                    + sum_i 1/2 w_i min(0, e_ki + C_ki dx_k)^2 ]
 *   s.t. dx_{k+1} = A_k dx_k + b_k du_k + f_k,   dx_0 given,   lb_k <= du_k <= ub_k.
 *
 * This is the QP of the traction-control RTI (rti_step.c) with its slip slacks
 * eliminated: minimising W eps^2 over eps >= 0, eps >= -(e + C dx) gives eps =
 * max(0, -(e + C dx)), so each soft slip row of (24) becomes the hinge term above and
 * the decision vector is the n torque steps alone.
 *
 * Condensing (cqp_condense, in the preparation): the states are eliminated with
 * dx_k = Phi_k dx_0 + Gam_k du + h_k, which gives the dense n x n Hessian H, the gradient
 * g0 + M dx_0, and each soft row as a0 + P dx_0 + c' du. None of it depends on dx_0.
 *
 * Solving (cqp_solve, in the feedback): the objective is convex, piecewise quadratic
 * and once differentiable; it is minimised over the box by a projected Newton method
 * (Bertsekas 1982) with the generalised Hessian H + sum_{active rows} w c c' on the
 * variables that are not held at a bound, a Cholesky factorisation, and an Armijo line
 * search along the projected path. Once the active rows and bounds no longer change,
 * the Newton step is exact, so it ends after a few iterations at the QP's solution to
 * round-off, warm or cold.
 *
 * The inputs are column-major; inside, Gam and the Cholesky factor are kept row by row
 * (contiguous inner loops). Dimensions are set at run time.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct cqp {
    int n, nx, ng, nrow;     /* nrow = n * ng soft rows, row i = k * ng + j */
    int with_x0;             /* condensed with the dx_0 terms (M, P) */
    double *qd, *w;          /* state weights (nx), row weights (ng) */
    double *phi, *gam, *h, *phi2, *gam2, *h2;   /* propagation work; gam: nx rows of n */
    double *H, *g0, *M;      /* condensed cost: H (n x n), g0 (n), M (n x nx) */
    double *c, *p, *a0;      /* soft rows: c (n per row, nonzero below its stage), P (nx per row) */
    double *s;               /* s_k kept apart from g0: the feedback may change it */
    /* solve work */
    double *a, *g, *du, *grad, *dir, *trial, *hs, *row_val, *trial_rows, *inv_diag, *cf;
    int *free_idx;
} cqp_t;

void cqp_free(cqp_t *q) {
    if (!q) return;
    double *arrays[] = {q->qd, q->w, q->phi, q->gam, q->h, q->phi2, q->gam2, q->h2, q->H,
                        q->g0, q->M, q->c, q->p, q->a0, q->s, q->a, q->g, q->du,
                        q->grad, q->dir, q->trial, q->hs, q->row_val, q->trial_rows,
                        q->inv_diag, q->cf};
    for (size_t i = 0; i < sizeof(arrays) / sizeof(arrays[0]); ++i) free(arrays[i]);
    free(q->free_idx);
    free(q);
}

static double *zeros(size_t count, int *ok) {
    double *v = calloc(count > 0 ? count : 1, sizeof(double));
    if (!v) *ok = 0;
    return v;
}

/* qd: state weights (nx); w: soft-row weights (ng). NULL on allocation failure. */
cqp_t *cqp_create(int n, int nx, int ng, const double *qd, const double *w) {
    cqp_t *q = calloc(1, sizeof(cqp_t));
    if (!q) return NULL;
    int ok = 1;
    q->n = n; q->nx = nx; q->ng = ng; q->nrow = n * ng;
    size_t sn = n, sx = nx, sr = q->nrow;
    q->qd = zeros(sx, &ok); q->w = zeros(ng, &ok);
    q->phi = zeros(sx * sx, &ok); q->phi2 = zeros(sx * sx, &ok);
    q->gam = zeros(sx * sn, &ok); q->gam2 = zeros(sx * sn, &ok);
    q->h = zeros(sx, &ok); q->h2 = zeros(sx, &ok);
    q->H = zeros(sn * sn, &ok); q->g0 = zeros(sn, &ok); q->M = zeros(sn * sx, &ok);
    q->c = zeros(sr * sn, &ok); q->p = zeros(sr * sx, &ok); q->a0 = zeros(sr, &ok);
    q->s = zeros(sn, &ok);
    q->a = zeros(sr, &ok); q->g = zeros(sn, &ok); q->du = zeros(sn, &ok);
    q->grad = zeros(sn, &ok); q->dir = zeros(sn, &ok); q->trial = zeros(sn, &ok);
    q->hs = zeros(sn * sn, &ok); q->row_val = zeros(sr, &ok);
    q->trial_rows = zeros(sr, &ok); q->inv_diag = zeros(sn, &ok); q->cf = zeros(sn, &ok);
    q->free_idx = calloc(sn > 0 ? sn : 1, sizeof(int));
    if (!ok || !q->free_idx) { cqp_free(q); return NULL; }
    memcpy(q->qd, qd, sx * sizeof(double));
    memcpy(q->w, w, ng * sizeof(double));
    return q;
}

/* y[0..len) += a x[0..len) */
static void axpy(int len, double a, const double *x, double *y) {
    for (int j = 0; j < len; ++j) y[j] += a * x[j];
}

/* four partial sums: a sum in one accumulator waits on each addition's latency */
static double dot(int len, const double *x, const double *y) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int j = 0;
    for (; j + 4 <= len; j += 4) {
        s0 += x[j] * y[j];
        s1 += x[j + 1] * y[j + 1];
        s2 += x[j + 2] * y[j + 2];
        s3 += x[j + 3] * y[j + 3];
    }
    for (; j < len; ++j) s0 += x[j] * y[j];
    return (s0 + s1) + (s2 + s3);
}

/* Condense. A: n blocks nx x nx; b, f, qv: n blocks of nx; r, s: n; e: n blocks of ng;
 * C: n blocks ng x nx. Gam is kept as nx rows of n (row i: state i's response to each
 * du_j, nonzero for j < k at stage k), so every update is a contiguous axpy, and the
 * structural zeros of A_k and C_k are skipped. with_x0 = 0 leaves out the terms in dx_0
 * (Phi, M, P: about 40 % of the work) for a feedback that will have dx_0 = 0, as when
 * the linearisation starts at the state itself; cqp_solve then refuses any other dx_0. */
void cqp_condense(cqp_t *q, const double *A, const double *b, const double *f,
                  const double *qv, const double *r, const double *s, const double *e,
                  const double *C, int with_x0) {
    int n = q->n, nx = q->nx, ng = q->ng;
    q->with_x0 = with_x0;
    double *H = q->H, *M = q->M;
    memset(H, 0, (size_t)n * n * sizeof(double));
    memset(q->g0, 0, (size_t)n * sizeof(double));
    memset(M, 0, (size_t)n * nx * sizeof(double));
    memset(q->c, 0, (size_t)q->nrow * n * sizeof(double));
    memset(q->phi, 0, (size_t)nx * nx * sizeof(double));
    memset(q->h, 0, (size_t)nx * sizeof(double));
    for (int i = 0; i < nx; ++i) q->phi[i * nx + i] = 1.0;
    for (int k = 0; k < n; ++k) {
        const double *gam = q->gam;  /* rows i * n, first k entries valid */
        for (int i = 0; i < nx && k > 0; ++i) {  /* stage 0's cost does not depend on du */
            double wq = q->qd[i], lin = wq * q->h[i] + qv[k * nx + i];
            const double *gi = gam + (size_t)i * n;
            if (lin != 0.0) axpy(k, lin, gi, q->g0);
            if (wq == 0.0) continue;
            /* H += wq gi gi' (upper triangle, column j holds rows 0..j) */
            for (int j = 0; j < k; ++j)
                if (gi[j] != 0.0) axpy(j + 1, wq * gi[j], gi, H + (size_t)j * n);
            for (int m = 0; m < nx && with_x0; ++m) {
                double coef = wq * q->phi[m * nx + i];
                if (coef != 0.0) axpy(k, coef, gi, M + (size_t)m * n);
            }
        }
        const double *Ck = C + (size_t)k * ng * nx;
        for (int i = 0; i < ng; ++i) {
            int row = k * ng + i;
            double *crow = q->c + (size_t)row * n, *prow = q->p + (size_t)row * nx;
            double a0 = e[k * ng + i];
            for (int m = 0; m < nx; ++m) {
                double cm = Ck[m * ng + i];
                if (cm == 0.0) continue;
                a0 += cm * q->h[m];
                axpy(k, cm, gam + (size_t)m * n, crow);
            }
            q->a0[row] = a0;
            for (int l = 0; l < nx && with_x0; ++l) {
                double v = 0.0;
                for (int m = 0; m < nx; ++m) v += Ck[m * ng + i] * q->phi[l * nx + m];
                prow[l] = v;
            }
        }
        /* propagate: Gam <- A Gam + b e_k', Phi <- A Phi, h <- A h + f */
        const double *Ak = A + (size_t)k * nx * nx;
        double *gam2 = q->gam2;
        for (int i = 0; i < nx; ++i) {
            double *g2 = gam2 + (size_t)i * n;
            memset(g2, 0, (size_t)k * sizeof(double));
            for (int m = 0; m < nx; ++m) {
                double aim = Ak[m * nx + i];
                if (aim != 0.0) axpy(k, aim, gam + (size_t)m * n, g2);
            }
            g2[k] = b[k * nx + i];
        }
        for (int l = 0; l < nx && with_x0; ++l)
            for (int i = 0; i < nx; ++i) {
                double v = 0.0;
                for (int m = 0; m < nx; ++m) v += Ak[m * nx + i] * q->phi[l * nx + m];
                q->phi2[l * nx + i] = v;
            }
        for (int i = 0; i < nx; ++i) {
            double v = f[k * nx + i];
            for (int m = 0; m < nx; ++m) v += Ak[m * nx + i] * q->h[m];
            q->h2[i] = v;
        }
        double *t;
        t = q->gam; q->gam = q->gam2; q->gam2 = t;
        t = q->phi; q->phi = q->phi2; q->phi2 = t;
        t = q->h; q->h = q->h2; q->h2 = t;
    }
    for (int j = 0; j < n; ++j) {
        H[j * n + j] += r[j];
        for (int l = j + 1; l < n; ++l) H[j * n + l] = H[l * n + j];  /* lower from upper */
        q->s[j] = s[j];
    }
}

/* The input gradient s_k (the driver's request may change it after the condensing). */
void cqp_set_s(cqp_t *q, int k, double value) { q->s[k] = value; }

/* soft rows' values a + c' du; row i of stage k depends on du_0..du_{k-1} */
static void row_values(const cqp_t *q, const double *du, double *out) {
    int n = q->n, ng = q->ng;
    for (int row = 0; row < q->nrow; ++row) {
        int k = row / ng;
        out[row] = q->a[row] + dot(k, q->c + (size_t)row * n, du);
    }
}

static double objective(const cqp_t *q, const double *du, double *vals) {
    int n = q->n;
    double f = 0.0;
    for (int j = 0; j < n; ++j)  /* H is symmetric: its column j is its row j */
        f += du[j] * (0.5 * dot(n, q->H + (size_t)j * n, du) + q->g[j]);
    row_values(q, du, vals);
    for (int row = 0; row < q->nrow; ++row)
        if (vals[row] < 0.0) f += 0.5 * q->w[row % q->ng] * vals[row] * vals[row];
    return f;
}

/* In-place Cholesky of the m x m matrix held row by row (lower triangle: row i, columns
 * 0..i); inv_diag receives 1 / L_ii. Returns 0 if the matrix is not positive definite. */
static int cholesky(double *L, int m, double *inv_diag) {
    for (int i = 0; i < m; ++i) {
        double *li = L + (size_t)i * m;
        for (int j = 0; j < i; ++j)
            li[j] = (li[j] - dot(j, li, L + (size_t)j * m)) * inv_diag[j];
        double d = li[i] - dot(i, li, li);
        if (!(d > 0.0) || !isfinite(d)) return 0;
        li[i] = sqrt(d);
        inv_diag[i] = 1.0 / li[i];
    }
    return 1;
}

static void cholesky_solve(const double *L, int m, const double *inv_diag, double *x) {
    for (int i = 0; i < m; ++i)
        x[i] = (x[i] - dot(i, L + (size_t)i * m, x)) * inv_diag[i];
    for (int i = m - 1; i >= 0; --i) {
        x[i] *= inv_diag[i];
        axpy(i, -x[i], L + (size_t)i * m, x);
    }
}

#define EPS_ACTIVE 1e-6  /* Bertsekas' epsilon of the active set (scaled du); 1e-3 measured worse */

static double clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* Solve for dx0 (nx) within lb <= du <= ub (n each), starting from du = 0 projected.
 * du (n) receives the solution. info: [status, iterations, projected-gradient norm].
 * Status 0 converged, 1 iteration limit, 2 Hessian not positive definite, 3 line search
 * failed, 4 not finite, 5 dx0 != 0 after a condensing without the dx_0 terms. */
int cqp_solve(cqp_t *q, const double *dx0, const double *lb, const double *ub,
              int iter_max, double tol, double *du_out, double *info) {
    int n = q->n, nx = q->nx, ng = q->ng;
    if (!q->with_x0) {
        for (int m = 0; m < nx; ++m)
            if (dx0[m] != 0.0) { info[0] = 5; info[1] = 0; info[2] = NAN; return 5; }
    }
    int nx0 = q->with_x0 ? nx : 0;  /* dx_0 terms to add */
    for (int row = 0; row < q->nrow; ++row) {
        double v = q->a0[row];
        const double *prow = q->p + (size_t)row * nx;
        for (int m = 0; m < nx0; ++m) v += prow[m] * dx0[m];
        q->a[row] = v;
    }
    double gmax = 0.0;
    for (int j = 0; j < n; ++j) {
        double v = q->g0[j] + q->s[j];
        for (int m = 0; m < nx0; ++m) v += q->M[m * n + j] * dx0[m];
        q->g[j] = v;
        if (fabs(v) > gmax) gmax = fabs(v);
        q->du[j] = clamp(0.0, lb[j], ub[j]);
    }
    double scale = 1.0 + gmax;
    double f = objective(q, q->du, q->row_val);
    int status = 1, iter = 0;
    double res = INFINITY;
    for (iter = 0; iter <= iter_max; ++iter) {
        /* gradient at du (row_val holds the rows' values at du) */
        for (int j = 0; j < n; ++j) q->grad[j] = q->g[j] + dot(n, q->H + (size_t)j * n, q->du);
        for (int row = 0; row < q->nrow; ++row) {
            double v = q->row_val[row];
            if (v >= 0.0) continue;
            int k = row / ng;
            double wv = q->w[row % ng] * v;
            axpy(k, wv, q->c + (size_t)row * n, q->grad);
        }
        /* projected gradient, and the bounds held (Bertsekas' epsilon-active set) */
        res = 0.0;
        for (int j = 0; j < n; ++j) {
            double pg = q->du[j] - clamp(q->du[j] - q->grad[j], lb[j], ub[j]);
            if (fabs(pg) > res) res = fabs(pg);
        }
        if (!isfinite(res)) { status = 4; break; }
        if (res <= tol * scale) { status = 0; break; }
        if (iter == iter_max) break;
        /* held: within eps_act of a bound, the gradient pushing outward; they step onto
         * their bound (a variable held short of it would stall the method) */
        double eps_act = res < EPS_ACTIVE ? res : EPS_ACTIVE;
        int nf = 0;
        for (int j = 0; j < n; ++j) {
            int at_lb = q->du[j] <= lb[j] + eps_act && q->grad[j] > 0.0;
            int at_ub = q->du[j] >= ub[j] - eps_act && q->grad[j] < 0.0;
            q->dir[j] = at_lb ? lb[j] - q->du[j] : (at_ub ? ub[j] - q->du[j] : 0.0);
            if (!at_lb && !at_ub) q->free_idx[nf++] = j;
        }
        /* generalised Hessian on the free variables, row by row (lower triangle) */
        for (int a = 0; a < nf; ++a) {
            const double *hcol = q->H + (size_t)q->free_idx[a] * n;
            for (int b2 = 0; b2 <= a; ++b2) q->hs[a * nf + b2] = hcol[q->free_idx[b2]];
        }
        for (int row = 0; row < q->nrow; ++row) {
            if (q->row_val[row] >= 0.0) continue;
            int k = row / ng, na = 0;
            const double *crow = q->c + (size_t)row * n;
            while (na < nf && q->free_idx[na] < k) { q->cf[na] = crow[q->free_idx[na]]; ++na; }
            double wr = q->w[row % ng];
            for (int a = 0; a < na; ++a)
                if (q->cf[a] != 0.0) axpy(a + 1, wr * q->cf[a], q->cf, q->hs + (size_t)a * nf);
        }
        if (!cholesky(q->hs, nf, q->inv_diag)) { status = 2; break; }
        for (int a = 0; a < nf; ++a) q->trial[a] = -q->grad[q->free_idx[a]];
        cholesky_solve(q->hs, nf, q->inv_diag, q->trial);
        for (int a = 0; a < nf; ++a) q->dir[q->free_idx[a]] = q->trial[a];
        /* Armijo along the projected path */
        double t = 1.0, f_new = f;
        int accepted = 0;
        for (int ls = 0; ls < 40; ++ls) {
            double slope = 0.0;
            for (int j = 0; j < n; ++j) {
                q->trial[j] = clamp(q->du[j] + t * q->dir[j], lb[j], ub[j]);
                slope += q->grad[j] * (q->trial[j] - q->du[j]);
            }
            f_new = objective(q, q->trial, q->trial_rows);
            if (f_new <= f + 1e-4 * slope) { accepted = 1; break; }
            t *= 0.5;
        }
        if (!accepted) { status = 3; break; }
        memcpy(q->du, q->trial, (size_t)n * sizeof(double));
        f = f_new;
        double *t_rows = q->row_val; q->row_val = q->trial_rows; q->trial_rows = t_rows;
    }
    memcpy(du_out, q->du, (size_t)n * sizeof(double));
    info[0] = status; info[1] = iter; info[2] = res;
    return status;
}
