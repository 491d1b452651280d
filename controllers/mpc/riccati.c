/* mrctrl: the real-time iteration's QP over its input bounds by Riccati recursions: the QP without the
   inequalities, or with a set of inputs fixed at their bounds, and a primal-dual active-set method over those
   sets (controllers/mpc/riccati.py). Compiled inside the NMPC's step with these defined before it:
     MRCTRL_LQ_N           horizon N
     MRCTRL_LQ_NX          states per stage (12; must be even)
     MRCTRL_LQ_NW          inputs per stage (the working rotors)
     MRCTRL_LQ_ITERATIONS  the most active-set changes a call may allow (0: one solve with the seed's set, no
                           check of it)
     MRCTRL_LQ_IPM         optional (default 0): interior-point iterations after the active-set method used up
                           its changes (below), MRCTRL_LQ_IPM_POLISH (default 10) the changes of its polish
     mrctrl_lq_q[NX], mrctrl_lq_r[NW]   the diagonal stage weights, exact constants
   Arguments, all column-major:
     arg[0] A    (NX x NX N)  stage Jacobians d x_{k+1} / d x_k, stage k in columns k NX .. k NX + NX - 1
     arg[1] B    (NX x NW N)  d x_{k+1} / d u_k over the working rotors
     arg[2] c    (NX x N)     defect: dx_{k+1} = A_k dx_k + B_k du_k + c_k
     arg[3] q    (NX x N)     gradient of the cost in dx_k, k = 1..N (column k - 1)
     arg[4] r    (NW x N)     gradient of the cost in du_k
     arg[5] lo   (NW x N)     lower bounds of du_k
     arg[6] hi   (NW x N)     upper bounds of du_k
     arg[7] seed (NW x N)     the first active set: > 0.5 fixed at hi, < -0.5 fixed at lo, else free
     arg[8] limit (1)         active-set changes allowed in this call (at most MRCTRL_LQ_ITERATIONS)
     arg[9] P    (NX x NX)    the terminal weight, symmetric (an argument: the step's configuration carries it, so
                              that one compiled step serves every set of failed rotors)
   Results:
     res[0] dX    (NX x N)    dx_1 .. dx_N (dx_0 = 0: the measured state)
     res[1] dU    (NW x N)    du_0 .. du_{N-1}
     res[2] lam   (NX x N)    the multipliers of the shooting constraints A_k dx_k + B_k du_k - dx_{k+1} = -c_k
                              (CasADi's sign: H z + g + A' lam + lam_u = 0), from the exact adjoint recursion
     res[3] lam_u (NW x N)    the multipliers of the fixed bounds (> 0 at hi, < 0 at lo; 0 for free inputs)
     res[4] info  (3)         ok (1: every pivot positive, the answer finite and, with MRCTRL_LQ_ITERATIONS > 0,
                              the active set unchanged by its last update), active-set changes made, interior-point
                              iterations made (0: the active-set method answered alone)
   The QP: min sum_k 0.5 du_k' R du_k + r_k' du_k + sum_{k=1}^{N-1} 0.5 dx_k' Q dx_k + q_k' dx_k
                 + 0.5 dx_N' P dx_N + q_N' dx_N   s.t. the shooting constraints and lo <= du <= hi.
   One solve with a set: the fixed inputs are eliminated stage by stage (R is diagonal), a backward Riccati
   pass, a forward pass, the adjoint recursion and the fixed bounds' multipliers. The update (Hintermueller, Ito
   and Kunisch's primal-dual active set method, a semismooth Newton method): a fixed input stays fixed while its
   multiplier has the bound's sign, a free one is fixed at the bound it violates; an unchanged set is the QP's
   KKT point (the step's certificate checks it again).

   The primal-dual update is not monotone: on QPs where most bounds are active and the condensed Hessian is badly
   conditioned (the motor-lag OCP with the rotor limits active on most inputs: 8-430 of 480 inputs free at the
   optimum, condition ~1e11) it wanders between sets, and from any seed it needs tens to hundreds of changes. When it has used
   up its changes (and MRCTRL_LQ_IPM > 0), Mehrotra's predictor-corrector interior-point method runs on the box
   constraints in the inputs' space: the states follow the inputs through the dynamics exactly (a forward pass;
   the reduced gradient g = R u + r + B' lam by the adjoint recursion), and the Newton system
   (H + Sigma) du = rhs of the reduced Hessian H plus the barrier's diagonal Sigma = z_l / s_l + z_h / s_h is one
   Riccati solve of this LQ problem with R + Sigma, no defects and no state gradient: a full solve for the
   predictor, the vector passes over its factors for the corrector (mrctrl_lq_resolve), a step to 0.995 of the
   boundary; it stops when the mean complementarity is below
   MRCTRL_LQ_IPM_MU. Its answer then seeds the active-set method (an input at a bound where its multiplier
   exceeds its slack), which gives the exact minimiser in a few changes. Where that polish fails (a degenerate
   bound), the method continues to a complementarity of MRCTRL_LQ_IPM_TIGHT and its point is the answer, with
   its multipliers, as HPIPM's would be; the step's KKT certificate judges either.

   Every product is written over state-length columns held as NX/2 two-lane vectors (GCC/Clang vector
   extensions: SSE2 on x86-64, NEON on AArch64, scalar code elsewhere), out = sum_l M(:, l) s_l, so that the
   compiler keeps a column in registers. Optional, MRCTRL_LQ_A_COLUMNS and MRCTRL_LQ_B_COLUMNS (initialisers of
   NX and NW unsigned long long): bit l of entry j set where A_k(l, j), B_k(l, j) can be nonzero (the Jacobians'
   structural pattern; the other entries must be exact zeros). The products with A and B skip the rest, and
   A' P A and A' P B are formed as (P A)' A and (P A)' B (P symmetric) so that they too run over A's and B's
   columns: about half of A is zero with motor states, and a third of the Riccati pass goes. The gains of the backward pass are kept in thread-local storage
   (MRCTRL_LQ_STORAGE, overridable). */
