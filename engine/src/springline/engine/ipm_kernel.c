/* The engine's compiled kernels: the structured interior-point iteration of ipm.py, and
 * (at the end) the KKT residual of qp.kkt_residual.
 *
 * Same method, same arithmetic as the numpy loop in ipm.py (which stays as the fallback
 * when no C compiler is available): Mehrotra predictor-corrector for
 *     min 1/2 z'Pz + q'z  s.t.  G z <= h,  z_j fixed for j in `fixed`,
 * with z in node-major order (index node * d + dim), P given by its lower band (k + 1 rows
 * of length n, element (off, col) = P[col + off, col]), and every row of G touching the
 * d coordinates of one node. The Newton matrix P + G'DG is banded positive definite and is
 * factored by a banded Cholesky written out here: LAPACK's pbtrf spends most of its time
 * in per-column BLAS calls at bandwidths this small.
 *
 * Returns the number of iterations (>= 0) on convergence, -1 when the Newton matrix is not
 * positive definite, -2 when an iterate is not finite, -3 when max_iter is reached.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef int64_t idx;

static int band_cholesky(double *ab, idx n, idx k, double *inv) {
    /* In place: lower band ab (row off holds diagonal -off) becomes L with L L' = A;
     * inv[j] = 1 / L[j, j] (multiplications instead of divisions in the solves). */
    for (idx j = 0; j < n; ++j) {
        double ajj = ab[j];
        if (!(ajj > 0.0)) return -1;
        ajj = sqrt(ajj);
        double r = 1.0 / ajj;
        ab[j] = ajj;
        inv[j] = r;
        idx kn = k < n - 1 - j ? k : n - 1 - j;
        for (idx i = 1; i <= kn; ++i) ab[i * n + j] *= r;
        for (idx c = 1; c <= kn; ++c) {
            double lc = ab[c * n + j];
            if (lc == 0.0) continue;
            for (idx r2 = c; r2 <= kn; ++r2) ab[(r2 - c) * n + j + c] -= ab[r2 * n + j] * lc;
        }
    }
    return 0;
}

static void band_solve(const double *L, const double *inv, idx n, idx k, double *x) {
    /* x <- (L L')^-1 x */
    for (idx j = 0; j < n; ++j) {
        double xj = x[j] * inv[j];
        x[j] = xj;
        idx kn = k < n - 1 - j ? k : n - 1 - j;
        for (idx i = 1; i <= kn; ++i) x[j + i] -= L[i * n + j] * xj;
    }
    for (idx j = n - 1; j >= 0; --j) {
        double acc = x[j];
        idx kn = k < n - 1 - j ? k : n - 1 - j;
        for (idx i = 1; i <= kn; ++i) acc -= L[i * n + j] * x[j + i];
        x[j] = acc * inv[j];
    }
}

static void band_matvec(const double *ab, idx n, idx k, const double *x, double *y) {
    /* y = A x for the symmetric A held by its lower band */
    for (idx j = 0; j < n; ++j) y[j] = ab[j] * x[j];
    for (idx off = 1; off <= k; ++off) {
        const double *band = ab + off * n;
        for (idx j = 0; j + off < n; ++j) {
            y[j + off] += band[j] * x[j];
            y[j] += band[j] * x[j + off];
        }
    }
}

static void g_times(idx R, idx d, const idx *node, const double *coef, const double *z,
                    double *out) {
    for (idx r = 0; r < R; ++r) {
        const double *c = coef + r * d;
        const double *zz = z + node[r] * d;
        double acc = 0.0;
        for (idx a = 0; a < d; ++a) acc += c[a] * zz[a];
        out[r] = acc;
    }
}

static void gt_add(idx R, idx d, const idx *node, const double *coef, const double *w,
                   double *out) {
    /* out += G' w */
    for (idx r = 0; r < R; ++r) {
        const double *c = coef + r * d;
        double *o = out + node[r] * d;
        for (idx a = 0; a < d; ++a) o[a] += c[a] * w[r];
    }
}

static double max_step(idx m, const double *x, const double *dx) {
    double best = INFINITY;
    for (idx i = 0; i < m; ++i)
        if (dx[i] < 0.0) {
            double t = x[i] / -dx[i];
            if (t < best) best = t;
        }
    return best;
}

static double max_abs(idx m, const double *x) {
    double best = 0.0;
    for (idx i = 0; i < m; ++i) {
        double a = fabs(x[i]);
        if (a > best) best = a;
    }
    return best;
}

typedef struct {
    idx n, k, R, d;
    const idx *node;
    const double *coef;
    const unsigned char *fixed;
    const double *L, *inv;
    const double *rd, *rp, *w, *s;
    double *tmp;
} newton_t;

