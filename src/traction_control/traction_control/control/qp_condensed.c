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
 * H and M are sums over the stages of products of the weighted states' rows of Gam and
 * Phi; they are formed once at the end, from those rows kept for every stage, in tiles
 * of H held in vector registers (the same sums, in the same order, as one rank-one
 * update per stage and state, which kept H in memory and was a third of the condensing).
 *
 * Solving (cqp_solve, in the feedback): the objective is convex, piecewise quadratic
 * and once differentiable; it is minimised over the box by a projected Newton method
 * (Bertsekas 1982) with the generalised Hessian H + sum_{active rows} w c c' on the
 * variables that are not held at a bound, a Cholesky factorisation, and an Armijo line
 * search along the projected path. Once the active rows and bounds no longer change,
 * the Newton step is exact, so it ends after a few iterations at the QP's solution to
 * round-off, warm or cold.
 *
 * The inputs are column-major; inside, Gam, Phi and the Cholesky factor are kept row by
 * row (contiguous inner loops). Dimensions are set at run time.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct cqp {
    int n, nx, ng, nrow;     /* nrow = n * ng soft rows, row i = k * ng + j */
    int with_x0;             /* condensed with the dx_0 terms (M, P) */
    double *qd, *w;          /* state weights (nx), row weights (ng) */
    /* propagation: nx rows of width ld, [Gam_i (n, padded to ngam) | Phi_i (nx)] */
    int ld, ngam;
    double *ext, *ext2, *h, *h2;
    /* the weighted cost rows of every stage k >= 1 (nq per stage), unweighted and
     * weighted, width ld, zero beyond the stage's valid Gam entries */
    int nq, ncost;
    double *cost_rows, *cost_wrows, *gram;  /* gram: the Gram matrix's columns, ld x ld */
    double *H, *g0, *M;      /* condensed cost: H (n x n), g0 (n), M (n x nx) */
    double *c, *p, *a0;      /* soft rows: c (n per row, nonzero below its stage), P (nx per row) */
    double *s;               /* s_k kept apart from g0: the feedback may change it */
    /* solve work */
    double *a, *g, *du, *grad, *dir, *trial, *hs, *row_val, *trial_rows, *inv_diag;
    double *hd, *trial_hd;   /* H du at du and at the trial point */
    /* generalised Hessian: hs (lower triangle, row by row, leading dimension ldh); the
     * active soft rows restricted to the free variables, unweighted and weighted, with
     * the free variables of their stage (act_na) */
    int ldh, *act_na;
    double *act, *wact;
    int *free_idx;
} cqp_t;

void cqp_free(cqp_t *q) {
    if (!q) return;
    double *arrays[] = {q->qd, q->w, q->ext, q->ext2, q->h, q->h2, q->cost_rows,
                        q->cost_wrows, q->gram, q->H,
                        q->g0, q->M, q->c, q->p, q->a0, q->s, q->a, q->g, q->du,
                        q->grad, q->dir, q->trial, q->hs, q->row_val, q->trial_rows,
                        q->inv_diag, q->hd, q->trial_hd, q->act, q->wact};
    for (size_t i = 0; i < sizeof(arrays) / sizeof(arrays[0]); ++i) free(arrays[i]);
    free(q->free_idx); free(q->act_na);
    free(q);
}

static double *zeros(size_t count, int *ok) {
    double *v = calloc(count > 0 ? count : 1, sizeof(double));
    if (!v) *ok = 0;
    return v;
}

#define TILE_C 8  /* Gram tile: columns (broadcast) */
#define TILE_R 4  /* Gram tile: rows (one vector) */

static int round_up(int v, int to) { return (v + to - 1) / to * to; }

#define MAX_NX 64  /* the terms of a row of A or C, on the stack */

/* qd: state weights (nx); w: soft-row weights (ng). NULL on allocation failure or
 * nx > MAX_NX. */