#if !defined(__GNUC__)
#error "riccati.c needs the GCC/Clang vector extensions"
#endif
#if defined(__GNUC__) && !defined(__clang__)
/* -O3 for these recursions only (the step around them is built at -O2, its generated code compiles much longer
   at -O3): 21 % off a Riccati solve at N = 80 with 18 states on the CI-class machine */
#pragma GCC push_options
#pragma GCC optimize("O3")
#endif
#if MRCTRL_LQ_NX % 2 != 0
#error "riccati.c: MRCTRL_LQ_NX must be even"
#endif
#ifndef MRCTRL_LQ_STORAGE
#define MRCTRL_LQ_STORAGE static __thread
#endif
#define LQ_NX MRCTRL_LQ_NX
#define LQ_NW MRCTRL_LQ_NW
#define LQ_N MRCTRL_LQ_N
#define LQ_NV (LQ_NX / 2)
/* the active-set update's tolerance on a multiplier's sign and on a bound's violation: degenerate bounds (active
   with a zero multiplier) otherwise flip between fixed and free on rounding errors, and the method cycles */
#define MRCTRL_LQ_TOL 1e-12
#ifndef MRCTRL_LQ_IPM
#define MRCTRL_LQ_IPM 0
#endif
#ifndef MRCTRL_LQ_IPM_POLISH
#define MRCTRL_LQ_IPM_POLISH 10
#endif
/* the interior-point method's stop (mean complementarity, in the QP's units), its start (the fraction of each box
   kept between the start and the bounds) and its boxes too narrow to be interior (inputs held at lo) */
#define MRCTRL_LQ_IPM_MU 1e-8
#define MRCTRL_LQ_IPM_TIGHT 1e-12
#define MRCTRL_LQ_IPM_START 0.1
#define MRCTRL_LQ_IPM_NARROW 1e-9

#ifdef MRCTRL_LQ_A_COLUMNS
static const unsigned long long mrctrl_lq_a_columns[LQ_NX] = MRCTRL_LQ_A_COLUMNS;
#define LQ_A_COLUMN(j) mrctrl_lq_a_columns[j]
#else
#define LQ_A_COLUMN(j) (~0ull)
#endif
#ifdef MRCTRL_LQ_B_COLUMNS
static const unsigned long long mrctrl_lq_b_columns[LQ_NW] = MRCTRL_LQ_B_COLUMNS;
#define LQ_B_COLUMN(j) mrctrl_lq_b_columns[j]
#else
#define LQ_B_COLUMN(j) (~0ull)
#endif

typedef double mrctrl_v2 __attribute__((vector_size(16)));

typedef struct { mrctrl_v2 v[LQ_NV]; } mrctrl_col;  /* one state-length column */

MRCTRL_LQ_STORAGE mrctrl_col mrctrl_lq_gain[LQ_N][LQ_NW];  /* K_k' by columns: du_i = K'(:, i) . dx + kff_i */
MRCTRL_LQ_STORAGE double mrctrl_lq_feed[LQ_N][LQ_NW];
MRCTRL_LQ_STORAGE const double *mrctrl_lq_p;  /* the running call's terminal weight (arg[9]) */
MRCTRL_LQ_STORAGE const double *mrctrl_lq_sigma;  /* (NW x N) added to R's diagonal by a solve, or 0 */
#if MRCTRL_LQ_IPM > 0
/* the last solve's factors, for another right-hand side (mrctrl_lq_resolve): L of each stage's input Hessian and
   Y = L^{-1} Hux */
MRCTRL_LQ_STORAGE double mrctrl_lq_chol[LQ_N][LQ_NW * LQ_NW];
MRCTRL_LQ_STORAGE mrctrl_col mrctrl_lq_y[LQ_N][LQ_NW];
/* and the value function of stage k + 1 seen by stage k: P by columns, then p */
MRCTRL_LQ_STORAGE mrctrl_col mrctrl_lq_vp[LQ_N][LQ_NX + 1];
MRCTRL_LQ_STORAGE int mrctrl_lq_keep;  /* 1 while the interior-point phase runs: the solves keep their factors */
#endif

static inline mrctrl_col mrctrl_load(const double *x) {
  mrctrl_col c;
  int i;
  for (i = 0; i < LQ_NV; ++i) __builtin_memcpy(&c.v[i], x + 2 * i, sizeof(mrctrl_v2));
  return c;
}

static inline void mrctrl_store(double *x, const mrctrl_col *c) {
  int i;
  for (i = 0; i < LQ_NV; ++i) __builtin_memcpy(x + 2 * i, &c->v[i], sizeof(mrctrl_v2));
}

/* acc + sum_{l < n} M[l] s[l * stride] */
static inline mrctrl_col mrctrl_combine(mrctrl_col acc, const mrctrl_col *M, const double *s, int stride, int n) {
  int i, l;
  for (l = 0; l < n; ++l) {
    mrctrl_v2 f = {s[l * stride], s[l * stride]};
#pragma GCC unroll 16
    for (i = 0; i < LQ_NV; ++i) acc.v[i] += M[l].v[i] * f;
  }
  return acc;
}

/* acc + sum_{l < NX, bit l of mask} M[l] s[l]: a product with a column s of A or B over its possible nonzeros (the
   terms skipped are exact zeros: the same sum) */
static inline mrctrl_col mrctrl_combine_nz(mrctrl_col acc, const mrctrl_col *M, const double *s,
                                           unsigned long long mask) {
  int i, l;
  for (l = 0; l < LQ_NX; ++l) {
    if (!((mask >> l) & 1ull)) continue;
    mrctrl_v2 f = {s[l], s[l]};
#pragma GCC unroll 16
    for (i = 0; i < LQ_NV; ++i) acc.v[i] += M[l].v[i] * f;
  }
  return acc;
}