static void newton_step(const newton_t *nt, const double *rc, double *dz, double *ds,
                        double *dw) {
    idx n = nt->n, R = nt->R;
    double *t = nt->tmp;
    for (idx r = 0; r < R; ++r) t[r] = -(nt->w[r] * nt->rp[r] - rc[r]) / nt->s[r];
    for (idx j = 0; j < n; ++j) dz[j] = -nt->rd[j];
    gt_add(R, nt->d, nt->node, nt->coef, t, dz);
    for (idx j = 0; j < n; ++j)
        if (nt->fixed[j]) dz[j] = 0.0;
    band_solve(nt->L, nt->inv, n, nt->k, dz);
    g_times(R, nt->d, nt->node, nt->coef, dz, ds);
    for (idx r = 0; r < R; ++r) {
        ds[r] = -nt->rp[r] - ds[r];
        dw[r] = (-rc[r] - nt->w[r] * ds[r]) / nt->s[r];
    }
}

idx ipm_iterate(idx N, idx d, idx k, const double *abP, const double *q, idx R,
                 const idx *node, const double *coef, const double *h,
                 const unsigned char *fixed, double *z, double *s, double *w, double tol,
                 double scale_h, double scale_q, idx max_iter) {
    idx n = N * d;
    idx band = (k + 1) * n;
    double *M = malloc(sizeof(double) * band);
    double *rd = malloc(sizeof(double) * n);
    double *dz = malloc(sizeof(double) * n);
    double *inv = malloc(sizeof(double) * n);
    double *rp = malloc(sizeof(double) * R);
    double *rc = malloc(sizeof(double) * R);
    double *dsa = malloc(sizeof(double) * R);
    double *dwa = malloc(sizeof(double) * R);
    double *ds = malloc(sizeof(double) * R);
    double *dw = malloc(sizeof(double) * R);
    double *tmp = malloc(sizeof(double) * R);
    idx status = -3;
    if (!M || !rd || !dz || !inv || !rp || !rc || !dsa || !dwa || !ds || !dw || !tmp) {
        status = -2;
        goto done;
    }
    double Rd = R > 0 ? (double)R : 1.0;
    for (idx it = 0; it < max_iter; ++it) {
        band_matvec(abP, n, k, z, rd);
        for (idx j = 0; j < n; ++j) rd[j] += q[j];
        gt_add(R, d, node, coef, w, rd);
        for (idx j = 0; j < n; ++j)
            if (fixed[j]) rd[j] = 0.0;
        g_times(R, d, node, coef, z, rp);
        double sw = 0.0;
        for (idx r = 0; r < R; ++r) {
            rp[r] += s[r] - h[r];
            sw += s[r] * w[r];
        }
        double mu = sw / Rd;
        if (max_abs(R, rp) <= tol * scale_h && max_abs(n, rd) <= tol * scale_q &&
            mu <= tol * tol * scale_h * scale_q) {
            status = it;
            break;
        }
        /* Newton matrix: P + sum_r D_r g_r g_r', fixed coordinates decoupled */
        memcpy(M, abP, sizeof(double) * band);
        for (idx r = 0; r < R; ++r) {
            double D = w[r] / s[r];
            const double *c = coef + r * d;
            idx base = node[r] * d;
            for (idx a = 0; a < d; ++a) {
                if (c[a] == 0.0) continue;
                for (idx b = 0; b <= a; ++b) M[(a - b) * n + base + b] += D * c[a] * c[b];
            }
        }
        for (idx j = 0; j < n; ++j) {
            if (!fixed[j]) continue;
            for (idx off = 1; off <= k; ++off) {
                if (j + off < n) M[off * n + j] = 0.0;
                if (j - off >= 0) M[off * n + j - off] = 0.0;
            }
            M[j] = 1.0;
        }
        if (band_cholesky(M, n, k, inv) != 0) {
            status = -1;
            break;
        }
        newton_t nt = {n, k, R, d, node, coef, fixed, M, inv, rd, rp, w, s, tmp};
        for (idx r = 0; r < R; ++r) rc[r] = s[r] * w[r];
        newton_step(&nt, rc, dz, dsa, dwa);
        double sa = max_step(R, s, dsa), wa = max_step(R, w, dwa);
        double aa = sa < wa ? sa : wa;
        double mu_aff = 0.0;
        for (idx r = 0; r < R; ++r) mu_aff += (s[r] + aa * dsa[r]) * (w[r] + aa * dwa[r]);
        mu_aff /= Rd;
        double sigma = mu > 0.0 ? pow(mu_aff / mu, 3.0) : 0.0;
        for (idx r = 0; r < R; ++r) rc[r] = s[r] * w[r] + dsa[r] * dwa[r] - sigma * mu;
        newton_step(&nt, rc, dz, ds, dw);
        double sc = max_step(R, s, ds), wc = max_step(R, w, dw);
        double alpha = 0.995 * (sc < wc ? sc : wc);
        if (alpha > 1.0) alpha = 1.0;
        int finite = 1;
        for (idx j = 0; j < n; ++j) {
            z[j] += alpha * dz[j];
            if (!isfinite(z[j])) finite = 0;
        }
        for (idx r = 0; r < R; ++r) {
            s[r] += alpha * ds[r];
            w[r] += alpha * dw[r];
            if (!isfinite(w[r])) finite = 0;
        }
        if (!finite) {
            status = -2;
            break;
        }
    }
done:
    free(M);
    free(rd);
    free(dz);
    free(inv);
    free(rp);
    free(rc);
    free(dsa);
    free(dwa);
    free(ds);
    free(dw);
    free(tmp);
    return status;
}