cqp_t *cqp_create(int n, int nx, int ng, const double *qd, const double *w) {
    if (nx > MAX_NX) return NULL;
    cqp_t *q = calloc(1, sizeof(cqp_t));
    if (!q) return NULL;
    int ok = 1;
    q->n = n; q->nx = nx; q->ng = ng; q->nrow = n * ng;
    q->ngam = round_up(n, TILE_C);
    q->ld = q->ngam + round_up(nx, TILE_C);
    for (int i = 0; i < nx; ++i) q->nq += qd[i] != 0.0;
    q->ncost = q->nq * (n > 1 ? n - 1 : 0);
    size_t sn = n, sx = nx, sr = q->nrow, ld = q->ld;
    q->qd = zeros(sx, &ok); q->w = zeros(ng, &ok);
    q->ext = zeros(sx * ld, &ok); q->ext2 = zeros(sx * ld, &ok);
    q->h = zeros(sx, &ok); q->h2 = zeros(sx, &ok);
    q->cost_rows = zeros((size_t)q->ncost * ld, &ok);
    q->cost_wrows = zeros((size_t)q->ncost * ld, &ok);
    q->gram = zeros(ld * ld, &ok);
    q->H = zeros(sn * sn, &ok); q->g0 = zeros(sn, &ok); q->M = zeros(sn * sx, &ok);
    q->c = zeros(sr * sn, &ok); q->p = zeros(sr * sx, &ok); q->a0 = zeros(sr, &ok);
    q->s = zeros(sn, &ok);
    q->a = zeros(sr, &ok); q->g = zeros(sn, &ok); q->du = zeros(sn, &ok);
    q->grad = zeros(sn, &ok); q->dir = zeros(sn, &ok); q->trial = zeros(sn, &ok);
    q->ldh = round_up(n, TILE_C);
    size_t ldh = q->ldh;
    q->hs = zeros(ldh * ldh, &ok); q->row_val = zeros(sr, &ok);
    q->act = zeros(sr * ldh, &ok); q->wact = zeros(sr * ldh, &ok);
    q->act_na = calloc(sr > 0 ? sr : 1, sizeof(int));
    q->trial_rows = zeros(sr, &ok); q->inv_diag = zeros(sn, &ok);
    q->hd = zeros(sn, &ok); q->trial_hd = zeros(sn, &ok);
    q->free_idx = calloc(sn > 0 ? sn : 1, sizeof(int));
    if (!ok || !q->free_idx || !q->act_na) { cqp_free(q); return NULL; }
    memcpy(q->qd, qd, sx * sizeof(double));
    memcpy(q->w, w, ng * sizeof(double));
    return q;
}

/* y[0..len) += a x[0..len) */
static void axpy(int len, double a, const double *x, double *y) {
    for (int j = 0; j < len; ++j) y[j] += a * x[j];
}

/* four partial sums: a sum in one accumulator waits on each addition's latency (inlined
 * everywhere, so that the AVX2 clones below do not call SSE code) */