static inline double mrctrl_dot(const mrctrl_col *a, const mrctrl_col *b) {
  mrctrl_v2 s = a->v[0] * b->v[0];
  int i;
  for (i = 1; i < LQ_NV; ++i) s += a->v[i] * b->v[i];
  return s[0] + s[1];
}


/* the multipliers of the shooting constraints at the states dX and inputs dU: lam_{N-1} = P dx_N + q_N,
   lam_{k-1} = Q dx_k + q_k + A_k' lam_k (into lam); and per input the row R du + r + B' lam: with `fix`, the
   multipliers of the fixed bounds -(R du + r + B' lam) (the stationarity of a fixed input's row; 0 for a free
   one), without it the reduced gradient of the cost in every input (into out) */
static void mrctrl_lq_adjoint(const double** arg, const double *dX, const double *dU, const signed char *fix,
                              double *lam, double *out) {
  const double *A = arg[0], *B = arg[1], *q = arg[3], *r = arg[4];
  mrctrl_col P[LQ_NX], Ak[LQ_NX], Bk[LQ_NW], x;
  int i, j, k;
  for (j = 0; j < LQ_NX; ++j) P[j] = mrctrl_load(mrctrl_lq_p + j * LQ_NX);
  x = mrctrl_combine(mrctrl_load(q + (LQ_N - 1) * LQ_NX), P, dX + (LQ_N - 1) * LQ_NX, 1, LQ_NX);
  mrctrl_store(lam + (LQ_N - 1) * LQ_NX, &x);
  for (k = LQ_N - 1; k >= 0; --k) {
    const double *ak = A + k * LQ_NX * LQ_NX, *bk = B + k * LQ_NX * LQ_NW;
    mrctrl_col l_k = x;  /* lam_k */
    for (i = 0; i < LQ_NW; ++i) {
      int m = k * LQ_NW + i;
      if (fix && !fix[m]) { out[m] = 0.0; continue; }
      Bk[i] = mrctrl_load(bk + i * LQ_NX);
      if (fix)
        out[m] = -(mrctrl_lq_r[i] * dU[m] + r[m] + mrctrl_dot(Bk + i, &l_k));
      else
        out[m] = mrctrl_lq_r[i] * dU[m] + r[m] + mrctrl_dot(Bk + i, &l_k);
    }
    if (k == 0) break;
    for (j = 0; j < LQ_NX; ++j) Ak[j] = mrctrl_load(ak + j * LQ_NX);
    for (i = 0; i < LQ_NX; ++i)
      lam[(k - 1) * LQ_NX + i] = q[(k - 1) * LQ_NX + i] + mrctrl_lq_q[i] * dX[(k - 1) * LQ_NX + i]
                                 + mrctrl_dot(Ak + i, &l_k);
    x = mrctrl_load(lam + (k - 1) * LQ_NX);
  }
}

