/* symtrain stepping library: one train structure advanced one fixed step at a time, with
 * inputs from outside (a real-time target, hardware in the loop, an FMU).
 *
 * Compiled with the CasADi-generated step_io / output_io functions and the generated
 * header symtrain_stepper.h (sizes, prefixed names, input/output positions, the memory
 * struct).  All state lives in caller-supplied memory of the compile-time size
 * sizeof(symtrain_stepper_mem): no allocation, no I/O and no printf anywhere here.
 *
 *   init(mem, S0, P, t0, h, delay_steps, hold)   copy the state and the runtime parameters
 *   set_command(mem, u[NL])                      command of each locomotive in [-1, 1]
 *   set_brake(mem, reduction_Pa, emergency)      brake-pipe reduction commanded from now on
 *   set_forces(mem, F[NV])                       external forces on the bodies [N]
 *   step(mem)                                    advance one step of size h
 *   get_outputs(mem, y[NY])                      the recorded outputs at the current time
 *   get_state(mem, S[NS]), time(mem), status(mem), terminate(mem)
 *   play(mem, n, u[(n+1) NL], nsel, idx[nsel], Y[(n+1) nsel], done)
 *                                                open loop: per row k the commands u[k],
 *                                                the outputs idx recorded, then a step
 *
 * Internally every array is casadi_real (double by default; -Dcasadi_real=float gives a
 * single-precision build), the API speaks double.
 *
 * Remote locomotives take the command of delay_steps steps earlier (radio), exactly as the
 * simulator's loop does.  A brake command change becomes an event in the runtime brake
 * table(s) at the current time; events older than `hold` seconds (every vehicle has seen
 * them) are merged to free a slot.  Every function returns a status code ST_*.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "symtrain_stepper.h"


#define LIVE 0x53594d54  /* "SYMT": set by init, cleared by terminate */

static int live(const symtrain_stepper_mem* m) { return m != 0 && m->magic == LIVE; }

static int work_fits(void)
{
  casadi_int a, r, i, w;
  STEP_IO_WORK(&a, &r, &i, &w);
  if (a > SYMTRAIN_ARG_SZ || r > SYMTRAIN_RES_SZ || i > SYMTRAIN_IW_SZ || w > SYMTRAIN_W_SZ) return 0;
  OUTPUT_IO_WORK(&a, &r, &i, &w);
  if (a > SYMTRAIN_ARG_SZ || r > SYMTRAIN_RES_SZ || i > SYMTRAIN_IW_SZ || w > SYMTRAIN_W_SZ) return 0;
  return 1;
}

SYMTRAIN_API size_t SYMTRAIN_MEM_SIZE(void) { return sizeof(symtrain_stepper_mem); }

SYMTRAIN_API int SYMTRAIN_INIT(symtrain_stepper_mem* m, const double* S0, const double* P, double t0, double h,
                               int64_t delay_steps, double hold)
{
  if (!m || !S0 || !P || !(h > 0) || !isfinite(t0) || !(hold >= 0)) return ST_BADARG;
  if (delay_steps < 0 || delay_steps > SYMTRAIN_MAX_DELAY) return ST_BADARG;
  if (!work_fits()) return ST_NOMEM;
  memset(m, 0, sizeof(*m));
  for (int i = 0; i < SYMTRAIN_NS; ++i) { if (!isfinite(S0[i])) return ST_BADARG; m->S[i] = (casadi_real)S0[i]; }
  for (int i = 0; i < SYMTRAIN_NP; ++i) { if (!isfinite(P[i])) return ST_BADARG; m->P[i] = (casadi_real)P[i]; }
  m->t0 = t0; m->t = t0; m->h = h; m->k = 0; m->delay = delay_steps; m->hold = hold;
  /* the commanded reduction so far: the sum of the changes in the brake table */
  m->reduction = 0.0;
  for (int j = 0; j < SYMTRAIN_BRAKE_CAP; ++j) m->reduction += m->P[SYMTRAIN_BRAKE_OFF + SYMTRAIN_BRAKE_CAP + j];
  m->status = ST_OK;
  m->magic = LIVE;
  return ST_OK;
}

SYMTRAIN_API int SYMTRAIN_SET_COMMAND(symtrain_stepper_mem* m, const double* u)
{
  if (!live(m) || (SYMTRAIN_NL > 0 && !u)) return ST_BADARG;
  for (int l = 0; l < SYMTRAIN_NL; ++l) {
    if (!isfinite(u[l])) return ST_BADARG;
    m->u[l] = (casadi_real)(u[l] > 1.0 ? 1.0 : (u[l] < -1.0 ? -1.0 : u[l]));
  }
  return ST_OK;
}

