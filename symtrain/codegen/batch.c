/* symtrain batched runner: many trains of one structure, LANES at a time in SIMD lanes.
 *
 * Compiled with the lane version of the step (STEP_LANES, codegen/lanes.py: every value
 * LANES doubles wide, lane l of nonzero e at x[e*LANES + l]) and CasADi's scalar output
 * function (OUTPUT), and the generated header symtrain_batch.h (the argument struct
 * symtrain_batch_args, the status codes, the Info/Ext/Bound indices, the sizes of the
 * lane step's inputs and outputs).
 *
 * Each lane runs one train, exactly as runner.c runs it alone (same order of operations,
 * same checks, same records, the same status): per lane its own step counter, radio-delay
 * ring, extremes, bound and records.  All lanes take their steps in one call of
 * STEP_LANES; a lane whose train has finished (all steps, standstill, bound, failure) is
 * refilled with the next train at once, so the lanes stay busy until the last trains.
 * What the step computes from a train's parameters alone (selections of P outside the
 * series block, constants: STEP_LANES_PREP) is computed when a lane takes a new train.
 * A lane without a train keeps the inputs of its last one (finite, never recorded).
 */
#define _POSIX_C_SOURCE 200809L   /* posix_memalign */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "symtrain_batch.h"

static int batch_args_ok(const symtrain_batch_args* a)
{
  if (!a || !a->S0 || !a->P0 || !a->delay || !a->S_out || !a->Y || !a->T || !a->ext || !a->info || !a->status)
    return 0;
  if (a->lanes != LANES || a->nS != STEP_LANES_NNZ_IN_S || a->nP != STEP_LANES_NNZ_IN_P
      || a->nC != STEP_LANES_NNZ_OUT_F || STEP_LANES_NNZ_OUT_S_next != a->nS)
    return 0;
  if (!dense(OUTPUT_SPARSITY_IN(OUTPUT_IN_S), a->nS, 1) || !dense(OUTPUT_SPARSITY_IN(OUTPUT_IN_P), a->nP, 1)
      || !dense(OUTPUT_SPARSITY_OUT(OUTPUT_OUT_y), a->nY, 1))
    return 0;
  if (a->n_trains < 0 || a->v_off < 0 || a->nv < 0 || a->v_off > a->nS - a->nv) return 0;
  if (a->nsteps < 0 || a->stride < 1 || !(a->h > 0) || a->progress_every < 0) return 0;
  if (a->n_rec < a->nsteps / a->stride + 2) return 0;
  for (int64_t i = 0; i < a->n_trains; ++i) if (a->delay[i] < 0) return 0;
  if (a->n_series < 0) return 0;
  if (a->n_series > 0 && (!a->series || a->p_off < 0 || a->p_off > a->nP - a->n_series
                          || a->n_samp < 1 || !(a->dts > 0)))
    return 0;
  return 1;
}

/* runner.c's series_at, writing one lane's series block (lane-strided and plain) */
static void series_lane(double t, const double* series, int64_t n_series, int64_t n_samp, double t0s,
                        double dts, double* Pv, int lane, double* Pl)
{
  double s = (t - t0s) / dts;
  int64_t i = (int64_t)floor(s);
  if (i < 0) { i = 0; s = 0.0; }
  if (i >= n_samp - 1) {
    const double* last = series + (n_samp - 1) * n_series;
    for (int64_t j = 0; j < n_series; ++j) { Pl[j] = last[j]; Pv[j * LANES + lane] = last[j]; }
    return;
  }
  double f = s - (double)i;
  const double* a = series + i * n_series;
  const double* b = a + n_series;
  for (int64_t j = 0; j < n_series; ++j) { double v = a[j] + f * (b[j] - a[j]); Pl[j] = v; Pv[j * LANES + lane] = v; }
}

static double* amalloc(size_t bytes)     /* 64-byte aligned (vector loads), NULL on failure */
{
  void* p = NULL;
  if (posix_memalign(&p, 64, ((bytes + 63) / 64) * 64 + 64)) return NULL;
  return (double*)p;
}

