/* springline.engine.qp._ipm_kernel: the structured interior-point iteration of ipm.py
 * and the KKT residual of certificate.py, compiled when the package is built (an optional
 * extension: without it the engine starts from PIQP and checks in numpy).
 *
 * Mehrotra predictor-corrector for
 *     min 1/2 z'Pz + q'z  s.t.  G z <= h,  z_j fixed for j in `fixed`,
 * with z in node-major order (index node * d + dim), P given by its lower band (k + 1 rows
 * of length n, element (off, col) = P[col + off, col]), and every row of G touching the
 * d coordinates of one node. The Newton matrix P + G'DG is banded positive definite and is
 * factored by a banded Cholesky written out here: LAPACK's pbtrf spends most of its time
 * in per-column BLAS calls at bandwidths this small.
 *
 * iterate() returns the number of iterations (>= 0) on convergence, -1 when the Newton
 * matrix is not positive definite, -2 when an iterate is not finite (or memory ran out),
 * -3 when max_iter is reached.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef int64_t idx;

/* The band routines take the half-bandwidth K as a macro argument: where the band is the
 * method's usual one (K = 3: d = 3 without bending; K = 6 with it) and the column is not
 * among the last K, KN is the constant K and the compiler unrolls the inner loops. Every
 * variant does the same arithmetic in the same order. */
#define CHOL_COLUMN(KN)                                                                    \
    {                                                                                      \
        double ajj = ab[j];                                                                \
        if (!(ajj > 0.0)) return -1;                                                       \
        ajj = sqrt(ajj);                                                                   \
        double r = 1.0 / ajj;                                                              \
        ab[j] = ajj;                                                                       \
        inv[j] = r;                                                                        \
        for (idx i = 1; i <= (KN); ++i) ab[i * n + j] *= r;                                \
        for (idx c = 1; c <= (KN); ++c) {                                                  \
            double lc = ab[c * n + j];                                                     \
            if (lc == 0.0) continue;                                                       \
            for (idx r2 = c; r2 <= (KN); ++r2) ab[(r2 - c) * n + j + c] -= ab[r2 * n + j] * lc; \
        }                                                                                  \
    }

#define CHOL_BAND(K)                                                                       \
    for (idx j = 0; j < n; ++j) {                                                          \
        if (j + (K) < n) {                                                                 \
            CHOL_COLUMN(K)                                                                 \
        } else {                                                                           \
            CHOL_COLUMN(n - 1 - j)                                                         \
        }                                                                                  \
    }

static int band_cholesky(double *ab, idx n, idx k, double *inv) {
    /* In place: lower band ab (row off holds diagonal -off) becomes L with L L' = A;
     * inv[j] = 1 / L[j, j] (multiplications instead of divisions in the solves). */
    if (k == 3) {
        CHOL_BAND(3)
    } else if (k == 6) {
        CHOL_BAND(6)
    } else {
        CHOL_BAND(k)
    }
    return 0;
}

#define SOLVE_BAND(K)                                                                      \
    for (idx j = 0; j < n; ++j) {                                                          \
        double xj = x[j] * inv[j];                                                         \
        x[j] = xj;                                                                         \
        if (j + (K) < n) {                                                                 \
            for (idx i = 1; i <= (K); ++i) x[j + i] -= L[i * n + j] * xj;                  \
        } else {                                                                           \
            for (idx i = 1; i <= n - 1 - j; ++i) x[j + i] -= L[i * n + j] * xj;            \
        }                                                                                  \
    }                                                                                      \
    for (idx j = n - 1; j >= 0; --j) {                                                     \
        double acc = x[j];                                                                 \
        if (j + (K) < n) {                                                                 \
            for (idx i = 1; i <= (K); ++i) acc -= L[i * n + j] * x[j + i];                 \
        } else {                                                                           \
            for (idx i = 1; i <= n - 1 - j; ++i) acc -= L[i * n + j] * x[j + i];           \
        }                                                                                  \
        x[j] = acc * inv[j];                                                               \
    }