SYMTRAIN_API int SYMTRAIN_SET_FORCES(symtrain_stepper_mem* m, const double* F)
{
  if (!live(m) || !F) return ST_BADARG;
  for (int i = 0; i < SYMTRAIN_NV; ++i) {
    if (!isfinite(F[i])) return ST_BADARG;
    m->F_ext[i] = (casadi_real)F[i];
  }
  return ST_OK;
}

/* Add (t, change...) to a table of `cap` events laid out as cols columns of cap entries
 * (times first).  A free slot has all changes zero; if none is free, the two oldest events
 * that every vehicle has seen (older than t - hold) are merged into one. */
static int add_event(casadi_real* tab, int cap, int cols, double t, const double* change, double hold)
{
  int free_slot = -1;
  for (int j = 0; j < cap && free_slot < 0; ++j) {
    int used = 0;
    for (int c = 1; c < cols; ++c) used |= tab[c * cap + j] != 0.0;
    if (!used) free_slot = j;
  }
  if (free_slot < 0) {
    int a = -1, b = -1;
    for (int j = 0; j < cap; ++j) {
      if (tab[j] > t - hold) continue;
      if (a < 0 || tab[j] < tab[a]) { b = a; a = j; }
      else if (b < 0 || tab[j] < tab[b]) b = j;
    }
    if (b < 0) return ST_TABLE_FULL;
    for (int c = 1; c < cols; ++c) { tab[c * cap + b] += tab[c * cap + a]; tab[c * cap + a] = 0; }
    tab[a] = 0;
    free_slot = a;
  }
  tab[free_slot] = (casadi_real)t;
  for (int c = 1; c < cols; ++c) tab[c * cap + free_slot] = (casadi_real)change[c - 1];
  return ST_OK;
}

SYMTRAIN_API int SYMTRAIN_SET_BRAKE(symtrain_stepper_mem* m, double reduction, int emergency)
{
  if (!live(m) || !isfinite(reduction) || reduction < 0) return ST_BADARG;
  double d = reduction - m->reduction;
  double em = emergency ? 1.0 : 0.0;
  if (d == 0.0 && em == m->emergency) return ST_OK;
  double ch[SYMTRAIN_EVENT_CHANGES] = {d, em - m->emergency};   /* stepper.py's EVENT_CHANGES */
  int st = add_event(m->P + SYMTRAIN_BRAKE_OFF, SYMTRAIN_BRAKE_CAP, SYMTRAIN_BRAKE_COLS, m->t, ch, m->hold);
  if (st) return st;
#if SYMTRAIN_PNEU_CMD_OFF >= 0
  st = add_event(m->P + SYMTRAIN_PNEU_CMD_OFF, SYMTRAIN_PNEU_CMD_CAP, SYMTRAIN_PNEU_CMD_COLS, m->t, ch, m->hold);
  if (st) return st;
#endif
  m->reduction = reduction;
  m->emergency = em;
  return ST_OK;
}

static void delayed_command(const symtrain_stepper_mem* m, casadi_real* u_del)
{
  if (m->delay == 0) { for (int l = 0; l < SYMTRAIN_NL; ++l) u_del[l] = m->u[l]; return; }
  /* ring row k % delay holds the command of step k - delay (zero before t0) */
  const casadi_real* row = m->ring + (m->k % m->delay) * (SYMTRAIN_NL + 1);
  for (int l = 0; l < SYMTRAIN_NL; ++l) u_del[l] = row[l];
}

