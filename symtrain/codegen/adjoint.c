/* symtrain adjoint sweep: the gradient of a smooth maximum of the coupler forces over a
 * whole run, with respect to every runtime parameter and the initial state.
 *
 * Compiled with the CasADi-generated `step_tape` (the step, which also returns the values
 * Z of its component calls that the reverse reads) and the vector-Jacobian product
 * `step_vjp` that reads them, and the generated header symtrain_adjoint.h (argument
 * struct, names, input/output positions).  Forward: the same fixed-step loop as runner.c
 * (radio-delayed command of the remote locomotives included), every command and coupler
 * force kept, the states and Z of one segment of K steps on the tape and the state at
 * every segment's start (a checkpoint).  With K = nsteps (when the memory allows) the
 * whole run is on the tape; otherwise the reverse sweep runs each earlier segment again
 * from its checkpoint before its reverse (one more forward run in all).  The objective is
 *
 *     J = Fmax + F_ref / rho * log( sum_k sum_c exp(rho (s F_kc - Fmax) / F_ref) )
 *
 * (log-sum-exp over the couplers c and the steps k, s = +1 tension, -1 compression), which
 * exceeds the exact maximum Fmax by at most F_ref log(n) / rho.  Backward: the adjoint
 * lam_k = dJ/dS_k runs from the last step to the first through step_vjp, and the adjoint of
 * the driver's command flows back through the radio delay line.  Cost: one forward run and
 * one reverse sweep, whatever the number of parameters.  Denormals are flushed to zero
 * for the sweep (as in the runner: the same forward run, at the same speed).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "symtrain_adjoint.h"


__attribute__((visibility("default")))
int ADJOINT(const symtrain_adj_args* a)
{
  if (!a || !a->S0 || !a->P0 || !a->tape || !a->u_tape || !a->F_tape || !a->Z_tape || !a->checkpoints || !a->J
      || !a->dJ_dP || !a->dJ_dS0)
    return ST_BADARG;
  const int64_t nS = a->nS, nP = a->nP, nC = a->nC, nZ = a->nZ, n = a->nsteps, d = a->delay, K = a->segment;
  if (!dense(STEP_TAPE_SPARSITY_IN(STEP_TAPE_IN_S), nS, 1) || !dense(STEP_TAPE_SPARSITY_IN(STEP_TAPE_IN_P), nP, 1)
      || !dense(STEP_TAPE_SPARSITY_OUT(STEP_TAPE_OUT_Z), nZ, 1)) return ST_BADARG;
  const casadi_int* spF = STEP_TAPE_SPARSITY_OUT(STEP_TAPE_OUT_F);
  if (!spF || spF[0] != nC || spF[1] != 1 || nC < 1) return ST_BADARG;
  if (n < 1 || K < 1 || K > n || d < 0 || !(a->h > 0) || !(a->rho > 0) || !(a->F_ref > 0) || fabs(a->sign) != 1.0) return ST_BADARG;
  FTZ_ON                                            /* restored at done: */
  casadi_int a1, r1, i1, w1, a2, r2, i2, w2;
  STEP_TAPE_WORK(&a1, &r1, &i1, &w1);
  STEP_VJP_WORK(&a2, &r2, &i2, &w2);
  casadi_int na = a1 > a2 ? a1 : a2, nr = r1 > r2 ? r1 : r2, ni = i1 > i2 ? i1 : i2, nw = w1 > w2 ? w1 : w2;
  const casadi_real** arg = malloc(sizeof(casadi_real*) * na);
  casadi_real** res = malloc(sizeof(casadi_real*) * nr);
  casadi_int* iw = malloc(sizeof(casadi_int) * (ni + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (nw + 1));
  double* lam = malloc(sizeof(double) * nS);
  double* adj_S = malloc(sizeof(double) * nS);
  double* adj_P = malloc(sizeof(double) * nP);
  double* lamF = malloc(sizeof(double) * nC);
  double* ring = malloc(sizeof(double) * (d > 0 ? d : 1));
  double* cur = malloc(sizeof(double) * nS);
  double* nxt = malloc(sizeof(double) * nS);
  double* Fs = malloc(sizeof(double) * nC);
  int status = ST_OK;
  if (!arg || !res || !iw || !w || !lam || !adj_S || !adj_P || !lamF || !ring || !cur || !nxt || !Fs) {
    status = ST_NOMEM; goto done;
  }
  /* forward: step k's state in slot k % K of the segment tape, every K-th state a checkpoint */
  memcpy(cur, a->S0, sizeof(double) * nS);
  double Fmax = -INFINITY;
  int64_t work = 0;                                 /* steps of work done (forward, again, reverse) */
  for (int64_t k = 0; k < n; ++k) {
    double t = a->t0 + (double)k * a->h, h = a->h;
    double ud = (d > 0 && k >= d) ? a->u_tape[k - d] : 0.0;
    if (k % K == 0) memcpy(a->checkpoints + (k / K) * nS, cur, sizeof(double) * nS);
    double* Sk = a->tape + (k % K) * nS;
    memcpy(Sk, cur, sizeof(double) * nS);
    arg[STEP_TAPE_IN_S] = Sk; arg[STEP_TAPE_IN_P] = a->P0; arg[STEP_TAPE_IN_t] = &t;
    arg[STEP_TAPE_IN_h] = &h; arg[STEP_TAPE_IN_u_del] = &ud;
    res[STEP_TAPE_OUT_S_next] = nxt; res[STEP_TAPE_OUT_u] = a->u_tape + k;
    res[STEP_TAPE_OUT_F] = a->F_tape + k * nC; res[STEP_TAPE_OUT_Z] = a->Z_tape + (k % K) * nZ;
    if (STEP_TAPE(arg, res, iw, w, 0)) { status = ST_EVAL; goto done; }
    for (int64_t c = 0; c < nC; ++c) {
      double f = a->sign * a->F_tape[k * nC + c];
      if (!isfinite(f)) { status = ST_NONFINITE; goto done; }
      if (f > Fmax) Fmax = f;
    }
    for (int64_t i = 0; i < nS; ++i) if (!isfinite(nxt[i])) { status = ST_NONFINITE; goto done; }
    double* tmp = cur; cur = nxt; nxt = tmp;
    TICK(++work);
  }
  double Z = 0.0, s = a->rho / a->F_ref;
  for (int64_t k = 0; k < n * nC; ++k) Z += exp(s * (a->sign * a->F_tape[k] - Fmax));
  a->J[0] = Fmax + log(Z) / s;
  a->J[1] = Fmax;
  if (!a->backward) goto done;
  /* backward, segment by segment from the last (still on the tape after the forward run);
     an earlier segment is run again from its checkpoint, the same arithmetic */
  for (int64_t i = 0; i < nS; ++i) lam[i] = 0.0;
  for (int64_t i = 0; i < nP; ++i) a->dJ_dP[i] = 0.0;
  for (int64_t i = 0; i < (d > 0 ? d : 1); ++i) ring[i] = 0.0;
  const int64_t nseg = (n + K - 1) / K;
  for (int64_t j = nseg - 1; j >= 0; --j) {
    const int64_t k0 = j * K, k1 = k0 + K < n ? k0 + K : n;
    if (j < nseg - 1) {
      memcpy(cur, a->checkpoints + j * nS, sizeof(double) * nS);
      for (int64_t k = k0; k < k1; ++k) {
        double t = a->t0 + (double)k * a->h, h = a->h, u;
        double ud = (d > 0 && k >= d) ? a->u_tape[k - d] : 0.0;
        double* Sk = a->tape + (k - k0) * nS;
        memcpy(Sk, cur, sizeof(double) * nS);
        arg[STEP_TAPE_IN_S] = Sk; arg[STEP_TAPE_IN_P] = a->P0; arg[STEP_TAPE_IN_t] = &t;
        arg[STEP_TAPE_IN_h] = &h; arg[STEP_TAPE_IN_u_del] = &ud;
        res[STEP_TAPE_OUT_S_next] = nxt; res[STEP_TAPE_OUT_u] = &u;
        res[STEP_TAPE_OUT_F] = Fs; res[STEP_TAPE_OUT_Z] = a->Z_tape + (k - k0) * nZ;
        if (STEP_TAPE(arg, res, iw, w, 0)) { status = ST_EVAL; goto done; }
        double* tmp = cur; cur = nxt; nxt = tmp;
        TICK(++work);
      }
    }
    for (int64_t k = k1 - 1; k >= k0; --k) {
      double t = a->t0 + (double)k * a->h, h = a->h;
      double ud = (d > 0 && k >= d) ? a->u_tape[k - d] : 0.0;
      double lam_u = d > 0 ? ring[k % d] : 0.0;      /* dJ/du_k through step k + d's delayed command */
      double adj_ud = 0.0;
      for (int64_t c = 0; c < nC; ++c) {            /* exp underflows to 0 below -745 */
        double e = s * (a->sign * a->F_tape[k * nC + c] - Fmax);
        lamF[c] = e > -745.0 ? a->sign * exp(e) / Z : 0.0;
      }
      arg[STEP_VJP_IN_S] = a->tape + (k - k0) * nS; arg[STEP_VJP_IN_P] = a->P0; arg[STEP_VJP_IN_t] = &t;
      arg[STEP_VJP_IN_h] = &h; arg[STEP_VJP_IN_u_del] = &ud; arg[STEP_VJP_IN_Z] = a->Z_tape + (k - k0) * nZ;
      arg[STEP_VJP_IN_lam_S] = lam;
      arg[STEP_VJP_IN_lam_u] = &lam_u; arg[STEP_VJP_IN_lam_F] = lamF;
      res[STEP_VJP_OUT_adj_S] = adj_S; res[STEP_VJP_OUT_adj_P] = adj_P; res[STEP_VJP_OUT_adj_u_del] = &adj_ud;
      if (STEP_VJP(arg, res, iw, w, 0)) { status = ST_EVAL; goto done; }
      for (int64_t i = 0; i < nP; ++i) a->dJ_dP[i] += adj_P[i];
      memcpy(lam, adj_S, sizeof(double) * nS);
      if (d > 0) ring[k % d] = adj_ud;                 /* read by step k - d */
      TICK(++work);
    }
  }
  memcpy(a->dJ_dS0, lam, sizeof(double) * nS);
done:
  free(arg); free(res); free(iw); free(w); free(lam); free(adj_S); free(adj_P); free(lamF); free(ring);
  free(cur); free(nxt); free(Fs);
  FTZ_OFF
  return status;
}