static void band_solve(const double *L, const double *inv, idx n, idx k, double *x) {
    /* x <- (L L')^-1 x */
    if (k == 3) {
        SOLVE_BAND(3)
    } else if (k == 6) {
        SOLVE_BAND(6)
    } else {
        SOLVE_BAND(k)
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

/* The row loops below run for every one of the R rows several times an iteration; with the
 * dimension a compile-time constant (the method's d = 1, 2, 3) the compiler unrolls their
 * inner loops. Every variant does the same arithmetic in the same order. */
#define G_TIMES(D)                                                                         \
    for (idx r = 0; r < R; ++r) {                                                          \
        const double *c = coef + r * (D);                                                  \
        const double *zz = z + node[r] * (D);                                              \
        double acc = 0.0;                                                                  \
        for (idx a = 0; a < (D); ++a) acc += c[a] * zz[a];                                 \
        out[r] = acc;                                                                      \
    }

static void g_times(idx R, idx d, const idx *node, const double *coef, const double *z,
                    double *out) {
    /* out = G z */
    if (d == 3) {
        G_TIMES(3)
    } else if (d == 2) {
        G_TIMES(2)
    } else if (d == 1) {
        G_TIMES(1)
    } else {
        G_TIMES(d)
    }
}

#define GT_ADD(D)                                                                          \
    for (idx r = 0; r < R; ++r) {                                                          \
        const double *c = coef + r * (D);                                                  \
        double *o = out + node[r] * (D);                                                   \
        for (idx a = 0; a < (D); ++a) o[a] += c[a] * w[r];                                 \
    }

static void gt_add(idx R, idx d, const idx *node, const double *coef, const double *w,
                   double *out) {
    /* out += G' w */
    if (d == 3) {
        GT_ADD(3)
    } else if (d == 2) {
        GT_ADD(2)
    } else if (d == 1) {
        GT_ADD(1)
    } else {
        GT_ADD(d)
    }
}

#define ADD_GDG(D)                                                                         \
    for (idx r = 0; r < R; ++r) {                                                          \
        double D_r = w[r] * inv_s[r];                                                      \
        const double *c = coef + r * (D);                                                  \
        idx base = node[r] * (D);                                                          \
        for (idx a = 0; a < (D); ++a) {                                                    \
            if (c[a] == 0.0) continue;                                                     \
            for (idx b = 0; b <= a; ++b) M[(a - b) * n + base + b] += D_r * c[a] * c[b];   \
        }                                                                                  \
    }

static void add_gdg(idx R, idx d, idx n, const idx *node, const double *coef,
                    const double *w, const double *inv_s, double *M) {
    /* M += sum_r (w_r / s_r) g_r g_r' (lower band, node-major) */
    if (d == 3) {
        ADD_GDG(3)
    } else if (d == 2) {
        ADD_GDG(2)
    } else if (d == 1) {
        ADD_GDG(1)
    } else {
        ADD_GDG(d)
    }
}

static double max_step(idx m, const double *x, const double *dx) {
    /* the largest t with x + t dx >= 0 (x > 0): a division only where the bound improves */
    double best = INFINITY;
    for (idx i = 0; i < m; ++i)
        if (dx[i] < 0.0 && x[i] < best * -dx[i]) best = x[i] / -dx[i];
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
    const double *rd, *rp, *w, *s, *inv_s;
    double *tmp;
} newton_t;

static void newton_step(const newton_t *nt, const double *rc, double *dz, double *ds,
                        double *dw) {
    idx n = nt->n, R = nt->R;
    double *t = nt->tmp;
    for (idx r = 0; r < R; ++r) t[r] = -(nt->w[r] * nt->rp[r] - rc[r]) * nt->inv_s[r];
    for (idx j = 0; j < n; ++j) dz[j] = -nt->rd[j];
    gt_add(R, nt->d, nt->node, nt->coef, t, dz);
    for (idx j = 0; j < n; ++j)
        if (nt->fixed[j]) dz[j] = 0.0;
    band_solve(nt->L, nt->inv, n, nt->k, dz);
    g_times(R, nt->d, nt->node, nt->coef, dz, ds);
    for (idx r = 0; r < R; ++r) {
        ds[r] = -nt->rp[r] - ds[r];
        dw[r] = (-rc[r] - nt->w[r] * ds[r]) * nt->inv_s[r];
    }
}

static idx ipm_iterate(idx N, idx d, idx k, const double *abP, const double *q, idx R,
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
    double *inv_s = malloc(sizeof(double) * R);
    idx status = -3;
    if (!M || !rd || !dz || !inv || !rp || !rc || !dsa || !dwa || !ds || !dw || !tmp || !inv_s) {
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
        for (idx r = 0; r < R; ++r) inv_s[r] = 1.0 / s[r]; /* one division per row */
        add_gdg(R, d, n, node, coef, w, inv_s, M);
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
        newton_t nt = {n, k, R, d, node, coef, fixed, M, inv, rd, rp, w, s, inv_s, tmp};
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
    free(inv_s);
    return status;
}

/* ----------------------------------------------------------------- the KKT residual */

/* certificate.kkt_residual in one pass over A and one over P (CSR, 32-bit indices), the
 * same arithmetic: the largest of the scaled primal infeasibility, stationarity,
 * complementarity and multiplier-sign violations of (v, y) for
 *     min 1/2 v'Pv + q'v  s.t.  l <= Av <= u   (u >= inf/2, l <= -inf/2: no bound).
 * NaN when any quantity is NaN (every caller compares with <=: a refusal). */
static double kkt_residual(idx m, idx n, const int32_t *Ap, const int32_t *Ai,
                           const double *Ax, const int32_t *Pp, const int32_t *Pi,
                           const double *Px, const double *q, const double *l,
                           const double *u, const double *v, const double *y, double inf,
                           double *aty) {
    int nan_seen = 0;
    double bmax = 0.0, primal = 0.0, comp = 0.0, sign_bad = 0.0, ymax = 0.0;
    for (idx j = 0; j < n; ++j) aty[j] = 0.0;
    for (idx i = 0; i < m; ++i) {
        double av = 0.0;
        const double yi = y[i];
        for (int32_t p = Ap[i]; p < Ap[i + 1]; ++p) {
            av += Ax[p] * v[Ai[p]];
            aty[Ai[p]] += Ax[p] * yi;
        }
        const double li = l[i], ui = u[i];
        const int fin_u = ui < inf / 2, fin_l = li > -inf / 2;
        if (fin_u && fabs(ui) > bmax) bmax = fabs(ui);
        if (fin_l && fabs(li) > bmax) bmax = fabs(li);
        double viol = av - ui;
        if (li - av > viol) viol = li - av;
        if (isnan(viol) || isnan(yi)) nan_seen = 1;
        if (viol > primal) primal = viol;
        const double ypos = yi > 0.0 ? yi : 0.0, yneg = yi < 0.0 ? -yi : 0.0;
        const double c = ypos * (fin_u ? fabs(ui - av) : 0.0) + yneg * (fin_l ? fabs(av - li) : 0.0);
        const double bad = (fin_u ? 0.0 : ypos) + (fin_l ? 0.0 : yneg);
        if (isnan(c)) nan_seen = 1;
        if (c > comp) comp = c;
        if (bad > sign_bad) sign_bad = bad;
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

/* ----------------------------------------------------------------- the Python binding */

static int check(Py_buffer *b, Py_ssize_t count, Py_ssize_t item, const char *what) {
    if (b->len != count * item) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd items of %zd bytes", what, count,
                     item);
        return -1;
    }
    return 0;
}

static PyObject *py_iterate(PyObject *self, PyObject *args) {
    (void)self;
    Py_ssize_t N, d, k, max_iter;
    double tol, scale_h, scale_q;
    Py_buffer abP, q, node, coef, h, fixed, z, s, w;
    if (!PyArg_ParseTuple(args, "nnny*y*y*y*y*y*w*w*w*dddn", &N, &d, &k, &abP, &q, &node,
                          &coef, &h, &fixed, &z, &s, &w, &tol, &scale_h, &scale_q,
                          &max_iter))
        return NULL;
    Py_buffer *all[] = {&abP, &q, &node, &coef, &h, &fixed, &z, &s, &w};
    PyObject *out = NULL;
    Py_ssize_t n = N * d, R = h.len / (Py_ssize_t)sizeof(double);
    if (N < 1 || d < 1 || k < 0 || check(&abP, (k + 1) * n, sizeof(double), "abP") ||
        check(&q, n, sizeof(double), "q") || check(&node, R, sizeof(int64_t), "node") ||
        check(&coef, R * d, sizeof(double), "coef") || check(&h, R, sizeof(double), "h") ||
        check(&fixed, n, 1, "fixed") || check(&z, n, sizeof(double), "z") ||
        check(&s, R, sizeof(double), "s") || check(&w, R, sizeof(double), "w")) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "bad sizes");
        goto done;
    }
    const int64_t *nodes = node.buf;
    for (Py_ssize_t r = 0; r < R; ++r)
        if (nodes[r] < 0 || nodes[r] >= N) {
            PyErr_SetString(PyExc_ValueError, "node out of range");
            goto done;
        }
    idx status;
    Py_BEGIN_ALLOW_THREADS
    status = ipm_iterate(N, d, k, abP.buf, q.buf, R, node.buf, coef.buf, h.buf, fixed.buf,
                         z.buf, s.buf, w.buf, tol, scale_h, scale_q, max_iter);
    Py_END_ALLOW_THREADS
    out = PyLong_FromLongLong((long long)status);
done:
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); ++i) PyBuffer_Release(all[i]);
    return out;
}


