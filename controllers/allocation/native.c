/* The fast path of redundant and unique layouts in C (see controllers/allocation/native.py, which compiles it).

   mrctrl_native_solve: the lexicographic problem when the closed-form command is outside the limits.
   K working rotors, rank R (R <= K <= 64, R <= 6; R = K: unique layouts, L1's optimum unique), scaled units. Inputs:
     c (R): the request's wrench coordinates; lb (K), ub (K): the bounds;
     x_s (K): the command closest to the preferred one meeting the request, limits ignored (the warm start);
     data: M (R x K, column-major: the wrench coordinates of the commands, U'A_w), Q (K x R, column-major:
           an orthonormal basis of the row space), xp (K: the preferred command), T (R x R, column-major: Q'Cy),
           tolerance (the attainment tolerance of the request, scaled).
   Output (K + 3): [x (K); certificate; violation; ok]. ok = 0: no answer here (the caller runs the CasADi/DAQP
   path instead; out[K] then holds the reason: 1 L1, 2 stage A, 3 attained within the tolerance only, 4 L2);
   ok = 1: x is the lexicographic optimum, within the bounds by construction:

   L1  min 0.5 |M x - c|^2 s.t. lb <= x <= ub, by a bounded-variable Lawson-Hanson active-set method (every
       variable at a bound at the start, on the side of the clipped x_s; one variable freed per outer iteration,
       the free columns always linearly independent, so at most R free; each subproblem a small least squares by
       Householder QR of M_F, never the normal equations).
   then, if L1 met the request (max |M x1 - c| within 1e-12 relative: attainable), stage A:
       min 0.5 |x - xp|^2 s.t. Q'x = T c, lb <= x <= ub;
   otherwise (not attainable by more than the tolerance) L2, the tie-break among L1's optima:
       min 0.5 |x - xp|^2 s.t. Q'x = Q'x1, lb <= x <= ub, over the rotors whose L1 gradient vanishes (every other
       rotor sits at the same bound in every L1 optimum), skipped when their columns of M are independent (then
       L1's optimum is unique);
   both by a semismooth Newton method on the R dual variables: x(lam) = clip(xp - Q lam) is optimal for the
   projection with right-hand side Q'x(lam), so the only optimality condition left is |Q'x(lam) - d| <= 1e-14
   (relative; 1e-12 when no further step improves it), reported as the violation. Requests attained only within
   the attainment tolerance (1e-12 < gap <= tolerance), a projection that does not converge (e.g. an infeasible
   stage A) and any iteration limit give ok = 0. Nothing is kept between calls: the answer depends on the
   request alone.

   mrctrl_native_call (below): the whole call around it. */

#ifndef K
#error "K (working rotors) must be defined"
#endif
#ifndef R
#error "R (rank) must be defined"
#endif

#define MRN_ND (R * K + K * R + K + R * R + 1)
#define MRN_AT_LOWER 0
#define MRN_AT_UPPER 1
#define MRN_FREE 2
#define MRN_FIXED 3