/* one solve with the active set `fix` (+1 at hi, -1 at lo, 0 free); returns 0 when a pivot was not positive */
static int mrctrl_lq_solve_set(const double** arg, double** res, const signed char fix[LQ_N][LQ_NW]) {
  const double *A = arg[0], *B = arg[1], *c = arg[2], *q = arg[3], *r = arg[4], *lo = arg[5], *hi = arg[6];
  double *dX = res[0], *dU = res[1], *lam = res[2], *lam_u = res[3];
  mrctrl_col P[LQ_NX], p;                       /* value function of stage k + 1 (P by columns, symmetric) */
  mrctrl_col Ak[LQ_NX], Bk[LQ_NW];              /* the stage's A, B by columns */
  mrctrl_col PA[LQ_NX], PAt[LQ_NX], PB[LQ_NW], Pc, Y[LQ_NW], x, zero, hx_fixed;  /* PAt: (P A)' by columns */
  double Huu[LQ_NW * LQ_NW], L[LQ_NW * LQ_NW], hu[LQ_NW], u[LQ_NW], v[LQ_NW];
  int i, j, l, k, ok = 1;
  for (i = 0; i < LQ_NV; ++i) zero.v[i] = (mrctrl_v2) {0.0, 0.0};
  for (j = 0; j < LQ_NX; ++j) P[j] = mrctrl_load(mrctrl_lq_p + j * LQ_NX);
  p = mrctrl_load(q + (LQ_N - 1) * LQ_NX);
  for (k = LQ_N - 1; k >= 0; --k) {
    const double *ak = A + k * LQ_NX * LQ_NX, *bk = B + k * LQ_NX * LQ_NW;
    mrctrl_col *KT = mrctrl_lq_gain[k];
    double *kff = mrctrl_lq_feed[k];
    int nfix = 0;
#if MRCTRL_LQ_IPM > 0
    if (mrctrl_lq_keep) {
      __builtin_memcpy(mrctrl_lq_vp[k], P, sizeof(P));
      mrctrl_lq_vp[k][LQ_NX] = p;
    }
#endif
    for (j = 0; j < LQ_NX; ++j) Ak[j] = mrctrl_load(ak + j * LQ_NX);
    for (j = 0; j < LQ_NW; ++j) Bk[j] = mrctrl_load(bk + j * LQ_NX);
    /* PA = P A, PB = P B, Pc = P c + p */
    for (j = 0; j < LQ_NX; ++j) PA[j] = mrctrl_combine_nz(zero, P, ak + j * LQ_NX, LQ_A_COLUMN(j));
    for (j = 0; j < LQ_NW; ++j) PB[j] = mrctrl_combine_nz(zero, P, bk + j * LQ_NX, LQ_B_COLUMN(j));
    Pc = mrctrl_combine(p, P, c + k * LQ_NX, 1, LQ_NX);
    /* Huu = R + B' P B, hu = r + B' Pc, and Hux' = A' P B (columns Y[i] = row i of Hux) */
    for (j = 0; j < LQ_NW; ++j) {
      for (i = 0; i <= j; ++i) Huu[j * LQ_NW + i] = mrctrl_dot(Bk + i, PB + j);
      Huu[j * LQ_NW + j] += mrctrl_lq_r[j] + (mrctrl_lq_sigma ? mrctrl_lq_sigma[k * LQ_NW + j] : 0.0);
      hu[j] = r[k * LQ_NW + j] + mrctrl_dot(Bk + j, &Pc);
    }
    for (j = 0; j < LQ_NX; ++j)
      for (i = 0; i < LQ_NX; ++i) PAt[j].v[i / 2][i % 2] = PA[i].v[j / 2][j % 2];
    for (i = 0; i < LQ_NW; ++i) Y[i] = mrctrl_combine_nz(zero, PAt, bk + i * LQ_NX, LQ_B_COLUMN(i));  /* (PA)' B */
    /* the fixed inputs (value v): their effect moves into hu (free rows) and into the gradient in x */
    hx_fixed = zero;
    for (i = 0; i < LQ_NW; ++i) {
      v[i] = fix[k][i] > 0 ? hi[k * LQ_NW + i] : fix[k][i] < 0 ? lo[k * LQ_NW + i] : 0.0;
      nfix += fix[k][i] != 0;
    }
    if (nfix) {
      for (i = 0; i < LQ_NW; ++i) {
        if (!fix[k][i]) continue;
        mrctrl_v2 f = {v[i], v[i]};
        for (l = 0; l < LQ_NV; ++l) hx_fixed.v[l] += Y[i].v[l] * f;
        for (j = 0; j < LQ_NW; ++j)
          if (!fix[k][j]) hu[j] += (j <= i ? Huu[i * LQ_NW + j] : Huu[j * LQ_NW + i]) * v[i];
      }
      for (i = 0; i < LQ_NW; ++i) {
        if (!fix[k][i]) continue;
        Y[i] = zero;
        hu[i] = -v[i];
        for (j = 0; j < LQ_NW; ++j) {
          if (j <= i) Huu[i * LQ_NW + j] = 0.0; else Huu[j * LQ_NW + i] = 0.0;
        }
        Huu[i * LQ_NW + i] = 1.0;
      }
    }
    /* Cholesky Huu = L L' (L lower, column-major; the upper triangle of Huu is read) */
    for (j = 0; j < LQ_NW; ++j) {
      double d = Huu[j * LQ_NW + j];
      for (l = 0; l < j; ++l) d -= L[l * LQ_NW + j] * L[l * LQ_NW + j];
      if (!(d > 0.0)) { ok = 0; d = 1.0; }
      d = sqrt(d);
      L[j * LQ_NW + j] = d;
      for (i = j + 1; i < LQ_NW; ++i) {
        double w = Huu[i * LQ_NW + j];
        for (l = 0; l < j; ++l) w -= L[l * LQ_NW + i] * L[l * LQ_NW + j];
        L[j * LQ_NW + i] = w / d;
      }
    }
    /* Y = L^{-1} Hux, y = L^{-1} hu (forward substitution over the rows of Hux, the columns Y[i]), then
       K = -L'^{-1} Y, kff = -L'^{-1} y (backward substitution) */
    for (i = 0; i < LQ_NW; ++i) {
      mrctrl_col t = Y[i];
      double w = hu[i], inv = 1.0 / L[i * LQ_NW + i];
      for (l = 0; l < i; ++l) {
        mrctrl_v2 f = {L[l * LQ_NW + i], L[l * LQ_NW + i]};
        for (j = 0; j < LQ_NV; ++j) t.v[j] -= f * Y[l].v[j];
        w -= L[l * LQ_NW + i] * hu[l];
      }
      for (j = 0; j < LQ_NV; ++j) Y[i].v[j] = t.v[j] * (mrctrl_v2) {inv, inv};
      hu[i] = w * inv;
    }
#if MRCTRL_LQ_IPM > 0
    if (mrctrl_lq_keep) {
      __builtin_memcpy(mrctrl_lq_chol[k], L, sizeof(L));
      __builtin_memcpy(mrctrl_lq_y[k], Y, sizeof(Y));
    }
#endif
    for (i = LQ_NW - 1; i >= 0; --i) {
      mrctrl_col t = Y[i];
      double w = hu[i], inv = 1.0 / L[i * LQ_NW + i];
      for (l = i + 1; l < LQ_NW; ++l) {
        mrctrl_v2 f = {L[i * LQ_NW + l], L[i * LQ_NW + l]};
        for (j = 0; j < LQ_NV; ++j) t.v[j] -= f * KT[l].v[j];
        w -= L[i * LQ_NW + l] * kff[l];
      }
      for (j = 0; j < LQ_NV; ++j) KT[i].v[j] = t.v[j] * (mrctrl_v2) {inv, inv};
      kff[i] = w * inv;
    }
    for (i = 0; i < LQ_NW; ++i) {
      for (j = 0; j < LQ_NV; ++j) KT[i].v[j] = -KT[i].v[j];
      kff[i] = -kff[i];
    }
    if (k == 0) break;
    /* value of stage k: P = Q + A' P A - Y' Y (A' P A as (P A)' A), p = q + A' Pc + Hux(fixed, :)' v - Y' y */
    for (j = 0; j < LQ_NX; ++j) {
      mrctrl_col col = mrctrl_combine_nz(zero, PAt, ak + j * LQ_NX, LQ_A_COLUMN(j));
      for (l = 0; l < LQ_NW; ++l) {
        double y = Y[l].v[j / 2][j % 2];
        mrctrl_v2 f = {-y, -y};
        for (i = 0; i < LQ_NV; ++i) col.v[i] += Y[l].v[i] * f;
      }
      col.v[j / 2][j % 2] += mrctrl_lq_q[j];
      P[j] = col;
    }
    for (j = 0; j < LQ_NX; ++j)  /* symmetric to rounding: make it exactly so */
      for (i = 0; i < j; ++i) {
        double m = 0.5 * (P[j].v[i / 2][i % 2] + P[i].v[j / 2][j % 2]);
        P[j].v[i / 2][i % 2] = m;
        P[i].v[j / 2][j % 2] = m;
      }
    for (i = 0; i < LQ_NX; ++i) p.v[i / 2][i % 2] = q[(k - 1) * LQ_NX + i] + mrctrl_dot(Ak + i, &Pc);
    for (i = 0; i < LQ_NV; ++i) p.v[i] += hx_fixed.v[i];
    for (l = 0; l < LQ_NW; ++l) {
      mrctrl_v2 f = {-hu[l], -hu[l]};
      for (i = 0; i < LQ_NV; ++i) p.v[i] += Y[l].v[i] * f;
    }
  }
  /* forward pass from dx_0 = 0 (a fixed input is exactly its bound: its gain row is zero) */
  x = zero;
  for (k = 0; k < LQ_N; ++k) {
    const double *ak = A + k * LQ_NX * LQ_NX, *bk = B + k * LQ_NX * LQ_NW;
    const mrctrl_col *KT = mrctrl_lq_gain[k];
    mrctrl_col y;
    for (j = 0; j < LQ_NX; ++j) Ak[j] = mrctrl_load(ak + j * LQ_NX);
    for (j = 0; j < LQ_NW; ++j) Bk[j] = mrctrl_load(bk + j * LQ_NX);
    for (i = 0; i < LQ_NW; ++i) u[i] = fix[k][i] ? mrctrl_lq_feed[k][i] : mrctrl_lq_feed[k][i] + mrctrl_dot(KT + i, &x);
    y = mrctrl_combine(mrctrl_load(c + k * LQ_NX), Ak, (const double *) x.v, 1, LQ_NX);
    y = mrctrl_combine(y, Bk, u, 1, LQ_NW);
    for (i = 0; i < LQ_NW; ++i) dU[k * LQ_NW + i] = u[i];
    mrctrl_store(dX + k * LQ_NX, &y);
    x = y;
  }
  mrctrl_lq_adjoint(arg, dX, dU, (const signed char *) fix, lam, lam_u);
  return ok;
}