/* The KKT residual of qp.kkt_residual in one pass over A and one over P (both CSR with
 * 32-bit indices), same arithmetic: the largest of the scaled primal infeasibility,
 * stationarity, complementarity and multiplier-sign violations of (v, y) for
 *     min 1/2 v'Pv + q'v  s.t.  l <= Av <= u   (|bound| >= inf/2: none).
 * `work` holds n doubles. Returns NaN when any quantity is NaN (the numpy version's max
 * propagates NaN; every caller compares with <=, so NaN is a refusal). */
double kkt_residual(idx m, idx n, const int32_t *Ap, const int32_t *Ai, const double *Ax,
                    const int32_t *Pp, const int32_t *Pi, const double *Px, const double *q,
                    const double *l, const double *u, const double *v, const double *y,
                    double inf, double *work) {
    int nan_seen = 0;
    double bmax = 0.0, primal = 0.0, comp = 0.0, sign_bad = 0.0, ymax = 0.0;
    double *aty = work;
    for (idx j = 0; j < n; ++j) aty[j] = 0.0;
    for (idx i = 0; i < m; ++i) {
        double av = 0.0;
        const double yi = y[i];
        for (int32_t p = Ap[i]; p < Ap[i + 1]; ++p) {
            av += Ax[p] * v[Ai[p]];
            aty[Ai[p]] += Ax[p] * yi;
        }
        const double li = l[i], ui = u[i];
        const double al = fabs(li), au = fabs(ui);
        if (al < 1e29 && al > bmax) bmax = al;
        if (au < 1e29 && au > bmax) bmax = au;
        double viol = av - ui;
        if (li - av > viol) viol = li - av;
        if (isnan(viol) || isnan(yi)) nan_seen = 1;
        if (viol > primal) primal = viol;
        const double ypos = yi > 0.0 ? yi : 0.0, yneg = yi < 0.0 ? -yi : 0.0;
        const double ugap = ui < inf / 2 ? ui - av : 0.0;
        const double lgap = li > -inf / 2 ? av - li : 0.0;
        const double bad = (ui >= inf / 2 ? ypos : 0.0) + (li <= -inf / 2 ? yneg : 0.0);
        if (bad > sign_bad) sign_bad = bad;
        const double c = ypos * fabs(ugap) + yneg * fabs(lgap);
        if (isnan(c)) nan_seen = 1;
        if (c > comp) comp = c;
        if (fabs(yi) > ymax) ymax = fabs(yi);
    }
    double qmax = 0.0, pvmax = 0.0, atymax = 0.0, stat = 0.0;
    for (idx j = 0; j < n; ++j) {
        double pv = 0.0;
        for (int32_t p = Pp[j]; p < Pp[j + 1]; ++p) pv += Px[p] * v[Pi[p]];
        if (fabs(q[j]) > qmax) qmax = fabs(q[j]);
        if (fabs(pv) > pvmax) pvmax = fabs(pv);
        if (fabs(aty[j]) > atymax) atymax = fabs(aty[j]);
        const double r = fabs(pv + q[j] + aty[j]);
        if (isnan(r)) nan_seen = 1;
        if (r > stat) stat = r;
    }
    if (nan_seen) return NAN;
    const double scale_b = 1.0 + bmax;
    double scale_d = qmax;
    if (pvmax > scale_d) scale_d = pvmax;
    if (atymax > scale_d) scale_d = atymax;
    scale_d += 1.0;
    ymax += 1.0;
    double out = primal / scale_b;
    if (stat / scale_d > out) out = stat / scale_d;
    if (comp / (scale_b * ymax) > out) out = comp / (scale_b * ymax);
    if (sign_bad / ymax > out) out = sign_bad / ymax;
    return out;
}
