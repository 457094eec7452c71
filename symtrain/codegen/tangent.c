/* symtrain tangent sweep: forward-mode derivatives of a whole run along a few directions
 * (parameters or initial state), for every output at once.
 *
 * Compiled with the CasADi-generated `step_jvp`, the step and its Jacobian applied to nd
 * directions, and the generated header symtrain_tangent.h (argument struct, names,
 * input/output positions).  The loop is the simulator's (runner.c) fixed-step loop with
 * the radio-delayed command of the remote locomotives; beside the state S_k it carries
 * its derivatives dS_k (nd x nS), and the derivatives of the delayed command through the
 * delay line.  Along the run it keeps, for the tension (s = +1) and the compression
 * (s = -1), the exact maximum m of s F over couplers and steps with its derivative at the
 * argmax, and the smooth maximum of the adjoint sweep (adjoint.c),
 *
 *     J = m + F_ref / rho * log( sum_k sum_c exp(rho (s F_kc - m) / F_ref) ),
 *     dJ = sum_k sum_c w_kc s dF_kc / sum_k sum_c w_kc,   w_kc = exp(rho (s F_kc - m) / F_ref),
 *
 * accumulated online (the sums are rescaled whenever the running maximum rises).  Cost:
 * one run of the step's tangent, whatever the number of outputs; it grows with nd.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "symtrain_tangent.h"

typedef struct {
  double m, Z;          /* running max of s F, sum of the weights */
  double* G;            /* sum of w s dF per direction [nd] */
  double* dm;           /* d(max) per direction, at the argmax [nd] */
  int64_t k, c;         /* step and coupler of the max */
} peak;

/* one coupler force f = s F and its derivatives df[j * stride] into the peak p */
static void add(peak* p, double f, const double* df, int64_t stride, double s, int64_t nd, double sc,
                int64_t k, int64_t c)
{
  if (f > p->m) {
    double r = p->Z > 0.0 ? exp(sc * (p->m - f)) : 0.0;
    p->Z = p->Z * r + 1.0;
    for (int64_t j = 0; j < nd; ++j) {
      p->G[j] = p->G[j] * r + s * df[j * stride];
      p->dm[j] = s * df[j * stride];
    }
    p->m = f; p->k = k; p->c = c;
  } else {
    double e = exp(sc * (f - p->m));
    p->Z += e;
    for (int64_t j = 0; j < nd; ++j) p->G[j] += e * s * df[j * stride];
  }
}