/* the primal-dual active-set method from the set `fix` with at most `limit` changes (0: one solve, unchecked);
   returns ok; *changes counts the changes, *exhausted says the limit stopped it */
static int mrctrl_lq_active_set(const double** arg, double** res, signed char fix[LQ_N][LQ_NW], int limit,
                                int *changes, int *exhausted) {
  const double *lo = arg[5], *hi = arg[6];
  const double *dU = res[1], *lam_u = res[3];
  int i, k, ok, it;
  *exhausted = 0;
  for (it = 0;; ++it) {
    int changed = 0;
    ok = mrctrl_lq_solve_set(arg, res, (const signed char (*)[LQ_NW]) fix);
    if (limit == 0 || !ok) break;
    for (k = 0; k < LQ_N; ++k)
      for (i = 0; i < LQ_NW; ++i) {
        int m = k * LQ_NW + i, f = fix[k][i];
        double du = dU[m], l = lam_u[m];
        int g = f > 0 ? (l >= -MRCTRL_LQ_TOL ? 1 : 0) : f < 0 ? (l <= MRCTRL_LQ_TOL ? -1 : 0)
                : du > hi[m] + MRCTRL_LQ_TOL ? 1 : du < lo[m] - MRCTRL_LQ_TOL ? -1 : 0;
        if (g != f) { fix[k][i] = (signed char) g; changed = 1; }
      }
    if (!changed) break;
    ++*changes;
    if (it == limit) { ok = 0; *exhausted = 1; break; }
  }
  return ok;
}

#if MRCTRL_LQ_IPM > 0
#define LQ_NU_ALL (LQ_N * LQ_NW)
MRCTRL_LQ_STORAGE double mrctrl_ip_u[LQ_NU_ALL], mrctrl_ip_g[LQ_NU_ALL], mrctrl_ip_zl[LQ_NU_ALL],
    mrctrl_ip_zh[LQ_NU_ALL], mrctrl_ip_sig[LQ_NU_ALL], mrctrl_ip_r[LQ_NU_ALL], mrctrl_ip_da[LQ_NU_ALL],
    mrctrl_ip_rl[LQ_NU_ALL], mrctrl_ip_rh[LQ_NU_ALL], mrctrl_ip_zero_u[LQ_NU_ALL], mrctrl_ip_x[LQ_N * LQ_NX],
    mrctrl_ip_l[LQ_N * LQ_NX], mrctrl_ip_zero_x[LQ_N * LQ_NX];

/* the reduced gradient g = R u + r + B_k' lam_k of the QP's cost at the inputs u: the states by the forward pass
   from dx_0 = 0, the multipliers by the adjoint recursion */
static void mrctrl_lq_gradient(const double** arg, const double *u, double *x, double *l, double *g) {
  const double *A = arg[0], *B = arg[1], *c = arg[2];
  mrctrl_col Ak[LQ_NX], Bk[LQ_NW], y;
  int i, j, k;
  for (i = 0; i < LQ_NV; ++i) y.v[i] = (mrctrl_v2) {0.0, 0.0};
  for (k = 0; k < LQ_N; ++k) {
    const double *ak = A + k * LQ_NX * LQ_NX, *bk = B + k * LQ_NX * LQ_NW;
    for (j = 0; j < LQ_NX; ++j) Ak[j] = mrctrl_load(ak + j * LQ_NX);
    for (j = 0; j < LQ_NW; ++j) Bk[j] = mrctrl_load(bk + j * LQ_NX);
    y = mrctrl_combine(mrctrl_load(c + k * LQ_NX), Ak, (const double *) y.v, 1, LQ_NX);
    y = mrctrl_combine(y, Bk, u + k * LQ_NW, 1, LQ_NW);
    mrctrl_store(x + k * LQ_NX, &y);
  }
  mrctrl_lq_adjoint(arg, x, u, 0, l, g);
}

/* the last solve (mrctrl_lq_solve_set) again with the input gradient r, no defects, no state gradient and the same
   inputs fixed at 0: the backward pass over the vectors only (the factors kept), then the forward pass into du */
