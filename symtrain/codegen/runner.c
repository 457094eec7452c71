/* symtrain fixed-step runner.  Compiled together with the CasADi-generated code of one
 * train structure and the generated header symtrain_loop.h, which defines (each from one
 * description, see symtrain/codegen/entry.py and kernel.py):
 *   - the argument struct symtrain_run_args and the status codes ST_*,
 *   - STEP / OUTPUT / RUN as the kernel's prefixed symbols, and the position of every
 *     named input and output of the two functions (STEP_IN_S, OUTPUT_OUT_y, ...).
 *
 * The whole time loop runs here: no Python per step.  Per step it
 *   - calls STEP(S, P, t, h, u_del) -> (S_next, u, F),
 *   - keeps the radio-delay ring buffer of the driver command (exact fixed-step delay),
 *   - keeps running extremes of every coupler force with their times,
 *   - stops on a non-finite state or a runaway coupler force and reports where,
 *   - stops (ST_BOUND) once the forces so far reach the caller's bound, if given (an
 *     optimiser's candidate that can no longer win needs no more steps),
 *   - records OUTPUT(S, P, t, u_del) every `stride` steps,
 *   - flushes denormals to zero for the run (FTZ_ON/FTZ_OFF, from the header),
 *   - calls progress(steps done) every progress_every steps if given (a progress bar;
 *     a nonzero return stops the run with ST_INTERRUPTED: Ctrl-C during a long run),
 *   - writes time-series inputs (the offline brake solution) into the parameter copy:
 *     n_series columns sampled every dts from t0s, linearly interpolated, at P[p_off..].
 * Every size and offset of the arguments is checked against the generated functions' own
 * sparsity before anything is touched (ST_BADARG otherwise).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "symtrain_loop.h"


static int args_ok(const symtrain_run_args* a)
{
  if (!a || !a->S0 || !a->P0 || !a->S_out || !a->Y || !a->T || !a->ext || !a->info) return 0;
  if (!dense(STEP_SPARSITY_IN(STEP_IN_S), a->nS, 1) || !dense(STEP_SPARSITY_OUT(STEP_OUT_S_next), a->nS, 1)
      || !dense(STEP_SPARSITY_IN(STEP_IN_P), a->nP, 1) || !dense(OUTPUT_SPARSITY_IN(OUTPUT_IN_S), a->nS, 1)
      || !dense(OUTPUT_SPARSITY_IN(OUTPUT_IN_P), a->nP, 1)
      || !dense(OUTPUT_SPARSITY_OUT(OUTPUT_OUT_y), a->nY, 1))
    return 0;
  const casadi_int* spF = STEP_SPARSITY_OUT(STEP_OUT_F);
  if (!spF || spF[0] != a->nC || spF[1] != 1) return 0;
  if (a->v_off < 0 || a->nv < 0 || a->v_off > a->nS - a->nv) return 0;
  if (a->nsteps < 0 || a->stride < 1 || a->delay < 0 || !(a->h > 0) || a->progress_every < 0) return 0;
  if (a->n_rec < a->nsteps / a->stride + 2) return 0;
  if (a->n_series < 0) return 0;
  if (a->n_series > 0 && (!a->series || a->p_off < 0 || a->p_off > a->nP - a->n_series
                          || a->n_samp < 1 || !(a->dts > 0)))
    return 0;
  return 1;
}

static void series_at(double t, const double* series, int64_t n_series, int64_t n_samp, double t0s,
                      double dts, double* dst)
{
  double s = (t - t0s) / dts;
  int64_t i = (int64_t)floor(s);
  if (i < 0) { i = 0; s = 0.0; }
  if (i >= n_samp - 1) { memcpy(dst, series + (n_samp - 1) * n_series, sizeof(double) * n_series); return; }
  double f = s - (double)i;
  const double* a = series + i * n_series;
  const double* b = a + n_series;
  for (int64_t j = 0; j < n_series; ++j) dst[j] = a[j] + f * (b[j] - a[j]);
}

/* info[INFO_*] and ext[EXT_SIZE c + EXT_*] (per coupler: max, t_max, min, t_min) and
   bound[BOUND_*]: their entries are defined once (codegen/entry.py: Info, Ext, Bound). */