typedef struct {
  int64_t train;        /* -1: no train */
  int64_t k, nrec, delay;
  double Tmax, Cmax;
  double* ring;         /* delay entries (>= 1) */
  double* P;            /* the lane's parameters, plain (for OUTPUT) */
} lane_t;

__attribute__((visibility("default")))
int RUN_BATCH(const symtrain_batch_args* a)
{
  if (!batch_args_ok(a)) return ST_BADARG;
  const int64_t nS = a->nS, nC = a->nC, nY = a->nY, nP = a->nP, nT = a->n_trains, stride = a->stride;
  const double h = a->h;
  int64_t maxdelay = 1;
  for (int64_t i = 0; i < nT; ++i) if (a->delay[i] > maxdelay) maxdelay = a->delay[i];
  casadi_int a2, r2, i2, w2;
  OUTPUT_WORK(&a2, &r2, &i2, &w2);
  const size_t vec = sizeof(double) * LANES;
  const casadi_real** oarg = malloc(sizeof(casadi_real*) * (a2 + 1));
  casadi_real** ores = malloc(sizeof(casadi_real*) * (r2 + 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (i2 + 1));
  casadi_real* ow = malloc(sizeof(casadi_real) * (w2 + 1));
  long nlw = STEP_LANES_WORK();
  double* lw = amalloc(sizeof(double) * nlw);
  double* st = amalloc(sizeof(double) * STEP_LANES_STATIC());   /* what the step computes once per train */
  double* S = amalloc(vec * nS);
  double* Sn = amalloc(vec * nS);
  double* Pv = amalloc(vec * nP);
  double* F = amalloc(vec * (nC + 1));
  double* tv = amalloc(vec), * hv = amalloc(vec);
  double* udv = amalloc(vec), * uv = amalloc(vec);
  double* Sl = malloc(sizeof(double) * (nS + 1));
  double* store = malloc(sizeof(double) * LANES * (maxdelay + nP + 1));
  lane_t lane[LANES];
  int status_all = ST_OK;
  int64_t next = 0, done_steps = 0, next_tick = a->progress_every;
  FTZ_ON
  int fresh = 1;    /* a lane took a new train: the hoisted part of the step is computed again */
  if (!oarg || !ores || !iw || !ow || !lw || !st || !S || !Sn || !Pv || !F || !tv || !hv || !udv || !uv || !Sl || !store) {
    status_all = ST_NOMEM;
    goto done;
  }
  for (int l = 0; l < LANES; ++l) {
    lane[l].train = -1;
    lane[l].ring = store + l * (maxdelay + nP + 1);
    lane[l].P = lane[l].ring + maxdelay;
    hv[l] = h; tv[l] = a->t0; udv[l] = 0.0; uv[l] = 0.0;
  }
  memset(S, 0, vec * nS);
  memset(Pv, 0, vec * nP);
  /* start the next train in lane l (none left: the lane idles on its last inputs) */
#define LOAD(l) do { \
    lane_t* L_ = &lane[l]; \
    if (next < nT) { \
      int64_t i_ = next++; \
      const double* s0 = a->S0 + i_ * nS; const double* p0 = a->P0 + i_ * nP; \
      for (int64_t j = 0; j < nS; ++j) S[j * LANES + (l)] = s0[j]; \
      for (int64_t j = 0; j < nP; ++j) { Pv[j * LANES + (l)] = p0[j]; L_->P[j] = p0[j]; } \
      L_->train = i_; L_->k = 0; fresh = 1; L_->nrec = 0; L_->delay = a->delay[i_]; \
      L_->Tmax = -INFINITY; L_->Cmax = -INFINITY; \
      for (int64_t j = 0; j < maxdelay; ++j) L_->ring[j] = 0.0; \
      double* e_ = a->ext + i_ * nC * EXT_SIZE; \
      for (int64_t c = 0; c < nC; ++c) { \
        e_[EXT_SIZE * c + EXT_F_MAX] = -INFINITY; e_[EXT_SIZE * c + EXT_T_MAX] = a->t0; \
        e_[EXT_SIZE * c + EXT_F_MIN] = INFINITY; e_[EXT_SIZE * c + EXT_T_MIN] = a->t0; \
      } \
      int64_t* in_ = a->info + i_ * INFO_SIZE; \
      in_[INFO_STEPS] = 0; in_[INFO_BAD_INDEX] = -1; in_[INFO_BAD_STEP] = -1; in_[INFO_RECORDS] = 0; \
    } else L_->train = -1; \
  } while (0)
  /* the lane's train ends with status st (its state: column l of S) */
#define FINISH(l, st) do { \
    lane_t* L_ = &lane[l]; int64_t i_ = L_->train; \
    for (int64_t j = 0; j < nS; ++j) a->S_out[i_ * nS + j] = S[j * LANES + (l)]; \
    a->info[i_ * INFO_SIZE + INFO_RECORDS] = L_->nrec; \
    a->status[i_] = (st); \
    LOAD(l); \
  } while (0)
  for (int l = 0; l < LANES; ++l) LOAD(l);
  for (int64_t i = 0; i < nT; ++i) a->status[i] = ST_INTERRUPTED;   /* until it finishes */
  for (;;) {
    int active = 0;
    for (int l = 0; l < LANES; ++l) {
      /* what runner.c does before a step; a lane that finishes here takes the next train */
      while (lane[l].train >= 0) {
        lane_t* L = &lane[l];
        const int64_t k = L->k, i = L->train;
        const double t = a->t0 + (double)k * h;
        const double udel = L->delay > 0 ? L->ring[k % L->delay] : 0.0;
        if (a->n_series > 0)
          series_lane(t, a->series + i * a->n_samp * a->n_series, a->n_series, a->n_samp, a->t0s, a->dts,
                      Pv + a->p_off * LANES, l, L->P + a->p_off);
        if (k % stride == 0 || k == a->nsteps) {
          for (int64_t j = 0; j < nS; ++j) Sl[j] = S[j * LANES + l];
          double tt = t, ud = udel;
          oarg[OUTPUT_IN_S] = Sl; oarg[OUTPUT_IN_P] = L->P; oarg[OUTPUT_IN_t] = &tt; oarg[OUTPUT_IN_u_del] = &ud;
          ores[OUTPUT_OUT_y] = a->Y + (i * a->n_rec + L->nrec) * nY;
          if (OUTPUT(oarg, ores, iw, ow, 0)) { FINISH(l, ST_EVAL); continue; }
          a->T[i * a->n_rec + L->nrec] = t;
          L->nrec++;
          if (a->v_stop > 0 && k > 0) {
            double vmax = 0.0;
            for (int64_t q = 0; q < a->nv; ++q) { double s = fabs(Sl[a->v_off + q]); if (s > vmax) vmax = s; }
            if (vmax < a->v_stop) { FINISH(l, ST_STOPPED); continue; }
          }
        }
        if (k == a->nsteps) { FINISH(l, ST_OK); continue; }
        tv[l] = t; udv[l] = udel;
        active++;
        break;
      }
    }
    if (!active) break;
    {
      const double* sarg[STEP_LANES_N_IN];
      double* sres[STEP_LANES_N_OUT];
      sarg[STEP_IN_S] = S; sarg[STEP_IN_P] = Pv; sarg[STEP_IN_t] = tv; sarg[STEP_IN_h] = hv; sarg[STEP_IN_u_del] = udv;
      sres[STEP_OUT_S_next] = Sn; sres[STEP_OUT_u] = uv; sres[STEP_OUT_F] = F;
      if (fresh) { STEP_LANES_PREP(sarg, st, lw); fresh = 0; }
      STEP_LANES(sarg, sres, lw, st);
    }
    /* which lanes' new states are not all finite: one pass over Sn for every lane */
    int bad[LANES], ends[LANES], from_new[LANES];
    for (int l = 0; l < LANES; ++l) bad[l] = 0;
    for (int64_t j = 0; j < nS; ++j)
      for (int l = 0; l < LANES; ++l) bad[l] |= !(fabs(Sn[j * LANES + l]) <= DBL_MAX);
    /* each lane's step checked as runner.c checks it; a lane that ends says with which state */
    for (int l = 0; l < LANES; ++l) {
      lane_t* L = &lane[l];
      ends[l] = ST_OK; from_new[l] = 0;
      if (L->train < 0) continue;
      const int64_t k = L->k, i = L->train;
      const double t = a->t0 + (double)k * h;
      int64_t* info = a->info + i * INFO_SIZE;
      double* ext = a->ext + i * nC * EXT_SIZE;
      int stl = ST_OK;
      if (L->delay > 0) L->ring[k % L->delay] = uv[l];
      for (int64_t c = 0; c < nC; ++c) {
        double f = F[c * LANES + l];
        double* e = ext + EXT_SIZE * c;
        if (!(fabs(f) <= a->F_runaway)) { stl = isfinite(f) ? ST_RUNAWAY : ST_NONFINITE; info[INFO_BAD_INDEX] = nS + c; break; }
        if (f > e[EXT_F_MAX]) { e[EXT_F_MAX] = f; e[EXT_T_MAX] = t; }
        if (f < e[EXT_F_MIN]) { e[EXT_F_MIN] = f; e[EXT_T_MIN] = t; }
        if (f > L->Tmax) L->Tmax = f;
        if (-f > L->Cmax) L->Cmax = -f;
      }
      if (stl) { info[INFO_BAD_STEP] = k; ends[l] = stl; continue; }
      if (a->bound) {
        const double* b = a->bound + i * BOUND_SIZE;
        double J = b[BOUND_W_TENSION] * (L->Tmax > b[BOUND_T_FLOOR] ? L->Tmax : b[BOUND_T_FLOOR])
                 + b[BOUND_W_COMPRESSION] * (L->Cmax > b[BOUND_C_FLOOR] ? L->Cmax : b[BOUND_C_FLOOR]);
        if (J >= b[BOUND_J]) {
          info[INFO_BAD_STEP] = k; info[INFO_STEPS] = k + 1;
          ends[l] = ST_BOUND; from_new[l] = 1;
          continue;
        }
      }
      if (bad[l]) {
        for (int64_t j = 0; j < nS; ++j)
          if (!isfinite(Sn[j * LANES + l])) { info[INFO_BAD_INDEX] = j; break; }
        info[INFO_BAD_STEP] = k; ends[l] = ST_NONFINITE;
        continue;
      }
      L->k = k + 1;
      info[INFO_STEPS] = k + 1;
      done_steps++;
    }
    /* the lanes that end: their final state, their status */
    for (int l = 0; l < LANES; ++l) {
      if (!ends[l]) continue;
      const double* src = from_new[l] ? Sn : S;
      int64_t i = lane[l].train;
      for (int64_t j = 0; j < nS; ++j) a->S_out[i * nS + j] = src[j * LANES + l];
      a->info[i * INFO_SIZE + INFO_RECORDS] = lane[l].nrec;
      a->status[i] = ends[l];
    }
    { double* tmp = S; S = Sn; Sn = tmp; }      /* every lane's new state at once */
    for (int l = 0; l < LANES; ++l)
      if (ends[l]) LOAD(l);                     /* the next train, into the new state */
    if (a->progress && a->progress_every > 0 && done_steps >= next_tick) {
      next_tick = done_steps + a->progress_every;
      FTZ_PAUSE
      int stop = a->progress(done_steps);
      FTZ_RESUME
      if (stop) { status_all = ST_INTERRUPTED; break; }
    }
  }
done:
  FTZ_OFF
  free(oarg); free(ores); free(iw); free(ow); free(lw); free(st); free(S); free(Sn); free(Pv); free(F);
  free(tv); free(hv); free(udv); free(uv); free(Sl); free(store);
  return status_all;
}