static double mrn_abs(double a) { return a < 0 ? -a : a; }
static double mrn_clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* least squares min |A z - b| for A (R x f, column j = M's column idx[j]), f <= R; 0 on success, 1 if the
   columns are numerically dependent */
static int mrn_ls(const double *M, const int *idx, int f, const double *b, double *z) {
  double A[R][R], y[R], v[R];
  int i, j, l;
  for (j = 0; j < f; ++j)
    for (i = 0; i < R; ++i) A[j][i] = M[i + R * idx[j]];  /* A[j] is column j */
  for (i = 0; i < R; ++i) y[i] = b[i];
  for (j = 0; j < f; ++j) {
    double norm = 0, colnorm = 0, alpha, vnorm2 = 0, s;
    for (i = 0; i < R; ++i) colnorm += A[j][i] * A[j][i];
    for (i = j; i < R; ++i) norm += A[j][i] * A[j][i];
    norm = sqrt(norm);
    colnorm = sqrt(colnorm);
    if (!(norm > 1e-10 * colnorm) || !(colnorm > 0)) return 1;
    alpha = A[j][j] > 0 ? -norm : norm;
    for (i = 0; i < R; ++i) v[i] = i < j ? 0 : A[j][i];
    v[j] -= alpha;
    for (i = j; i < R; ++i) vnorm2 += v[i] * v[i];
    if (!(vnorm2 > 0)) return 1;
    for (l = j; l < f; ++l) {
      s = 0;
      for (i = j; i < R; ++i) s += v[i] * A[l][i];
      s = 2 * s / vnorm2;
      for (i = j; i < R; ++i) A[l][i] -= s * v[i];
    }
    s = 0;
    for (i = j; i < R; ++i) s += v[i] * y[i];
    s = 2 * s / vnorm2;
    for (i = j; i < R; ++i) y[i] -= s * v[i];
  }
  for (j = f - 1; j >= 0; --j) {
    double s = y[j];
    for (l = j + 1; l < f; ++l) s -= A[l][j] * z[l];
    z[j] = s / A[j][j];
    if (!(mrn_abs(z[j]) < 1e300)) return 1;
  }
  return 0;
}

/* L1 by bounded-variable Lawson-Hanson; x, state in/out; returns 0 on convergence */
static int mrn_bvls(const double *M, const double *c, const double *lb, const double *ub, double *x, int *state,
                    double tolw) {
  int F[R], nf = 0, i, j, a, outer, inner, skip[K];
  double res[R], b[R], z[R];
  for (i = 0; i < K; ++i) skip[i] = 0;
  for (outer = 0; outer < 4 * K + 20; ++outer) {
    int best = -1;
    double wbest = tolw;
    for (a = 0; a < R; ++a) {
      double s = c[a];
      for (i = 0; i < K; ++i) s -= M[a + R * i] * x[i];
      res[a] = s;
    }
    if (nf < R) {
      for (i = 0; i < K; ++i) {
        double w = 0;
        if (skip[i] || state[i] == MRN_FREE || state[i] == MRN_FIXED) continue;
        for (a = 0; a < R; ++a) w += M[a + R * i] * res[a];
        if (state[i] == MRN_AT_UPPER) w = -w;
        if (w > wbest) { wbest = w; best = i; }
      }
    }
    if (best < 0) return 0;  /* no bound variable can decrease the objective (or R columns fit exactly) */
    state[best] = MRN_FREE;
    F[nf++] = best;
    for (inner = 0;; ++inner) {  /* inner loop: the least squares on F, stepping back into the box */
      int inside = 1, first = inner == 0;
      double alpha = 1;
      for (a = 0; a < R; ++a) {
        double s = c[a];
        for (i = 0; i < K; ++i)
          if (state[i] != MRN_FREE) s -= M[a + R * i] * x[i];
        b[a] = s;
      }
      if (mrn_ls(M, F, nf, b, z)) {
        if (!first) return 1;
        state[best] = x[best] <= lb[best] ? MRN_AT_LOWER : MRN_AT_UPPER;
        --nf;
        skip[best] = 1;
        break;
      }
      if (first) {  /* the freed variable must move into the box (else roundoff: skip it this time) */
        double zb = z[nf - 1];
        if ((x[best] <= lb[best] && !(zb > lb[best])) || (x[best] >= ub[best] && !(zb < ub[best]))) {
          state[best] = x[best] <= lb[best] ? MRN_AT_LOWER : MRN_AT_UPPER;
          --nf;
          skip[best] = 1;
          break;
        }
      }
      for (j = 0; j < nf; ++j) {
        i = F[j];
        if (z[j] <= lb[i]) {
          double t = (x[i] - lb[i]) / (x[i] - z[j]);
          inside = 0;
          if (t < alpha) alpha = t;
        } else if (z[j] >= ub[i]) {
          double t = (ub[i] - x[i]) / (z[j] - x[i]);
          inside = 0;
          if (t < alpha) alpha = t;
        }
      }
      if (inside) {
        for (j = 0; j < nf; ++j) x[F[j]] = z[j];
        for (i = 0; i < K; ++i) skip[i] = 0;
        break;
      }
      if (alpha < 0) alpha = 0;
      {
        int moved = 0, keep = 0;
        for (j = 0; j < nf; ++j) {
          i = F[j];
          x[i] += alpha * (z[j] - x[i]);
          if (z[j] <= lb[i] && x[i] - lb[i] <= 1e-14 * (ub[i] - lb[i])) {
            x[i] = lb[i]; state[i] = MRN_AT_LOWER; moved = 1;
          } else if (z[j] >= ub[i] && ub[i] - x[i] <= 1e-14 * (ub[i] - lb[i])) {
            x[i] = ub[i]; state[i] = MRN_AT_UPPER; moved = 1;
          } else {
            x[i] = mrn_clamp(x[i], lb[i], ub[i]);
          }
        }
        if (!moved) return 1;
        for (j = 0; j < nf; ++j)
          if (state[F[j]] == MRN_FREE) F[keep++] = F[j];
        nf = keep;
      }
      if (nf == 0) break;
      if (!(++outer < 4 * K + 20)) return 1;
    }
  }
  return 1;
}

/* min 0.5 |x - xp|^2 s.t. Q_S'x_S = d, lb <= x <= ub over the rotors with inS[i] (the others keep x);
   semismooth Newton on the dual; returns 0 when |Q_S'x_S - d| <= tol, or <= loose when no further step helps
   (x within the bounds always) */
static int mrn_proj(const double *Q, const double *xp, const double *lb, const double *ub, const int *inS,
                    const double *d, double *x, double tol, double loose, double *violation) {
  double lam[R], res[R], step[R], lt[R], xt[K], rt[R];
  double phi, J[R][R], L[R][R];
  int it, i, a, b2;
  for (a = 0; a < R; ++a) lam[a] = 0;
  /* phi(lam) = 0.5 |x(lam) - xp|^2 + lam'(Q'x(lam) - d), concave, gradient Q'x(lam) - d */
#define MRN_EVAL(LAM, XX, RES, PHI)                                             \
  do {                                                                          \
    double s_;                                                                  \
    int i_, a_;                                                                 \
    PHI = 0;                                                                    \
    for (a_ = 0; a_ < R; ++a_) RES[a_] = -d[a_];                                \
    for (i_ = 0; i_ < K; ++i_) {                                                \
      if (!inS[i_]) continue;                                                   \
      s_ = xp[i_];                                                              \
      for (a_ = 0; a_ < R; ++a_) s_ -= Q[i_ + K * a_] * LAM[a_];                \
      XX[i_] = mrn_clamp(s_, lb[i_], ub[i_]);                                   \
      PHI += 0.5 * (XX[i_] - xp[i_]) * (XX[i_] - xp[i_]);                       \
      for (a_ = 0; a_ < R; ++a_) RES[a_] += Q[i_ + K * a_] * XX[i_];            \
    }                                                                           \
    for (a_ = 0; a_ < R; ++a_) PHI += LAM[a_] * RES[a_];                        \
  } while (0)
  for (i = 0; i < K; ++i) xt[i] = x[i];
  MRN_EVAL(lam, x, res, phi);
  for (it = 0; it < 60; ++it) {
    double rmax = 0, diag = 0, slope = 0, t = 1;
    int ok = 0, ls;
    for (a = 0; a < R; ++a) rmax = mrn_abs(res[a]) > rmax ? mrn_abs(res[a]) : rmax;
    *violation = rmax;
    if (rmax <= tol) return 0;
    for (a = 0; a < R; ++a)
      for (b2 = 0; b2 <= a; ++b2) J[a][b2] = 0;
    for (i = 0; i < K; ++i) {
      double s = xp[i];
      if (!inS[i]) continue;
      for (a = 0; a < R; ++a) s -= Q[i + K * a] * lam[a];
      if (!(s > lb[i] && s < ub[i])) continue;  /* clipped: no curvature */
      for (a = 0; a < R; ++a)
        for (b2 = 0; b2 <= a; ++b2) J[a][b2] += Q[i + K * a] * Q[i + K * b2];
    }
    for (a = 0; a < R; ++a) diag = J[a][a] > diag ? J[a][a] : diag;
    for (a = 0; a < R; ++a) J[a][a] += 1e-11 * (diag > 1 ? diag : 1);
    /* Cholesky J = L L' and the step J step = res (ascent: step'res > 0) */
    for (a = 0; a < R; ++a) {
      for (b2 = 0; b2 <= a; ++b2) {
        double s = J[a][b2];
        int l;
        for (l = 0; l < b2; ++l) s -= L[a][l] * L[b2][l];
        if (a == b2) {
          if (!(s > 0)) return !(*violation <= loose);
          L[a][a] = sqrt(s);
        } else {
          L[a][b2] = s / L[b2][b2];
        }
      }
    }
    for (a = 0; a < R; ++a) {
      double s = res[a];
      for (b2 = 0; b2 < a; ++b2) s -= L[a][b2] * step[b2];
      step[a] = s / L[a][a];
    }
    for (a = R - 1; a >= 0; --a) {
      double s = step[a];
      for (b2 = a + 1; b2 < R; ++b2) s -= L[b2][a] * step[b2];
      step[a] = s / L[a][a];
    }
    for (a = 0; a < R; ++a) slope += step[a] * res[a];
    for (ls = 0; ls < 40; ++ls) {
      double phit;
      for (a = 0; a < R; ++a) lt[a] = lam[a] + t * step[a];
      MRN_EVAL(lt, xt, rt, phit);
      {
        double rtmax = 0;
        for (a = 0; a < R; ++a) rtmax = mrn_abs(rt[a]) > rtmax ? mrn_abs(rt[a]) : rtmax;
        /* Armijo on the dual, or a halved residual (near the answer phi's rounding hides the ascent) */
        if (phit >= phi + 1e-4 * t * slope || rtmax <= 0.5 * rmax) { ok = 1; phi = phit; break; }
      }
      t *= 0.5;
    }
    if (!ok) return !(*violation <= loose);
    for (a = 0; a < R; ++a) { lam[a] = lt[a]; res[a] = rt[a]; }
    for (i = 0; i < K; ++i)
      if (inS[i]) x[i] = xt[i];
  }
#undef MRN_EVAL
  return !(*violation <= loose);
}

static int mrctrl_native_solve(const double *c, const double *lb, const double *ub, const double *xs,
                               const double *data, double *out) {
  const double *M = data, *Q = data + R * K, *xp = data + 2 * R * K, *T = data + 2 * R * K + K;
  const double tolerance = data[2 * R * K + K + R * R];
  double x[K], d[R], cmax = 0, gap = 0, g[R], violation = 0, tolw;
  int state[K], inS[K], i, a, b2, nS = 0, nfree = 0;
  for (i = 0; i < K + 3; ++i) out[i] = 0;
  for (a = 0; a < R; ++a) cmax = mrn_abs(c[a]) > cmax ? mrn_abs(c[a]) : cmax;
  if (!(cmax < 1e200)) return 0;
  for (i = 0; i < K; ++i) {
    if (!(lb[i] <= ub[i]) || !(mrn_abs(lb[i]) < 1e200) || !(mrn_abs(ub[i]) < 1e200)) return 0;
    if (!(ub[i] > lb[i])) {
      x[i] = lb[i]; state[i] = MRN_FIXED;
    } else if (mrn_clamp(xs[i], lb[i], ub[i]) - lb[i] <= ub[i] - mrn_clamp(xs[i], lb[i], ub[i])) {
      x[i] = lb[i]; state[i] = MRN_AT_LOWER;
    } else {
      x[i] = ub[i]; state[i] = MRN_AT_UPPER;
    }
  }
  tolw = 1e-13 * (1 + cmax);
  if (mrn_bvls(M, c, lb, ub, x, state, tolw)) { out[K] = 1; return 0; }
  for (a = 0; a < R; ++a) {
    double s = -c[a];
    for (i = 0; i < K; ++i) s += M[a + R * i] * x[i];
    g[a] = s;  /* M x1 - c */
    gap = mrn_abs(s) > gap ? mrn_abs(s) : gap;
  }
  if (gap <= 1e-12 * (1 + cmax)) {  /* attainable: stage A */
    for (a = 0; a < R; ++a) {
      double s = 0;
      for (b2 = 0; b2 < R; ++b2) s += T[a + R * b2] * c[b2];
      d[a] = s;
    }
    for (i = 0; i < K; ++i) inS[i] = state[i] != MRN_FIXED;
    if (mrn_proj(Q, xp, lb, ub, inS, d, x, 1e-14 * (1 + cmax), 1e-12 * (1 + cmax), &violation)) { out[K] = 2; return 0; }
  } else if (gap <= tolerance) {
    out[K] = 3;
    return 0;  /* attained within the tolerance only: the DAQP levels decide (stage A may be infeasible) */
  } else {
    /* L2 over the rotors whose L1 gradient M_i'(M x1 - c) vanishes */
    double gmax = 0;
    for (a = 0; a < R; ++a) gmax = mrn_abs(g[a]) > gmax ? mrn_abs(g[a]) : gmax;
    for (i = 0; i < K; ++i) {
      double s = 0, colnorm = 0;
      inS[i] = 0;
      if (state[i] == MRN_FIXED) continue;
      if (state[i] == MRN_FREE) { inS[i] = 1; ++nS; ++nfree; continue; }
      for (a = 0; a < R; ++a) { s += M[a + R * i] * g[a]; colnorm += M[a + R * i] * M[a + R * i]; }
      if (mrn_abs(s) <= 1e-9 * sqrt(colnorm) * gmax) { inS[i] = 1; ++nS; }
    }
    if (nS > nfree && nS <= R) {  /* L1's optimum is still unique if the columns of S are independent */
      int idx[R], j = 0;
      double bb[R], zz[R];
      for (i = 0; i < K; ++i)
        if (inS[i]) idx[j++] = i;
      for (a = 0; a < R; ++a) bb[a] = 0;
      if (!mrn_ls(M, idx, nS, bb, zz)) nS = nfree;
    }
    if (nS > nfree) {
      for (a = 0; a < R; ++a) {
        double s = 0;
        for (i = 0; i < K; ++i)
          if (inS[i]) s += Q[i + K * a] * x[i];
        d[a] = s;
      }
      if (mrn_proj(Q, xp, lb, ub, inS, d, x, 1e-14 * (1 + cmax), 1e-12 * (1 + cmax), &violation)) { out[K] = 4; return 0; }
    }
  }
  for (i = 0; i < K; ++i) {
    if (!(x[i] >= lb[i] && x[i] <= ub[i])) return 0;
    out[i] = x[i];
  }
  out[K] = 0;
  out[K + 1] = violation / (1 + cmax);
  out[K + 2] = 1;
  return 0;
}

/* ---------------------------------------------------------------------------------------------------------------
   The whole call (N rotors, SLEW 0/1), the same arithmetic as CasadiDaqpBackend._pre / _post: the conditioned
   scaled request, its wrench coordinates c, the bounds (slew limits around the previous command), the closed-form
   command x_s (the answer when within the limits), else the solver above; then the clipped command, the achieved
   wrench, the certificate (the natural residual of the least-squares box QP at the clipped command), the bound
   violation and the attainment error. arg: wrench (6)[, previous (N)], data; res[0] (N + 16): the Function's
   out (N + 15) then ok (0: the caller runs the CasADi/DAQP Function instead). */
#ifdef N
#define MRN_PHYSICAL_LIMIT 1e250
static int mrctrl_native_call(const double *wrench, const double *previous, const double *data, double *out) {
  const double *ws = data, *limit = data + 6, *u_scale = data + 7, *x_min = data + 8, *x_max = x_min + N;
  const double *slew_x = x_max + N, *u_min = slew_x + N, *u_max = u_min + N, *working = u_max + N;
  const double *Ut = working + K, *Xs0 = Ut + R * 6, *Xs1 = Xs0 + K, *A = Xs1 + K * R, *weights = A + 6 * N;
  const double *G = weights + 6, *g0 = G + N * 6, *E = g0 + N, *wrow = E + 6 * N, *solver = wrow + 6;
  double w[6], w_s[6], big = 0, size = 0, lbx[N], ubx[N], c[R], lbk[K], ubk[K], xs[K], xk[K + 3];
  double x[N], xc[N], ax[6], gmax = 0, natural = 0, violation = 0, error = 0, cert = 0, viol = 0, u[N];
  int i, j, a, inside = 1;
  for (i = 0; i < N + 16; ++i) out[i] = 0;
  for (a = 0; a < 6; ++a) {
    w[a] = wrench[a];
    if (!(mrn_abs(w[a]) <= 1.7976931348623157e308)) return 0;  /* non-finite: the caller's path */
    big = mrn_abs(w[a]) > big ? mrn_abs(w[a]) : big;
  }
  if (big > MRN_PHYSICAL_LIMIT)
    for (a = 0; a < 6; ++a) w[a] *= MRN_PHYSICAL_LIMIT / big;
  for (a = 0; a < 6; ++a) {
    w_s[a] = w[a] / ws[a];
    size = mrn_abs(w_s[a]) > size ? mrn_abs(w_s[a]) : size;
  }
  if (size > *limit)
    for (a = 0; a < 6; ++a) w_s[a] *= *limit / size;
  for (i = 0; i < N; ++i) {
    lbx[i] = x_min[i];
    ubx[i] = x_max[i];
#if SLEW
    {
      double p = mrn_clamp(previous[i] / *u_scale, lbx[i], ubx[i]);
      if (!(mrn_abs(previous[i]) <= 1.7976931348623157e308)) return 0;
      lbx[i] = lbx[i] > p - slew_x[i] ? lbx[i] : p - slew_x[i];
      ubx[i] = ubx[i] < p + slew_x[i] ? ubx[i] : p + slew_x[i];
    }
#else
    (void)previous;
    (void)slew_x;
#endif
  }
  for (a = 0; a < R; ++a) {
    double s = 0;
    for (j = 0; j < 6; ++j) s += Ut[a + R * j] * w_s[j];
    c[a] = s;
  }
  for (j = 0; j < K; ++j) {
    int r0 = (int)working[j];
    double s = Xs0[j];
    lbk[j] = lbx[r0];
    ubk[j] = ubx[r0];
    for (a = 0; a < R; ++a) s += Xs1[j + K * a] * c[a];
    xs[j] = s;
    if (!(s - lbk[j] >= 0 && ubk[j] - s >= 0)) inside = 0;
  }
  if (inside) {
    for (j = 0; j < K; ++j) xk[j] = xs[j];
  } else {
    if (mrctrl_native_solve(c, lbk, ubk, xs, solver, xk) || xk[K + 2] != 1) return 0;
    cert = xk[K];
    viol = xk[K + 1];
  }
  for (i = 0; i < N; ++i) x[i] = 0;
  for (j = 0; j < K; ++j) x[(int)working[j]] = xk[j];
  for (i = 0; i < N; ++i) xc[i] = mrn_clamp(x[i], lbx[i], ubx[i]);
  for (a = 0; a < 6; ++a) {
    double s = 0;
    for (i = 0; i < N; ++i) s += A[a + 6 * i] * xc[i];
    ax[a] = s;
  }
  for (i = 0; i < N; ++i) {
    double g = g0[i], gradc = 0, v;
    for (a = 0; a < 6; ++a) {
      g += G[i + N * a] * w_s[a];
      gradc += A[a + 6 * i] * weights[a] * (ax[a] - w_s[a]);
    }
    gmax = mrn_abs(g) > gmax ? mrn_abs(g) : gmax;
    v = mrn_abs(xc[i] - mrn_clamp(xc[i] - gradc, lbx[i], ubx[i]));
    natural = v > natural ? v : natural;
    v = lbx[i] - x[i] > x[i] - ubx[i] ? lbx[i] - x[i] : x[i] - ubx[i];
    violation = (i == 0 || v > violation) ? v : violation;
  }
  natural /= 1 + gmax;
  for (a = 0; a < 6; ++a)
    if (wrow[a] > 0) error = mrn_abs(ax[a] - w_s[a]) > error ? mrn_abs(ax[a] - w_s[a]) : error;
  for (i = 0; i < N; ++i) {
    u[i] = mrn_clamp(xc[i] * *u_scale, u_min[i], u_max[i]);
    out[i] = u[i];
  }
  for (a = 0; a < 6; ++a) {
    double s = 0;
    for (i = 0; i < N; ++i) s += E[a + 6 * i] * u[i];
    out[N + a] = s;
  }
  out[N + 6] = cert > natural ? cert : natural;
  out[N + 7] = viol > violation ? viol : violation;
  out[N + 8] = error;
  for (a = 0; a < 6; ++a) out[N + 9 + a] = wrench[a];
  out[N + 15] = 1;
  return 0;
}
#endif