__attribute__((visibility("default")))
int RUN(const symtrain_run_args* a)
{
  if (!args_ok(a)) return ST_BADARG;
  const int64_t nS = a->nS, nC = a->nC, nY = a->nY, nP = a->nP, stride = a->stride, delay = a->delay;
  const double h = a->h;
  int64_t* info = a->info;
  double* ext = a->ext;
  casadi_int a1, r1, i1, w1, a2, r2, i2, w2;
  STEP_WORK(&a1, &r1, &i1, &w1);
  OUTPUT_WORK(&a2, &r2, &i2, &w2);
  casadi_int na = a1 > a2 ? a1 : a2, nr = r1 > r2 ? r1 : r2;
  casadi_int ni = i1 > i2 ? i1 : i2, nw = w1 > w2 ? w1 : w2;
  const casadi_real** arg = malloc(sizeof(casadi_real*) * na);
  casadi_real** res = malloc(sizeof(casadi_real*) * nr);
  casadi_int* iw = malloc(sizeof(casadi_int) * (ni + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (nw + 1));
  double* S = malloc(sizeof(double) * nS);
  double* Sn = malloc(sizeof(double) * nS);
  double* F = malloc(sizeof(double) * (nC + 1));
  int64_t nbuf = delay > 0 ? delay : 1;  /* ring[k % delay] holds u of step k - delay */
  double* ring = malloc(sizeof(double) * nbuf);
  double* P = malloc(sizeof(double) * (nP + 1));
  int status = ST_OK;
  FTZ_ON
  if (!arg || !res || !iw || !w || !S || !Sn || !F || !ring || !P) { status = ST_NOMEM; goto done; }
  memcpy(S, a->S0, sizeof(double) * nS);
  memcpy(P, a->P0, sizeof(double) * nP);
  for (int64_t k = 0; k < nbuf; ++k) ring[k] = 0.0;   /* remotes see no command before t0 */
  for (int64_t c = 0; c < nC; ++c) {
    double* e = ext + EXT_SIZE * c;
    e[EXT_F_MAX] = -INFINITY; e[EXT_T_MAX] = a->t0; e[EXT_F_MIN] = INFINITY; e[EXT_T_MIN] = a->t0;
  }
  int64_t nrec = 0;
  info[INFO_STEPS] = 0; info[INFO_BAD_INDEX] = -1; info[INFO_BAD_STEP] = -1;
  double t = a->t0, u = 0.0, udel = 0.0;
  double Tmax = -INFINITY, Cmax = -INFINITY;      /* over every coupler and step so far (for a->bound) */
  for (int64_t k = 0; k <= a->nsteps; ++k) {
    t = a->t0 + (double)k * h;
    udel = delay > 0 ? ring[k % nbuf] : 0.0;
    if (a->n_series > 0) series_at(t, a->series, a->n_series, a->n_samp, a->t0s, a->dts, P + a->p_off);
    if (k % stride == 0 || k == a->nsteps) {
      double tt = t, ud = udel;
      arg[OUTPUT_IN_S] = S; arg[OUTPUT_IN_P] = P; arg[OUTPUT_IN_t] = &tt; arg[OUTPUT_IN_u_del] = &ud;
      res[OUTPUT_OUT_y] = a->Y + nrec * nY;
      if (OUTPUT(arg, res, iw, w, 0)) { status = ST_EVAL; break; }
      a->T[nrec] = t;
      nrec++;
      if (a->v_stop > 0 && k > 0) {
        double vmax = 0.0;
        for (int64_t i = 0; i < a->nv; ++i) { double s = fabs(S[a->v_off + i]); if (s > vmax) vmax = s; }
        if (vmax < a->v_stop) { status = ST_STOPPED; break; }
      }
    }
    if (k == a->nsteps) break;
    double tt = t, hh = h, ud = udel;
    arg[STEP_IN_S] = S; arg[STEP_IN_P] = P; arg[STEP_IN_t] = &tt; arg[STEP_IN_h] = &hh; arg[STEP_IN_u_del] = &ud;
    res[STEP_OUT_S_next] = Sn; res[STEP_OUT_u] = &u; res[STEP_OUT_F] = F;
    if (STEP(arg, res, iw, w, 0)) { status = ST_EVAL; break; }
    if (delay > 0) ring[k % nbuf] = u;  /* read back `delay` steps later */
    for (int64_t c = 0; c < nC; ++c) {
      double f = F[c];
      double* e = ext + EXT_SIZE * c;
      if (!(fabs(f) <= a->F_runaway)) { status = isfinite(f) ? ST_RUNAWAY : ST_NONFINITE; info[INFO_BAD_INDEX] = nS + c; break; }
      if (f > e[EXT_F_MAX]) { e[EXT_F_MAX] = f; e[EXT_T_MAX] = t; }
      if (f < e[EXT_F_MIN]) { e[EXT_F_MIN] = f; e[EXT_T_MIN] = t; }
      if (f > Tmax) Tmax = f;
      if (-f > Cmax) Cmax = -f;
    }
    if (status) { info[INFO_BAD_STEP] = k; break; }
    if (a->bound) {
      const double* b = a->bound;
      double J = b[BOUND_W_TENSION] * (Tmax > b[BOUND_T_FLOOR] ? Tmax : b[BOUND_T_FLOOR])
               + b[BOUND_W_COMPRESSION] * (Cmax > b[BOUND_C_FLOOR] ? Cmax : b[BOUND_C_FLOOR]);
      if (J >= b[BOUND_J]) {
        status = ST_BOUND; info[INFO_BAD_STEP] = k; memcpy(S, Sn, sizeof(double) * nS); info[INFO_STEPS] = k + 1;
        break;
      }
    }
    for (int64_t i = 0; i < nS; ++i) {
      if (!isfinite(Sn[i])) { status = ST_NONFINITE; info[INFO_BAD_INDEX] = i; info[INFO_BAD_STEP] = k; break; }
    }
    if (status) break;
    memcpy(S, Sn, sizeof(double) * nS);
    info[INFO_STEPS] = k + 1;
    if (a->progress && a->progress_every > 0 && (k + 1) % a->progress_every == 0) {
      FTZ_PAUSE
      int stop = a->progress(k + 1);
      FTZ_RESUME
      if (stop) { status = ST_INTERRUPTED; break; }
    }
  }
  info[INFO_RECORDS] = nrec;
  memcpy(a->S_out, S, sizeof(double) * nS);
done:
  FTZ_OFF
  free(arg); free(res); free(iw); free(w); free(S); free(Sn); free(F); free(ring); free(P);
  return status;
}