static void mrctrl_lq_resolve(const double** arg, const double *r, const signed char fix[LQ_N][LQ_NW], double *du) {
  const double *A = arg[0], *B = arg[1];
  mrctrl_col p, Bk[LQ_NW], Ak[LQ_NX], x, zero;
  double y[LQ_NW], kff[LQ_N][LQ_NW];
  int i, j, l, k;
  for (i = 0; i < LQ_NV; ++i) zero.v[i] = (mrctrl_v2) {0.0, 0.0};
  p = zero;
  for (k = LQ_N - 1; k >= 0; --k) {
    const double *ak = A + k * LQ_NX * LQ_NX, *bk = B + k * LQ_NX * LQ_NW, *L = mrctrl_lq_chol[k];
    const mrctrl_col *Y = mrctrl_lq_y[k];
    for (j = 0; j < LQ_NW; ++j) {
      Bk[j] = mrctrl_load(bk + j * LQ_NX);
      y[j] = fix[k][j] ? 0.0 : r[k * LQ_NW + j] + mrctrl_dot(Bk + j, &p);
    }
    for (i = 0; i < LQ_NW; ++i) {  /* y = L^{-1} hu */
      double w = y[i];
      for (l = 0; l < i; ++l) w -= L[l * LQ_NW + i] * y[l];
      y[i] = w / L[i * LQ_NW + i];
    }
    for (i = LQ_NW - 1; i >= 0; --i) {  /* kff = -L'^{-1} y */
      double w = y[i];
      for (l = i + 1; l < LQ_NW; ++l) w -= L[i * LQ_NW + l] * (-kff[k][l]);
      kff[k][i] = -(w / L[i * LQ_NW + i]);
    }
    if (k == 0) break;
    for (j = 0; j < LQ_NX; ++j) Ak[j] = mrctrl_load(ak + j * LQ_NX);
    for (i = 0; i < LQ_NX; ++i) x.v[i / 2][i % 2] = mrctrl_dot(Ak + i, &p);
    p = x;  /* p = A' p - Y' y */
    for (l = 0; l < LQ_NW; ++l) {
      mrctrl_v2 f = {-y[l], -y[l]};
      for (i = 0; i < LQ_NV; ++i) p.v[i] += Y[l].v[i] * f;
    }
  }
  x = zero;
  for (k = 0; k < LQ_N; ++k) {
    const double *ak = A + k * LQ_NX * LQ_NX, *bk = B + k * LQ_NX * LQ_NW;
    const mrctrl_col *KT = mrctrl_lq_gain[k];
    double u[LQ_NW];
    for (j = 0; j < LQ_NX; ++j) Ak[j] = mrctrl_load(ak + j * LQ_NX);
    for (j = 0; j < LQ_NW; ++j) Bk[j] = mrctrl_load(bk + j * LQ_NX);
    for (i = 0; i < LQ_NW; ++i) u[i] = fix[k][i] ? 0.0 : kff[k][i] + mrctrl_dot(KT + i, &x);
    x = mrctrl_combine(zero, Ak, (const double *) x.v, 1, LQ_NX);
    x = mrctrl_combine(x, Bk, u, 1, LQ_NW);
    for (i = 0; i < LQ_NW; ++i) du[k * LQ_NW + i] = u[i];
  }
}

/* the largest step in (0, 1] that keeps v + a dv >= 0 */
static inline double mrctrl_ip_step(double a, double v, double dv) {
  return dv < 0.0 && -v / dv < a ? -v / dv : a;
}

/* Mehrotra's interior-point method on the input boxes (header comment); leaves in `fix` the active set its answer
   indicates (at a bound where the bound's multiplier exceeds its slack); returns the iterations made, or -1 when
   a Newton solve had a non-positive pivot or its answer was not finite. */