__attribute__((visibility("default")))
int TANGENT(const symtrain_tan_args* a)
{
  if (!a || !a->S0 || !a->P0 || !a->dS0 || !a->dP || !a->S_out || !a->dS_out || !a->peaks || !a->d_peaks
      || !a->where)
    return ST_BADARG;
  const int64_t nS = a->nS, nP = a->nP, nC = a->nC, nd = a->nd, n = a->nsteps, d = a->delay;
  if (nd < 1 || nC < 1 || !dense(STEP_JVP_SPARSITY_IN(STEP_JVP_IN_S), nS, 1)
      || !dense(STEP_JVP_SPARSITY_IN(STEP_JVP_IN_P), nP, 1) || !dense(STEP_JVP_SPARSITY_IN(STEP_JVP_IN_dS), nS, nd)
      || !dense(STEP_JVP_SPARSITY_IN(STEP_JVP_IN_dP), nP, nd)
      || !dense(STEP_JVP_SPARSITY_OUT(STEP_JVP_OUT_dF), nC, nd)
      || !dense(STEP_JVP_SPARSITY_OUT(STEP_JVP_OUT_F), nC, 1)) return ST_BADARG;
  if (n < 1 || d < 0 || !(a->h > 0) || !(a->rho > 0) || !(a->F_ref > 0)) return ST_BADARG;
  FTZ_ON                                            /* restored at done: */
  casadi_int na, nr, ni, nw;
  STEP_JVP_WORK(&na, &nr, &ni, &nw);
  const int64_t nb = d > 0 ? d : 1;
  const casadi_real** arg = malloc(sizeof(casadi_real*) * na);
  casadi_real** res = malloc(sizeof(casadi_real*) * nr);
  casadi_int* iw = malloc(sizeof(casadi_int) * (ni + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (nw + 1));
  double* S = malloc(sizeof(double) * nS);
  double* Sn = malloc(sizeof(double) * nS);
  double* dS = malloc(sizeof(double) * nS * nd);
  double* dSn = malloc(sizeof(double) * nS * nd);
  double* F = malloc(sizeof(double) * nC);
  double* dF = malloc(sizeof(double) * nC * nd);
  double* du = malloc(sizeof(double) * nd);
  double* dud = malloc(sizeof(double) * nd);
  double* ring = malloc(sizeof(double) * nb);
  double* dring = malloc(sizeof(double) * nb * nd);
  double* acc = malloc(sizeof(double) * 4 * nd);
  int status = ST_OK;
  if (!arg || !res || !iw || !w || !S || !Sn || !dS || !dSn || !F || !dF || !du || !dud || !ring || !dring || !acc) {
    status = ST_NOMEM; goto done;
  }
  memcpy(S, a->S0, sizeof(double) * nS);
  memcpy(dS, a->dS0, sizeof(double) * nS * nd);
  for (int64_t i = 0; i < nb; ++i) ring[i] = 0.0;    /* remotes see no command before t0 */
  for (int64_t i = 0; i < nb * nd; ++i) dring[i] = 0.0;
  for (int64_t i = 0; i < 4 * nd; ++i) acc[i] = 0.0;
  peak pk[2] = {{-INFINITY, 0.0, acc, acc + nd, -1, -1}, {-INFINITY, 0.0, acc + 2 * nd, acc + 3 * nd, -1, -1}};
  const double sc = a->rho / a->F_ref;
  for (int64_t k = 0; k < n; ++k) {
    double t = a->t0 + (double)k * a->h, h = a->h, u = 0.0;
    double ud = (d > 0 && k >= d) ? ring[k % nb] : 0.0;
    for (int64_t j = 0; j < nd; ++j) dud[j] = (d > 0 && k >= d) ? dring[(k % nb) * nd + j] : 0.0;
    arg[STEP_JVP_IN_S] = S; arg[STEP_JVP_IN_P] = a->P0; arg[STEP_JVP_IN_t] = &t; arg[STEP_JVP_IN_h] = &h;
    arg[STEP_JVP_IN_u_del] = &ud; arg[STEP_JVP_IN_dS] = dS; arg[STEP_JVP_IN_dP] = a->dP;
    arg[STEP_JVP_IN_du_del] = dud;
    res[STEP_JVP_OUT_S_next] = Sn; res[STEP_JVP_OUT_u] = &u; res[STEP_JVP_OUT_F] = F;
    res[STEP_JVP_OUT_dS_next] = dSn; res[STEP_JVP_OUT_du] = du; res[STEP_JVP_OUT_dF] = dF;
    if (STEP_JVP(arg, res, iw, w, 0)) { status = ST_EVAL; goto done; }
    if (d > 0) {                                     /* read back `delay` steps later */
      ring[k % nb] = u;
      for (int64_t j = 0; j < nd; ++j) dring[(k % nb) * nd + j] = du[j];
    }
    for (int64_t c = 0; c < nC; ++c) {
      if (!isfinite(F[c])) { status = ST_NONFINITE; goto done; }
      add(&pk[0], F[c], dF + c, nC, 1.0, nd, sc, k, c);
      add(&pk[1], -F[c], dF + c, nC, -1.0, nd, sc, k, c);
    }
    for (int64_t i = 0; i < nS; ++i) if (!isfinite(Sn[i])) { status = ST_NONFINITE; goto done; }
    for (int64_t i = 0; i < nS * nd; ++i) if (!isfinite(dSn[i])) { status = ST_NONFINITE; goto done; }
    double* tmp = S; S = Sn; Sn = tmp;
    tmp = dS; dS = dSn; dSn = tmp;
    TICK(k + 1);
  }
  memcpy(a->S_out, S, sizeof(double) * nS);
  memcpy(a->dS_out, dS, sizeof(double) * nS * nd);
  for (int q = 0; q < 2; ++q) {
    a->peaks[q] = pk[q].m;
    a->peaks[2 + q] = pk[q].m + log(pk[q].Z) / sc;
    a->where[2 * q] = pk[q].k; a->where[2 * q + 1] = pk[q].c;
    for (int64_t j = 0; j < nd; ++j) {
      a->d_peaks[q * nd + j] = pk[q].dm[j];
      a->d_peaks[(2 + q) * nd + j] = pk[q].G[j] / pk[q].Z;
    }
  }
done:
  free(arg); free(res); free(iw); free(w); free(S); free(Sn); free(dS); free(dSn); free(F); free(dF); free(du);
  free(dud); free(ring); free(dring); free(acc);
  FTZ_OFF
  return status;
}