SYMTRAIN_API int SYMTRAIN_STEP(symtrain_stepper_mem* m)
{
  if (!live(m)) return ST_BADARG;
  if (m->status != ST_OK) return m->status;
  casadi_real u_del[SYMTRAIN_NL + 1];
  delayed_command(m, u_del);
  casadi_real t = (casadi_real)m->t, h = (casadi_real)m->h;
  m->arg[STEP_IO_IN_S] = m->S; m->arg[STEP_IO_IN_P] = m->P; m->arg[STEP_IO_IN_t] = &t;
  m->arg[STEP_IO_IN_h] = &h; m->arg[STEP_IO_IN_u] = m->u; m->arg[STEP_IO_IN_u_del] = u_del;
  m->arg[STEP_IO_IN_F_ext] = m->F_ext;
  m->res[STEP_IO_OUT_S_next] = m->Sn; m->res[STEP_IO_OUT_F] = m->F;
  if (STEP_IO(m->arg, m->res, m->iw, m->w, 0)) return m->status = ST_EVAL;
  for (int i = 0; i < SYMTRAIN_NS; ++i) if (!isfinite(m->Sn[i])) return m->status = ST_NONFINITE;
  for (int c = 0; c < SYMTRAIN_NC; ++c) if (!isfinite(m->F[c])) return m->status = ST_NONFINITE;
  if (m->delay > 0) {
    casadi_real* row = m->ring + (m->k % m->delay) * (SYMTRAIN_NL + 1);
    for (int l = 0; l < SYMTRAIN_NL; ++l) row[l] = m->u[l];   /* read back delay steps later */
  }
  memcpy(m->S, m->Sn, sizeof(m->S));
  m->k += 1;
  m->t = m->t0 + (double)m->k * m->h;   /* as the simulator's loop: no accumulated rounding */
  return ST_OK;
}

/* the outputs at the current time into m->y */
static int eval_outputs(symtrain_stepper_mem* m)
{
  casadi_real u_del[SYMTRAIN_NL + 1];
  delayed_command(m, u_del);
  casadi_real t = (casadi_real)m->t;
  m->arg[OUTPUT_IO_IN_S] = m->S; m->arg[OUTPUT_IO_IN_P] = m->P; m->arg[OUTPUT_IO_IN_t] = &t;
  m->arg[OUTPUT_IO_IN_u] = m->u; m->arg[OUTPUT_IO_IN_u_del] = u_del; m->arg[OUTPUT_IO_IN_F_ext] = m->F_ext;
  m->res[OUTPUT_IO_OUT_y] = m->y;
  return OUTPUT_IO(m->arg, m->res, m->iw, m->w, 0) ? ST_EVAL : ST_OK;
}

SYMTRAIN_API int SYMTRAIN_GET_OUTPUTS(symtrain_stepper_mem* m, double* y)
{
  if (!live(m) || !y) return ST_BADARG;
  int st = eval_outputs(m);
  if (st) return st;
  for (int i = 0; i < SYMTRAIN_NY; ++i) y[i] = (double)m->y[i];
  return ST_OK;
}

/* Open-loop playback of a command schedule, the same calls as set_command / get_outputs /
 * step from a host, without a host call per step: for k = 0..n the commands u[k NL ..]
 * are set, the outputs y[idx[j]] written to Y[k nsel + j], and (for k < n) one step made.
 * *done: rows written.  Stops at the first status other than OK and returns it. */
SYMTRAIN_API int SYMTRAIN_PLAY(symtrain_stepper_mem* m, int64_t n, const double* u, int64_t nsel,
                               const int64_t* idx, double* Y, int64_t* done)
{
  if (!live(m) || n < 0 || nsel < 0 || !done || (SYMTRAIN_NL > 0 && !u) || (nsel > 0 && (!idx || !Y)))
    return ST_BADARG;
  *done = 0;
  for (int64_t j = 0; j < nsel; ++j) if (idx[j] < 0 || idx[j] >= SYMTRAIN_NY) return ST_BADARG;
  for (int64_t k = 0; k <= n; ++k) {
    int st = SYMTRAIN_SET_COMMAND(m, u + k * SYMTRAIN_NL);
    if (!st) st = eval_outputs(m);
    if (st) return st;
    for (int64_t j = 0; j < nsel; ++j) Y[k * nsel + j] = (double)m->y[idx[j]];
    *done = k + 1;
    if (k < n && (st = SYMTRAIN_STEP(m))) return st;
  }
  return ST_OK;
}

SYMTRAIN_API int SYMTRAIN_GET_STATE(const symtrain_stepper_mem* m, double* S)
{
  if (!live(m) || !S) return ST_BADARG;
  for (int i = 0; i < SYMTRAIN_NS; ++i) S[i] = (double)m->S[i];
  return ST_OK;
}

SYMTRAIN_API double SYMTRAIN_TIME(const symtrain_stepper_mem* m) { return live(m) ? m->t : NAN; }

SYMTRAIN_API int SYMTRAIN_STATUS(const symtrain_stepper_mem* m) { return live(m) ? m->status : ST_BADARG; }

SYMTRAIN_API int SYMTRAIN_TERMINATE(symtrain_stepper_mem* m)
{
  if (!live(m)) return ST_BADARG;
  m->magic = 0;
  return ST_OK;
}
