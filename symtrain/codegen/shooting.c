/* symtrain shooting sweep: a whole horizon of piecewise-constant commands and its
 * forward-mode derivatives along a block of nd command directions, in one C loop.
 *
 * Compiled with four CasADi-generated functions and the generated header
 * symtrain_shooting.h (argument struct, names, input/output positions):
 *
 *   STEP(X, U, P, h) -> X_next                 one fixed step of the augmented state X
 *   STEP_JVP(X, U, P, h, dX, dU) -> (X_next, dX_next)      the same and its tangents
 *   NODE(X) -> (X_start, y)                     at an interval's end: the next interval's
 *   NODE_JVP(X, dX) -> (X_start, y, dX_start, dy)          start and the node outputs
 *
 * The horizon has N intervals of M steps; interval k applies the command U_k.  Along
 * direction j the command moves by seed[j, k, :] in interval k, so the tangent obeys
 *
 *     dX_{m+1} = f_X dX_m + f_U seed[j, k, :],      dX_0 = 0,
 *
 * and a block whose seeds are zero before interval `first` runs the primal step alone until
 * then (its tangents are exactly zero there).  Outputs per node k: X (before the reset), y,
 * and with the tangents dX, dy.  Cost: the primal, or one tangent step of nd directions per
 * step from `first` on.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "symtrain_shooting.h"

__attribute__((visibility("default")))
int SHOOT(const symtrain_shot_args* a)
{
  if (!a || !a->X0 || !a->U || !a->P0 || !a->Xn || !a->Yn) return ST_BADARG;
  const int64_t nX = a->nX, nU = a->nU, nP = a->nP, nY = a->nY, nd = a->nd, N = a->N, M = a->M;
  const int tangents = a->tangents != 0;
  if (!dense(STEP_SPARSITY_IN(STEP_IN_X), nX, 1) || !dense(STEP_SPARSITY_IN(STEP_IN_U), nU, 1)
      || !dense(STEP_SPARSITY_IN(STEP_IN_P), nP, 1) || !dense(STEP_SPARSITY_OUT(STEP_OUT_X_next), nX, 1)
      || !dense(STEP_JVP_SPARSITY_IN(STEP_JVP_IN_dX), nX, nd) || !dense(STEP_JVP_SPARSITY_IN(STEP_JVP_IN_dU), nU, nd)
      || !dense(STEP_JVP_SPARSITY_OUT(STEP_JVP_OUT_dX_next), nX, nd)
      || !dense(NODE_SPARSITY_OUT(NODE_OUT_y), nY, 1) || !dense(NODE_JVP_SPARSITY_OUT(NODE_JVP_OUT_dy), nY, nd)
      || !dense(NODE_JVP_SPARSITY_IN(NODE_JVP_IN_dX), nX, nd))
    return ST_BADARG;
  if (N < 1 || M < 1 || !(a->h > 0) || a->first < 0 || a->first > N) return ST_BADARG;
  if (tangents && (!a->seed || !a->dXn || !a->dYn || nd < 1)) return ST_BADARG;
  FTZ_ON                                            /* restored at done: */
  casadi_int na = 0, nr = 0, ni = 0, nw = 0, sa, sr, si, sw;
#define GROW(F) do { F(&sa, &sr, &si, &sw); if (sa > na) na = sa; if (sr > nr) nr = sr; \
                     if (si > ni) ni = si; if (sw > nw) nw = sw; } while (0)
  GROW(STEP_WORK); GROW(STEP_JVP_WORK); GROW(NODE_WORK); GROW(NODE_JVP_WORK);
#undef GROW
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (na + 1));
  casadi_real** res = malloc(sizeof(casadi_real*) * (nr + 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (ni + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (nw + 1));
  double* X = malloc(sizeof(double) * nX);
  double* Xn = malloc(sizeof(double) * nX);
  double* dX = malloc(sizeof(double) * nX * nd);
  double* dXn = malloc(sizeof(double) * nX * nd);
  double* dU = malloc(sizeof(double) * nU * nd);
  int status = ST_OK;
  if (!arg || !res || !iw || !w || !X || !Xn || !dX || !dXn || !dU) { status = ST_NOMEM; goto done; }
  memcpy(X, a->X0, sizeof(double) * nX);
  for (int64_t i = 0; i < nX * nd; ++i) dX[i] = 0.0;
  double h = a->h;
  int64_t count = 0;
  for (int64_t k = 0; k < N; ++k) {
    const double* Uk = a->U + k * nU;
    const int live = tangents && k >= a->first;
    if (live)                         /* dU (nU x nd, column-major): the seeds of interval k */
      for (int64_t j = 0; j < nd; ++j)
        for (int64_t i = 0; i < nU; ++i) dU[j * nU + i] = a->seed[(j * N + k) * nU + i];
    for (int64_t m = 0; m < M; ++m) {
      if (live) {
        arg[STEP_JVP_IN_X] = X; arg[STEP_JVP_IN_U] = Uk; arg[STEP_JVP_IN_P] = a->P0; arg[STEP_JVP_IN_h] = &h;
        arg[STEP_JVP_IN_dX] = dX; arg[STEP_JVP_IN_dU] = dU;
        res[STEP_JVP_OUT_X_next] = Xn; res[STEP_JVP_OUT_dX_next] = dXn;
        if (STEP_JVP(arg, res, iw, w, 0)) { status = ST_EVAL; goto done; }
        double* tmp = dX; dX = dXn; dXn = tmp;
      } else {
        arg[STEP_IN_X] = X; arg[STEP_IN_U] = Uk; arg[STEP_IN_P] = a->P0; arg[STEP_IN_h] = &h;
        res[STEP_OUT_X_next] = Xn;
        if (STEP(arg, res, iw, w, 0)) { status = ST_EVAL; goto done; }
      }
      for (int64_t i = 0; i < nX; ++i) if (!isfinite(Xn[i])) { status = ST_NONFINITE; goto done; }
      double* tmp = X; X = Xn; Xn = tmp;
      ++count;
      TICK(count);
    }
    memcpy(a->Xn + k * nX, X, sizeof(double) * nX);
    if (live) {
      memcpy(a->dXn + k * nd * nX, dX, sizeof(double) * nX * nd);
      arg[NODE_JVP_IN_X] = X; arg[NODE_JVP_IN_dX] = dX;
      res[NODE_JVP_OUT_X_start] = Xn; res[NODE_JVP_OUT_y] = a->Yn + k * nY;
      res[NODE_JVP_OUT_dX_start] = dXn; res[NODE_JVP_OUT_dy] = a->dYn + k * nd * nY;
      if (NODE_JVP(arg, res, iw, w, 0)) { status = ST_EVAL; goto done; }
      double* tmp = dX; dX = dXn; dXn = tmp;
    } else {
      if (tangents) {
        memset(a->dXn + k * nd * nX, 0, sizeof(double) * nX * nd);
        memset(a->dYn + k * nd * nY, 0, sizeof(double) * nY * nd);
      }
      arg[NODE_IN_X] = X;
      res[NODE_OUT_X_start] = Xn; res[NODE_OUT_y] = a->Yn + k * nY;
      if (NODE(arg, res, iw, w, 0)) { status = ST_EVAL; goto done; }
    }
    for (int64_t i = 0; i < nY; ++i) if (isnan(a->Yn[k * nY + i])) { status = ST_NONFINITE; goto done; }
    double* tmp = X; X = Xn; Xn = tmp;
  }
done:
  free(arg); free(res); free(iw); free(w); free(X); free(Xn); free(dX); free(dXn); free(dU);
  FTZ_OFF
  return status;
}