static int mrctrl_lq_ipm(const double** arg, double** res, signed char fix[LQ_N][LQ_NW], double mu_stop,
                         int resume) {
  const double *lo = arg[5], *hi = arg[6];
  double *u = mrctrl_ip_u, *g = mrctrl_ip_g, *zl = mrctrl_ip_zl, *zh = mrctrl_ip_zh, *sig = mrctrl_ip_sig;
  double *rr = mrctrl_ip_r, *da = mrctrl_ip_da, *rl = mrctrl_ip_rl, *rh = mrctrl_ip_rh, *du = res[1];
  const double *newton[7] = {arg[0], arg[1], mrctrl_ip_zero_x, mrctrl_ip_zero_x, mrctrl_ip_r, mrctrl_ip_zero_u,
                             mrctrl_ip_zero_u};
  signed char *f = (signed char *) fix;
  int i, it, m = 0, failed = 0;
  for (i = 0; i < LQ_N * LQ_NX; ++i) mrctrl_ip_zero_x[i] = 0.0;
  for (i = 0; i < LQ_NU_ALL; ++i) {
    double w = hi[i] - lo[i], keep = MRCTRL_LQ_IPM_START * w;
    mrctrl_ip_zero_u[i] = 0.0;
    f[i] = (signed char) (w <= MRCTRL_LQ_IPM_NARROW ? -1 : 0);  /* a narrow box: held at lo (du = 0 below) */
    m += !f[i];
    if (resume) continue;
    u[i] = f[i] ? lo[i] : 0.0 < lo[i] + keep ? lo[i] + keep : 0.0 > hi[i] - keep ? hi[i] - keep : 0.0;
    zl[i] = zh[i] = f[i] ? 0.0 : 1.0;
  }
  if (!m) m = 1;
  for (it = 0; it < MRCTRL_LQ_IPM; ++it) {
    double mu = 0.0, mu_aff = 0.0, a = 1.0, sigma, check = 0.0;
    mrctrl_lq_gradient(arg, u, mrctrl_ip_x, mrctrl_ip_l, g);
    for (i = 0; i < LQ_NU_ALL; ++i)
      if (!f[i]) mu += (u[i] - lo[i]) * zl[i] + (hi[i] - u[i]) * zh[i];
    mu /= 2.0 * m;
    if (!(mu >= mu_stop)) break;  /* converged, or not finite (the polish then fails) */
    for (i = 0; i < LQ_NU_ALL; ++i) {
      sig[i] = f[i] ? 0.0 : zl[i] / (u[i] - lo[i]) + zh[i] / (hi[i] - u[i]);
      rr[i] = f[i] ? 0.0 : g[i];  /* the predictor: (H + Sigma) du = -g */
    }
    mrctrl_lq_sigma = sig;
    if (!mrctrl_lq_solve_set(newton, res, (const signed char (*)[LQ_NW]) fix)) { failed = 1; break; }
    for (i = 0; i < LQ_NU_ALL; ++i) {
      double sl = u[i] - lo[i], sh = hi[i] - u[i];
      da[i] = f[i] ? 0.0 : du[i];
      if (f[i]) continue;
      a = mrctrl_ip_step(a, sl, da[i]);
      a = mrctrl_ip_step(a, sh, -da[i]);
      a = mrctrl_ip_step(a, zl[i], -zl[i] - zl[i] * da[i] / sl);
      a = mrctrl_ip_step(a, zh[i], -zh[i] + zh[i] * da[i] / sh);
    }
    for (i = 0; i < LQ_NU_ALL; ++i) {
      double sl = u[i] - lo[i], sh = hi[i] - u[i];
      if (f[i]) continue;
      mu_aff += (sl + a * da[i]) * (zl[i] - a * (zl[i] + zl[i] * da[i] / sl))
                + (sh - a * da[i]) * (zh[i] - a * (zh[i] - zh[i] * da[i] / sh));
    }
    sigma = mu_aff / (2.0 * m) / mu;
    sigma = sigma * sigma * sigma;
    /* the corrector: targets rl = sigma mu - ds_l dz_l, rh = sigma mu - ds_h dz_h of the affine step, and
       (H + Sigma) du = -(g - rl / s_l + rh / s_h) */
    for (i = 0; i < LQ_NU_ALL; ++i) {
      double sl = u[i] - lo[i], sh = hi[i] - u[i];
      if (f[i]) { rr[i] = 0.0; continue; }
      rl[i] = sigma * mu + da[i] * (zl[i] + zl[i] * da[i] / sl);
      rh[i] = sigma * mu + da[i] * (-zh[i] + zh[i] * da[i] / sh);
      rr[i] = g[i] - rl[i] / sl + rh[i] / sh;
    }
    mrctrl_lq_resolve(newton, rr, (const signed char (*)[LQ_NW]) fix, du);  /* the same matrix: its factors */
    a = 1.0;
    for (i = 0; i < LQ_NU_ALL; ++i) {
      double sl = u[i] - lo[i], sh = hi[i] - u[i];
      if (f[i]) continue;
      da[i] = du[i];
      rl[i] = (rl[i] - sl * zl[i] - zl[i] * da[i]) / sl;  /* dz_l */
      rh[i] = (rh[i] - sh * zh[i] + zh[i] * da[i]) / sh;  /* dz_h */
      a = mrctrl_ip_step(a, sl, da[i]);
      a = mrctrl_ip_step(a, sh, -da[i]);
      a = mrctrl_ip_step(a, zl[i], rl[i]);
      a = mrctrl_ip_step(a, zh[i], rh[i]);
    }
    a = a < 1.0 ? 0.995 * a : 1.0;
    for (i = 0; i < LQ_NU_ALL; ++i) {
      if (f[i]) continue;
      u[i] += a * da[i];
      zl[i] += a * rl[i];
      zh[i] += a * rh[i];
      check += u[i] + zl[i] + zh[i];
    }
    if (!(check - check == 0.0)) { failed = 1; break; }
  }
  mrctrl_lq_sigma = 0;
  if (failed) return -1;
  for (i = 0; i < LQ_NU_ALL; ++i)
    if (!f[i]) f[i] = (signed char) (zh[i] > hi[i] - u[i] ? 1 : zl[i] > u[i] - lo[i] ? -1 : 0);
  return it;
}

/* the multipliers of the last solve's answer from its value functions, lam_k = P_{k+1} dx_{k+1} + p_{k+1}, instead
   of the adjoint recursion: on the badly conditioned QPs the interior-point phase meets, the adjoint recursion
   through A_k' accumulates rounding (multipliers ~1e3, the free inputs' stationarity R u + r + B' lam off by
   ~1e-9), while the value functions make each stage's stationarity hold to its own rounding; the fixed bounds'
   multipliers follow from their rows as before */
static void mrctrl_lq_value_multipliers(const double** arg, double** res, const signed char fix[LQ_N][LQ_NW]) {
  const double *B = arg[1], *r = arg[4];
  double *dX = res[0], *dU = res[1], *lam = res[2], *lam_u = res[3];
  mrctrl_col Bk[LQ_NW], l_k;
  int i, k;
  for (k = 0; k < LQ_N; ++k) {
    const double *bk = B + k * LQ_NX * LQ_NW;
    l_k = mrctrl_combine(mrctrl_lq_vp[k][LQ_NX], mrctrl_lq_vp[k], dX + k * LQ_NX, 1, LQ_NX);
    mrctrl_store(lam + k * LQ_NX, &l_k);
    for (i = 0; i < LQ_NW; ++i) {
      if (!fix[k][i]) { lam_u[k * LQ_NW + i] = 0.0; continue; }
      Bk[i] = mrctrl_load(bk + i * LQ_NX);
      lam_u[k * LQ_NW + i] = -(mrctrl_lq_r[i] * dU[k * LQ_NW + i] + r[k * LQ_NW + i] + mrctrl_dot(Bk + i, &l_k));
    }
  }
}

/* the interior point itself as the answer (when the active-set polish of its set failed): the inputs, the states
   and multipliers of the dynamics from the last gradient pass at them, the bounds' multipliers z_h - z_l
   (CasADi's sign); returns 1 when its complementarity fell below MRCTRL_LQ_IPM_TIGHT (the step's certificate
   judges it) */