static int csr_ok(Py_buffer *p, Py_buffer *i, Py_buffer *x, Py_ssize_t rows, Py_ssize_t cols,
                  const char *what) {
    /* indptr of rows + 1 int32 from 0, non-decreasing; indices int32 in [0, cols) */
    if (p->len != (rows + 1) * (Py_ssize_t)sizeof(int32_t) || i->len % sizeof(int32_t) ||
        x->len % sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "%s: not a CSR matrix of %zd rows", what, rows);
        return -1;
    }
    const int32_t *ptr = p->buf, *ind = i->buf;
    Py_ssize_t nnz = i->len / (Py_ssize_t)sizeof(int32_t);
    if (x->len / (Py_ssize_t)sizeof(double) != nnz || ptr[0] != 0 || ptr[rows] != nnz) {
        PyErr_Format(PyExc_ValueError, "%s: inconsistent CSR arrays", what);
        return -1;
    }
    for (Py_ssize_t r = 0; r < rows; ++r)
        if (ptr[r + 1] < ptr[r]) {
            PyErr_Format(PyExc_ValueError, "%s: indptr decreases", what);
            return -1;
        }
    for (Py_ssize_t k = 0; k < nnz; ++k)
        if (ind[k] < 0 || ind[k] >= cols) {
            PyErr_Format(PyExc_ValueError, "%s: column index out of range", what);
            return -1;
        }
    return 0;
}