static inline __attribute__((always_inline)) double dot(int len, const double *x,
                                                        const double *y) {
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

/* Four doubles, loaded and stored unaligned. GCC compiles them to AVX where the CPU has
 * it (the clones below) and to pairs of SSE2 operations otherwise: the same IEEE
 * operations either way (no FMA), so both give the same bits. The condensing and the
 * solve are cloned as a whole, and what they call inside is inlined or cloned too: AVX
 * code that calls SSE code in a loop ran at half speed here (a Cholesky factor of 49
 * rows: 3.8 us all in AVX, 16.9 us with an SSE dot product called from the AVX loop). */
typedef double v4 __attribute__((vector_size(32), aligned(8)));
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define TC_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define TC_CLONES
#endif

/* out[r] = dot(len, x + r ld, y) for the four rows r < 4: the same sums as dot() (lane l
 * of a row's accumulator is dot's partial sum s_l), sharing the loads of y. */
static inline __attribute__((always_inline)) void dot4(int len, const double *x, int ld,
                                                       const double *y, double *out) {
    const double *x0 = x, *x1 = x0 + ld, *x2 = x1 + ld, *x3 = x2 + ld;
    v4 a0 = {0.0, 0.0, 0.0, 0.0}, a1 = a0, a2 = a0, a3 = a0;
    int j = 0;
    for (; j + 4 <= len; j += 4) {
        v4 yj = *(const v4 *)(y + j);
        a0 += *(const v4 *)(x0 + j) * yj;
        a1 += *(const v4 *)(x1 + j) * yj;
        a2 += *(const v4 *)(x2 + j) * yj;
        a3 += *(const v4 *)(x3 + j) * yj;
    }
    double s0 = a0[0], s1 = a1[0], s2 = a2[0], s3 = a3[0];
    for (; j < len; ++j) {
        s0 += x0[j] * y[j];
        s1 += x1[j] * y[j];
        s2 += x2[j] * y[j];
        s3 += x3[j] * y[j];
    }
    out[0] = (s0 + a0[1]) + (a0[2] + a0[3]);
    out[1] = (s1 + a1[1]) + (a1[2] + a1[3]);
    out[2] = (s2 + a2[1]) + (a2[2] + a2[3]);
    out[3] = (s3 + a3[1]) + (a3[2] + a3[3]);
}

/* out[0..len) = sum_{t < nt} a[t] x[t][0..len), summed in t's order (nt >= 1): one pass
 * for the terms of a sparse row, as the axpys of each term one after the other would sum
 * them. */
static inline __attribute__((always_inline)) void combine_terms(
        int len, int nt, const double *a, const double *const *x, double *out) {
    int j = 0;
    for (; j + 4 <= len; j += 4) {
        v4 v = a[0] * *(const v4 *)(x[0] + j);
        for (int t = 1; t < nt; ++t) v += a[t] * *(const v4 *)(x[t] + j);
        *(v4 *)(out + j) = v;
    }
    for (; j < len; ++j) {
        double v = a[0] * x[0][j];
        for (int t = 1; t < nt; ++t) v += a[t] * x[t][j];
        out[j] = v;
    }
}

/* (the common term counts with the count a constant: the terms' loop unrolled) */
TC_CLONES static void combine(int len, int nt, const double *a, const double *const *x,
                              double *out) {
    switch (nt) {
        case 1: combine_terms(len, 1, a, x, out); break;
        case 2: combine_terms(len, 2, a, x, out); break;
        case 3: combine_terms(len, 3, a, x, out); break;
        case 4: combine_terms(len, 4, a, x, out); break;
        default: combine_terms(len, nt, a, x, out);
    }
}

/* out[(c0 + c) * ld + l0 + l] for c < TILE_C, l < TILE_R (TILE_R contiguous values per
 * c) plus the rank-one terms (wrow_r[c0 + c]) row_r[l0 + l] of rows r0..r1-1, in their
 * order; rows and wrows hold one row per ld values. The Gram matrix of the condensing
 * and the generalised Hessian of the solve both add up this way. */
TC_CLONES static void rank_tile(double *out, const double *rows, const double *wrows, int ld,
                                int r0, int r1, int c0, int l0) {
    v4 acc[TILE_C];
    for (int c = 0; c < TILE_C; ++c) acc[c] = *(const v4 *)(out + (size_t)(c0 + c) * ld + l0);
    for (int r = r0; r < r1; ++r) {
        v4 gl = *(const v4 *)(rows + (size_t)r * ld + l0);
        const double *wrow = wrows + (size_t)r * ld;
        for (int c = 0; c < TILE_C; ++c) acc[c] += wrow[c0 + c] * gl;
    }
    for (int c = 0; c < TILE_C; ++c) *(v4 *)(out + (size_t)(c0 + c) * ld + l0) = acc[c];
}

/* The nonzero entries of a row of a column-major block (entry m at col[m * stride]) as
 * terms of a combination of the rows of ext: coef[t] and terms[t] = ext + m * ld, and
 * index[t] = m. Returns their number. */
static int nonzero_terms(const double *col, int stride, int count, const double *ext, int ld,
                         double *coef, const double **terms, int *index) {
    int nt = 0;
    for (int m = 0; m < count; ++m) {
        double v = col[m * stride];
        if (v == 0.0) continue;
        coef[nt] = v;
        index[nt] = m;
        terms[nt++] = ext + (size_t)m * ld;
    }
    return nt;
}

/* The rows of [Gam | Phi] named by terms combined with coef: gam[0..k) and, with the dx_0
 * terms, phi[0..nx) (terms is advanced to the Phi part). */
static void combine_ext(int k, int nx, int ngam, int with_x0, int nt, const double *coef,
                        const double **terms, double *gam, double *phi) {
    combine(k, nt, coef, terms, gam);
    if (!with_x0) return;
    for (int t = 0; t < nt; ++t) terms[t] += ngam;
    combine(nx, nt, coef, terms, phi);
}

/* Condense. A: n blocks nx x nx; b, f, qv: n blocks of nx; r, s: n; e: n blocks of ng;
 * C: n blocks ng x nx. The propagation keeps, for each state i, the row
 * [Gam_i | Phi_i] (Gam_i: state i's response to each du_j, nonzero for j < k at stage k;
 * Phi_i: to dx_0), so that a row of A (or of C) combines whole rows in one pass over their
 * valid entries, skipping the structural zeros of A_k and C_k. The cost rows
 * (the states with a weight, at every stage but the first) are kept and multiplied out
 * once at the end, in tiles held in registers: H = Gam' diag(qd) Gam and M = Gam' diag(qd) Phi.
 * with_x0 = 0 leaves out the terms in dx_0 (Phi, M, P) for a feedback that will have
 * dx_0 = 0, as when the linearisation starts at the state itself; cqp_solve then refuses
 * any other dx_0. */
TC_CLONES void cqp_condense(cqp_t *q, const double *A, const double *b, const double *f,
                  const double *qv, const double *r, const double *s, const double *e,
                  const double *C, int with_x0) {
    int n = q->n, nx = q->nx, ng = q->ng, ld = q->ld, ngam = q->ngam;
    q->with_x0 = with_x0;
    double *H = q->H, *M = q->M;
    memset(q->g0, 0, (size_t)n * sizeof(double));
    memset(q->c, 0, (size_t)q->nrow * n * sizeof(double));
    memset(q->ext, 0, (size_t)nx * ld * sizeof(double));
    memset(q->h, 0, (size_t)nx * sizeof(double));
    for (int i = 0; i < nx; ++i) q->ext[(size_t)i * ld + ngam + i] = 1.0;  /* Phi = I */
    int nphi = with_x0 ? nx : 0;
    double coef[MAX_NX];
    const double *terms[MAX_NX];
    int index[MAX_NX];
    double *cost_row = q->cost_rows, *cost_wrow = q->cost_wrows;
    for (int k = 0; k < n; ++k) {
        const double *ext = q->ext;  /* rows i * ld: Gam's first k entries valid, then Phi */
        for (int i = 0; i < nx && k > 0; ++i) {  /* stage 0's cost does not depend on du */
            double wq = q->qd[i], lin = wq * q->h[i] + qv[k * nx + i];
            const double *gi = ext + (size_t)i * ld;
            if (lin != 0.0) axpy(k, lin, gi, q->g0);
            if (wq == 0.0) continue;
            /* columns k..ngam-1 of this stage's rows stay zero from cqp_create; Phi's are
             * read only with the dx_0 terms */
            for (int j = 0; j < k; ++j) cost_wrow[j] = wq * (cost_row[j] = gi[j]);
            for (int j = ngam; j < ngam + nphi; ++j) cost_wrow[j] = wq * (cost_row[j] = gi[j]);
            cost_row += ld;
            cost_wrow += ld;
        }
        const double *Ck = C + (size_t)k * ng * nx;
        for (int i = 0; i < ng; ++i) {
            int row = k * ng + i;
            int nt = nonzero_terms(Ck + i, ng, nx, ext, ld, coef, terms, index);
            double a0 = e[k * ng + i];
            for (int t = 0; t < nt; ++t) a0 += coef[t] * q->h[index[t]];
            q->a0[row] = a0;
            double *prow = q->p + (size_t)row * nx;
            if (!nt) { memset(prow, 0, (size_t)nx * sizeof(double)); continue; }
            combine_ext(k, nx, ngam, with_x0, nt, coef, terms, q->c + (size_t)row * n, prow);
        }
        /* propagate: Gam <- A Gam + b e_k', Phi <- A Phi, h <- A h + f */
        const double *Ak = A + (size_t)k * nx * nx;
        double *ext2 = q->ext2;
        for (int i = 0; i < nx; ++i) {
            double *row2 = ext2 + (size_t)i * ld;
            int nt = nonzero_terms(Ak + i, nx, nx, ext, ld, coef, terms, index);
            if (!nt) memset(row2, 0, (size_t)ld * sizeof(double));
            else combine_ext(k, nx, ngam, with_x0, nt, coef, terms, row2, row2 + ngam);
            row2[k] = b[k * nx + i];
        }
        for (int i = 0; i < nx; ++i) {
            double v = f[k * nx + i];
            for (int m = 0; m < nx; ++m) v += Ak[m * nx + i] * q->h[m];
            q->h2[i] = v;
        }
        double *t;
        t = q->ext; q->ext = q->ext2; q->ext2 = t;
        t = q->h; q->h = q->h2; q->h2 = t;
    }
    /* H (upper triangle: column j, rows l <= j) and M from the cost rows; the row of
     * stage k is zero in the columns j >= k, so a tile starts at the first row that can
     * add to it */
    int nq = q->nq;
    for (int c0 = 0; c0 < ngam + (with_x0 ? ld - ngam : 0); c0 += TILE_C) {
        int phi = c0 >= ngam;
        for (int l0 = 0; l0 < n && (phi || l0 < c0 + TILE_C); l0 += TILE_R) {
            int first_k = 1 + (phi ? l0 : (l0 > c0 ? l0 : c0));  /* rows of stages > that */
            int r0 = (first_k - 1) * nq;
            for (int c = 0; c < TILE_C; ++c)
                memset(q->gram + (size_t)(c0 + c) * ld + l0, 0, TILE_R * sizeof(double));
            rank_tile(q->gram, q->cost_rows, q->cost_wrows, ld, r0 < q->ncost ? r0 : q->ncost,
                      q->ncost, c0, l0);
        }
    }
    for (int j = 0; j < n; ++j) {
        const double *col = q->gram + (size_t)j * ld;
        for (int l = 0; l < j; ++l) H[j * n + l] = col[l];
        H[j * n + j] = col[j] + r[j];
        for (int l = j + 1; l < n; ++l) H[j * n + l] = q->gram[(size_t)l * ld + j];  /* lower from upper */
        q->s[j] = s[j];
    }
    for (int m = 0; m < nx; ++m)
        for (int j = 0; j < n; ++j) M[m * n + j] = with_x0 ? q->gram[(size_t)(ngam + m) * ld + j] : 0.0;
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

/* hd = H du (H symmetric, so that its column j, contiguous, is its row j) */
TC_CLONES static void hessian_times(const cqp_t *q, const double *du, double *hd) {
    int n = q->n, j = 0;
    for (; j + 4 <= n; j += 4) dot4(n, q->H + (size_t)j * n, n, du, hd + j);
    for (; j < n; ++j) hd[j] = dot(n, q->H + (size_t)j * n, du);
}

/* The objective at du; vals receives the soft rows' values and hd the product H du. */
static double objective(const cqp_t *q, const double *du, double *vals, double *hd) {
    int n = q->n;
    double f = 0.0;
    hessian_times(q, du, hd);
    for (int j = 0; j < n; ++j) f += du[j] * (0.5 * hd[j] + q->g[j]);
    row_values(q, du, vals);
    for (int row = 0; row < q->nrow; ++row)
        if (vals[row] < 0.0) f += 0.5 * q->w[row % q->ng] * vals[row] * vals[row];
    return f;
}

/* In-place Cholesky of the m x m matrix held row by row (lower triangle: row i, columns
 * 0..i; leading dimension ld); inv_diag receives 1 / L_ii. Returns 0 if the matrix is not
 * positive definite. Column by column: L_ij = (A_ij - L_i,<j . L_j,<j) / L_jj, whose dot
 * products for the rows i > j do not wait on each other (row by row, each waited on the
 * one before it; the operations are the same). */
TC_CLONES static int cholesky(double *L, int m, int ld, double *inv_diag) {
    for (int j = 0; j < m; ++j) {
        double *lj = L + (size_t)j * ld;
        double d = lj[j] - dot(j, lj, lj);
        if (!(d > 0.0) || !isfinite(d)) return 0;
        lj[j] = sqrt(d);
        double inv = inv_diag[j] = 1.0 / lj[j];
        int i = j + 1;
        for (; i + 4 <= m; i += 4) {  /* four rows share the loads of row j */
            double s[4];
            dot4(j, L + (size_t)i * ld, ld, lj, s);
            for (int r = 0; r < 4; ++r) {
                double *li = L + (size_t)(i + r) * ld;
                li[j] = (li[j] - s[r]) * inv;
            }
        }
        for (; i < m; ++i) {
            double *li = L + (size_t)i * ld;
            li[j] = (li[j] - dot(j, li, lj)) * inv;
        }
    }
    return 1;
}

static void cholesky_solve(const double *L, int m, int ld, const double *inv_diag, double *x) {
    for (int i = 0; i < m; ++i)
        x[i] = (x[i] - dot(i, L + (size_t)i * ld, x)) * inv_diag[i];
    for (int i = m - 1; i >= 0; --i) {
        x[i] *= inv_diag[i];
        axpy(i, -x[i], L + (size_t)i * ld, x);
    }
}

/* The generalised Hessian on the nf free variables (free_idx) in hs: H restricted to
 * them, plus w c c' of every active soft row (value < 0) restricted to them; the lower
 * triangle, row by row. A row of stage k involves the free variables below k (act_na of
 * them; nondecreasing from row to row), so a tile starts at the first row that reaches it. */
static void generalised_hessian(cqp_t *q, int nf) {
    int n = q->n, ng = q->ng, ld = q->ldh, nact = 0;
    for (int a = 0; a < nf; ++a) {
        const double *hcol = q->H + (size_t)q->free_idx[a] * n;
        double *hrow = q->hs + (size_t)a * ld;
        if (nf == n)  /* every variable free (the usual case): free_idx is the identity */
            memcpy(hrow, hcol, (size_t)(a + 1) * sizeof(double));
        else
            for (int b2 = 0; b2 <= a; ++b2) hrow[b2] = hcol[q->free_idx[b2]];
    }
    for (int row = 0; row < q->nrow; ++row) {
        if (q->row_val[row] >= 0.0) continue;
        int k = row / ng, na = 0;
        const double *crow = q->c + (size_t)row * n;
        double *cf = q->act + (size_t)nact * ld, *wcf = q->wact + (size_t)nact * ld;
        double wr = q->w[row % ng];
        while (na < nf && q->free_idx[na] < k) {
            cf[na] = crow[q->free_idx[na]];
            wcf[na] = wr * cf[na];
            ++na;
        }
        if (!na) continue;
        memset(cf + na, 0, (size_t)(ld - na) * sizeof(double));
        memset(wcf + na, 0, (size_t)(ld - na) * sizeof(double));
        q->act_na[nact++] = na;
    }
    for (int a0 = 0; a0 < nf; a0 += TILE_C)
        for (int b0 = 0; b0 < nf && b0 < a0 + TILE_C; b0 += TILE_R) {
            int reach = a0 > b0 ? a0 : b0;  /* rows with act_na <= reach add nothing here */
            int t0 = 0;
            while (t0 < nact && q->act_na[t0] <= reach) ++t0;
            if (t0 < nact) rank_tile(q->hs, q->act, q->wact, ld, t0, nact, a0, b0);
        }
}

#define EPS_ACTIVE 1e-6  /* Bertsekas' epsilon of the active set (scaled du); 1e-3 measured worse */

static double clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* Solve for dx0 (nx) within lb <= du <= ub (n each), starting from du = 0 projected.
 * du (n) receives the solution. info: [status, iterations, projected-gradient norm].
 * Status 0 converged, 1 iteration limit, 2 Hessian not positive definite, 3 line search
 * failed, 4 not finite, 5 dx0 != 0 after a condensing without the dx_0 terms. */
TC_CLONES int cqp_solve(cqp_t *q, const double *dx0, const double *lb, const double *ub,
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
    double f = objective(q, q->du, q->row_val, q->hd);
    int status = 1, iter = 0;
    double res = INFINITY;
    for (iter = 0; iter <= iter_max; ++iter) {
        /* gradient at du (row_val holds the rows' values at du) */
        for (int j = 0; j < n; ++j) q->grad[j] = q->g[j] + q->hd[j];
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
        generalised_hessian(q, nf);
        if (!cholesky(q->hs, nf, q->ldh, q->inv_diag)) { status = 2; break; }
        for (int a = 0; a < nf; ++a) q->trial[a] = -q->grad[q->free_idx[a]];
        cholesky_solve(q->hs, nf, q->ldh, q->inv_diag, q->trial);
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
            f_new = objective(q, q->trial, q->trial_rows, q->trial_hd);
            if (f_new <= f + 1e-4 * slope) { accepted = 1; break; }
            t *= 0.5;
        }
        if (!accepted) { status = 3; break; }
        memcpy(q->du, q->trial, (size_t)n * sizeof(double));
        f = f_new;
        double *t_rows = q->row_val; q->row_val = q->trial_rows; q->trial_rows = t_rows;
        double *t_hd = q->hd; q->hd = q->trial_hd; q->trial_hd = t_hd;
    }
    memcpy(du_out, q->du, (size_t)n * sizeof(double));
    info[0] = status; info[1] = iter; info[2] = res;
    return status;
}