static int mrctrl_lq_ipm_answer(const double** arg, double** res) {
  const double *lo = arg[5], *hi = arg[6];
  double mu = 0.0;
  int i, m = 0;
  mrctrl_lq_gradient(arg, mrctrl_ip_u, mrctrl_ip_x, mrctrl_ip_l, mrctrl_ip_g);
  for (i = 0; i < LQ_N * LQ_NX; ++i) { res[0][i] = mrctrl_ip_x[i]; res[2][i] = mrctrl_ip_l[i]; }
  for (i = 0; i < LQ_NU_ALL; ++i) {
    int narrow = hi[i] - lo[i] <= MRCTRL_LQ_IPM_NARROW;
    res[1][i] = mrctrl_ip_u[i];
    res[3][i] = narrow ? -mrctrl_ip_g[i] : mrctrl_ip_zh[i] - mrctrl_ip_zl[i];
    if (narrow) continue;
    mu += (mrctrl_ip_u[i] - lo[i]) * mrctrl_ip_zl[i] + (hi[i] - mrctrl_ip_u[i]) * mrctrl_ip_zh[i];
    ++m;
  }
  return m == 0 || mu / (2.0 * m) < MRCTRL_LQ_IPM_TIGHT;
}
#endif

static int mrctrl_lq_riccati(const double** arg, double** res) {
  MRCTRL_LQ_STORAGE signed char fix[LQ_N][LQ_NW];
  const double *seed = arg[7];
  int limit;
  double *dU, *lam_u, total = 0.0;
  int i, j, k, ok = 1, changes = 0, exhausted = 0, ipm = 0;
  {  /* inputs and results must not share memory (CasADi gives a call distinct work vectors; checked anyway) */
    const double *in_lo[10], *in_hi[10], *out_lo[4], *out_hi[4];
    const int in_n[10] = {LQ_NX * LQ_NX * LQ_N, LQ_NX * LQ_NW * LQ_N, LQ_NX * LQ_N, LQ_NX * LQ_N, LQ_NW * LQ_N,
                          LQ_NW * LQ_N, LQ_NW * LQ_N, LQ_NW * LQ_N, 1, LQ_NX * LQ_NX};
    const int out_n[4] = {LQ_NX * LQ_N, LQ_NW * LQ_N, LQ_NX * LQ_N, LQ_NW * LQ_N};
    for (i = 0; i < 10; ++i) { in_lo[i] = arg[i]; in_hi[i] = arg[i] + in_n[i]; }
    for (i = 0; i < 4; ++i) { out_lo[i] = res[i]; out_hi[i] = res[i] + out_n[i]; }
    for (i = 0; i < 4; ++i) {
      if (!res[i]) ok = 0;
      for (j = 0; j < 10; ++j) if (!arg[j] || (out_lo[i] < in_hi[j] && in_lo[j] < out_hi[i])) ok = 0;
      for (j = 0; j < i; ++j) if (out_lo[i] < out_hi[j] && out_lo[j] < out_hi[i]) ok = 0;
    }
    if (!ok || !res[4]) {
      if (res[4]) { res[4][0] = 0.0; res[4][1] = 0.0; res[4][2] = 0.0; }
      return 0;
    }
  }
  dU = res[1];
  lam_u = res[3];
  mrctrl_lq_p = arg[9];
  limit = arg[8][0] >= MRCTRL_LQ_ITERATIONS ? MRCTRL_LQ_ITERATIONS : arg[8][0] > 0.0 ? (int) arg[8][0] : 0;
  for (k = 0; k < LQ_N; ++k)
    for (i = 0; i < LQ_NW; ++i) fix[k][i] = seed[k * LQ_NW + i] > 0.5 ? 1 : seed[k * LQ_NW + i] < -0.5 ? -1 : 0;
  ok = mrctrl_lq_active_set(arg, res, fix, limit, &changes, &exhausted);
#if MRCTRL_LQ_IPM > 0
  if (exhausted) {
    int polish_changes = 0;
    mrctrl_lq_keep = 1;
    ipm = mrctrl_lq_ipm(arg, res, fix, MRCTRL_LQ_IPM_MU, 0);
    ok = ipm >= 0 && mrctrl_lq_active_set(arg, res, fix, MRCTRL_LQ_IPM_POLISH, &polish_changes, &exhausted);
    changes += polish_changes;
    if (ok) mrctrl_lq_value_multipliers(arg, res, (const signed char (*)[LQ_NW]) fix);
    if (!ok && ipm >= 0) {  /* not the minimiser's set: on to a tight interior point, its set polished again,
                               or the point itself the answer */
      int more = mrctrl_lq_ipm(arg, res, fix, 0.1 * MRCTRL_LQ_IPM_TIGHT, 1);
      polish_changes = 0;
      ok = more >= 0 && mrctrl_lq_active_set(arg, res, fix, MRCTRL_LQ_IPM_POLISH, &polish_changes, &exhausted);
      changes += polish_changes;
      if (ok) mrctrl_lq_value_multipliers(arg, res, (const signed char (*)[LQ_NW]) fix);
      else ok = more >= 0 && mrctrl_lq_ipm_answer(arg, res);
      ipm += more > 0 ? more : 0;
    }
    if (ipm < 1) ipm = 1;
    mrctrl_lq_keep = 0;
  }
#endif
  for (i = 0; i < LQ_NX * LQ_N; ++i) total += res[0][i] + res[2][i];
  for (i = 0; i < LQ_NW * LQ_N; ++i) total += dU[i] + lam_u[i];
  if (!(total - total == 0.0)) ok = 0;  /* a NaN or an infinity somewhere */
  res[4][0] = ok ? 1.0 : 0.0;
  res[4][1] = (double) changes;
  res[4][2] = (double) ipm;
  return 0;
}
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC pop_options
#endif