static PyObject *py_kkt_residual(PyObject *self, PyObject *args) {
    (void)self;
    double inf;
    Py_buffer Ap, Ai, Ax, Pp, Pi, Px, q, l, u, v, y;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*y*y*y*y*y*d", &Ap, &Ai, &Ax, &Pp, &Pi, &Px, &q,
                          &l, &u, &v, &y, &inf))
        return NULL;
    Py_buffer *all[] = {&Ap, &Ai, &Ax, &Pp, &Pi, &Px, &q, &l, &u, &v, &y};
    PyObject *out = NULL;
    double *work = NULL;
    Py_ssize_t n = q.len / (Py_ssize_t)sizeof(double), m = l.len / (Py_ssize_t)sizeof(double);
    if (check(&q, n, sizeof(double), "q") || check(&l, m, sizeof(double), "l") ||
        check(&u, m, sizeof(double), "u") || check(&v, n, sizeof(double), "v") ||
        check(&y, m, sizeof(double), "y") || csr_ok(&Ap, &Ai, &Ax, m, n, "A") ||
        csr_ok(&Pp, &Pi, &Px, n, n, "P"))
        goto done;
    work = malloc(sizeof(double) * (n > 0 ? n : 1));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    double r;
    Py_BEGIN_ALLOW_THREADS
    r = kkt_residual(m, n, Ap.buf, Ai.buf, Ax.buf, Pp.buf, Pi.buf, Px.buf, q.buf, l.buf, u.buf,
                     v.buf, y.buf, inf, work);
    Py_END_ALLOW_THREADS
    out = PyFloat_FromDouble(r);
done:
    free(work);
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); ++i) PyBuffer_Release(all[i]);
    return out;
}

static PyMethodDef methods[] = {
    {"iterate", py_iterate, METH_VARARGS,
     "iterate(N, d, k, abP, q, node, coef, h, fixed, z, s, w, tol, scale_h, scale_q, "
     "max_iter) -> status: the interior-point iteration in place on z, s, w."},
    {"kkt_residual", py_kkt_residual, METH_VARARGS,
     "kkt_residual(Ap, Ai, Ax, Pp, Pi, Px, q, l, u, v, y, inf) -> float: the KKT "
     "certificate's residual (A, P in CSR with int32 indices)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_ipm_kernel",
    "The structured interior-point iteration and the KKT residual, compiled at build time.",
    -1, methods,
};

PyMODINIT_FUNC PyInit__ipm_kernel(void) { return PyModule_Create(&module); }
