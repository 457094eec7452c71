/* FMI 2.0 Co-Simulation wrapper of the symtrain stepping library (one train structure).
 *
 * Value references (generated in symtrain_fmu.h from the model's layouts):
 *   Real outputs   FMU_VR_Y .. +NY-1      the recorded outputs (positions, speeds, coupler
 *                                         forces, brake pressures, ...), SI
 *   Real inputs    FMU_VR_U .. +NL-1      command of each locomotive in [-1, 1]
 *                  FMU_VR_BRAKE           brake-pipe reduction [Pa]
 *                  FMU_VR_EMERGENCY       1: the reduction is an emergency application
 *                  FMU_VR_FEXT .. +NV-1   external force on each vehicle [N]
 *   Real params    FMU_VR_PAYLOAD .. +NV-1  payload of each vehicle [kg] (wagons)
 *                  FMU_VR_DELAY           radio delay of the remote locomotives [s]
 *   Integer output FMU_VR_STATUS          the stepping library's status code
 * The parameters enter the runtime vector P at initialisation through the generated
 * PARAMS function (the same packing code as the simulator): no rebuild for new values.
 * Memory comes from the environment's allocateMemory at instantiation only.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

/* model steps of one fmi2DoStep at most (a day at 10 ms): a longer communication step is
 * refused with its reason instead of computing for hours (or overflowing the count) */
#define FMU_MAX_SUBSTEPS 10000000LL
/* inputs beyond these are refused with their reason (they would end the run as non-finite) */
#define FMU_MAX_FORCE 1e8       /* [N] |F_ext| of a vehicle: 100 MN, ~3x the weight of a 3000 t train */
#define FMU_MAX_PAYLOAD 1e6     /* [kg] a wagon's payload: 1000 t */

#include "fmi2Functions.h"
#include "symtrain_stepper.h"
#include "symtrain_fmu.h"

typedef enum { PH_INSTANTIATED, PH_INIT, PH_STEP, PH_TERMINATED, PH_ERROR } phase_t;

typedef struct {
  symtrain_stepper_mem mem;
  fmi2CallbackFunctions cb;
  char name[128];
  phase_t phase;
  double t_start;
  double u[SYMTRAIN_NL + 1], F_ext[SYMTRAIN_NV], payload[SYMTRAIN_NV], delay_s;
  double brake, emergency;
  double y[SYMTRAIN_NY], P[SYMTRAIN_NP];
  int y_valid, status;
  casadi_real pw[FMU_PARAMS_W_SZ + 1];
  casadi_int piw[FMU_PARAMS_IW_SZ + 1];
  const casadi_real* parg[FMU_PARAMS_ARG_SZ + 1];
  casadi_real* pres[FMU_PARAMS_RES_SZ + 1];
} instance_t;

static void logmsg(instance_t* c, fmi2Status st, const char* msg)
{
  if (c && c->cb.logger) c->cb.logger(c->cb.componentEnvironment, c->name, st, "symtrain", "%s", msg);
}

static fmi2Status fail(instance_t* c, const char* msg)
{
  logmsg(c, fmi2Error, msg);
  if (c) c->phase = PH_ERROR;
  return fmi2Error;
}

/* an input the stepping library refused (apply_inputs), said in the log */
static fmi2Status input_failed(instance_t* c, int st, const char* where)
{
  char msg[512];
  if (st == ST_TABLE_FULL)
    snprintf(msg, sizeof msg, "%s: the brake input changed more often than its event table holds "
             "(%d changes whose responses have not settled, i.e. within %.3g s): hold the brake input "
             "longer, or change it in fewer, larger steps", where, (int)SYMTRAIN_BRAKE_CAP, (double)FMU_HOLD);
  else
    snprintf(msg, sizeof msg, "%s: input refused by the stepping library (status %d)", where, st);
  return fail(c, msg);
}

static void defaults(instance_t* c)
{
  memset(c->u, 0, sizeof(c->u));
  memset(c->F_ext, 0, sizeof(c->F_ext));
  for (int i = 0; i < SYMTRAIN_NV; ++i) c->payload[i] = FMU_PAYLOAD0[i];
  c->delay_s = FMU_DELAY0;
  c->brake = 0.0;
  c->emergency = 0.0;
  c->y_valid = 0;
  c->status = ST_OK;
}

FMI2_Export const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char* fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
  (void)c; (void)on; (void)n; (void)cats;
  return fmi2OK;
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String loc,
                                          const fmi2CallbackFunctions* cb, fmi2Boolean visible, fmi2Boolean logging)
{
  (void)loc; (void)visible; (void)logging;
  if (!cb || !cb->allocateMemory || !cb->freeMemory) return NULL;
  if (type != fmi2CoSimulation || !guid || strcmp(guid, FMU_GUID) != 0) {
    if (cb->logger) cb->logger(cb->componentEnvironment, name ? name : "?", fmi2Error, "symtrain",
                               "%s", "wrong FMU type or GUID");
    return NULL;
  }
  instance_t* c = (instance_t*)cb->allocateMemory(1, sizeof(instance_t));
  if (!c) return NULL;
  memset(c, 0, sizeof(*c));
  c->cb = *cb;
  snprintf(c->name, sizeof(c->name), "%s", name ? name : "symtrain");
  casadi_int a, r, i, w;
  FMU_PARAMS_WORK(&a, &r, &i, &w);
  if (a > FMU_PARAMS_ARG_SZ || r > FMU_PARAMS_RES_SZ || i > FMU_PARAMS_IW_SZ || w > FMU_PARAMS_W_SZ) {
    if (cb->logger) cb->logger(cb->componentEnvironment, c->name, fmi2Error, "symtrain", "%s",
                               "work arrays of the parameter function larger than compiled for");
    cb->freeMemory(c);
    return NULL;
  }
  defaults(c);
  c->phase = PH_INSTANTIATED;
  return c;
}

FMI2_Export void fmi2FreeInstance(fmi2Component comp)
{
  instance_t* c = (instance_t*)comp;
  if (c) c->cb.freeMemory(c);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tol_defined, fmi2Real tol,
                                           fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
  (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
  instance_t* c = (instance_t*)comp;
  if (!c || c->phase != PH_INSTANTIATED) return fail(c, "fmi2SetupExperiment: not after instantiation");
  c->t_start = start;
  return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
  instance_t* c = (instance_t*)comp;
  if (!c || c->phase != PH_INSTANTIATED) return fail(c, "fmi2EnterInitializationMode: wrong state");
  c->phase = PH_INIT;
  return fmi2OK;
}

static int apply_inputs(instance_t* c)
{
  int st = SYMTRAIN_SET_COMMAND(&c->mem, c->u);
  if (!st) st = SYMTRAIN_SET_FORCES(&c->mem, c->F_ext);
  if (!st) st = SYMTRAIN_SET_BRAKE(&c->mem, c->brake, c->emergency > 0.5);
  c->y_valid = 0;
  return st;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
  instance_t* c = (instance_t*)comp;
  if (!c || c->phase != PH_INIT) return fail(c, "fmi2ExitInitializationMode: wrong state");
  /* P from the parameters by the generated packing function */
  casadi_real payload[SYMTRAIN_NV], Pb[SYMTRAIN_NP], P[SYMTRAIN_NP];
  for (int i = 0; i < SYMTRAIN_NV; ++i) {
    if (!(c->payload[i] >= 0 && c->payload[i] <= FMU_MAX_PAYLOAD)) {
      char msg[160];
      snprintf(msg, sizeof msg, "payload of vehicle %d: %g kg; expected 0 to %g kg", i + 1, c->payload[i], FMU_MAX_PAYLOAD);
      return fail(c, msg);
    }
    payload[i] = (casadi_real)c->payload[i];
  }
  for (int i = 0; i < SYMTRAIN_NP; ++i) Pb[i] = (casadi_real)FMU_P0[i];
  c->parg[FMU_PARAMS_IN_payload] = payload; c->parg[FMU_PARAMS_IN_P_base] = Pb;
  c->pres[FMU_PARAMS_OUT_P] = P;
  if (FMU_PARAMS(c->parg, c->pres, c->piw, c->pw, 0)) return fail(c, "parameter evaluation failed");
  for (int i = 0; i < SYMTRAIN_NP; ++i) c->P[i] = (double)P[i];
  if (!(c->delay_s >= 0) || c->delay_s > FMU_H * SYMTRAIN_MAX_DELAY) {
    char msg[160];
    snprintf(msg, sizeof msg, "radio_delay %g s: expected 0 to %g s", c->delay_s, FMU_H * SYMTRAIN_MAX_DELAY);
    return fail(c, msg);
  }
  int64_t delay = (int64_t)floor(c->delay_s / FMU_H + 0.5);
  if (SYMTRAIN_INIT(&c->mem, FMU_S0, c->P, c->t_start, FMU_H, delay, FMU_HOLD) != ST_OK)
    return fail(c, "initialisation of the stepping library failed");
  int st_in = apply_inputs(c);
  if (st_in) return input_failed(c, st_in, "fmi2ExitInitializationMode");
  c->phase = PH_STEP;
  return fmi2OK;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component comp)
{
  instance_t* c = (instance_t*)comp;
  if (!c) return fmi2Error;
  if (c->phase == PH_STEP) SYMTRAIN_TERMINATE(&c->mem);
  c->phase = PH_TERMINATED;
  return fmi2OK;
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component comp)
{
  instance_t* c = (instance_t*)comp;
  if (!c) return fmi2Error;
  if (c->phase == PH_STEP) SYMTRAIN_TERMINATE(&c->mem);
  defaults(c);
  c->phase = PH_INSTANTIATED;
  return fmi2OK;
}

static int in_range(fmi2ValueReference v, unsigned lo, unsigned n) { return v >= lo && v < lo + n; }

FMI2_Export fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
  instance_t* c = (instance_t*)comp;
  if (!c || (n && (!vr || !value))) return fmi2Error;
  for (size_t k = 0; k < n; ++k) {
    fmi2ValueReference v = vr[k];
    if (in_range(v, FMU_VR_Y, SYMTRAIN_NY)) {
      if (c->phase != PH_STEP && c->phase != PH_TERMINATED) { value[k] = 0.0; continue; }
      if (!c->y_valid) {
        if (SYMTRAIN_GET_OUTPUTS(&c->mem, c->y)) return fail(c, "output evaluation failed");
        c->y_valid = 1;
      }
      value[k] = c->y[v - FMU_VR_Y];
    } else if (in_range(v, FMU_VR_U, SYMTRAIN_NL)) value[k] = c->u[v - FMU_VR_U];
    else if (v == FMU_VR_BRAKE) value[k] = c->brake;
    else if (v == FMU_VR_EMERGENCY) value[k] = c->emergency;
    else if (in_range(v, FMU_VR_FEXT, SYMTRAIN_NV)) value[k] = c->F_ext[v - FMU_VR_FEXT];
    else if (in_range(v, FMU_VR_PAYLOAD, SYMTRAIN_NV)) value[k] = c->payload[v - FMU_VR_PAYLOAD];
    else if (v == FMU_VR_DELAY) value[k] = c->delay_s;
    else return fail(c, "fmi2GetReal: unknown value reference");
  }
  return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
  instance_t* c = (instance_t*)comp;
  if (!c || (n && (!vr || !value))) return fmi2Error;
  int params_ok = c->phase == PH_INSTANTIATED || c->phase == PH_INIT;
  for (size_t k = 0; k < n; ++k) {
    fmi2ValueReference v = vr[k];
    double x = value[k];
    char msg[256];
    if (!isfinite(x)) {
      snprintf(msg, sizeof msg, "fmi2SetReal: value reference %u: %g is not a finite value", (unsigned)v, x);
      return fail(c, msg);
    }
    if (in_range(v, FMU_VR_U, SYMTRAIN_NL)) c->u[v - FMU_VR_U] = x;      /* clipped to [-1, 1] */
    else if (v == FMU_VR_BRAKE) {
      if (x < 0) {
        snprintf(msg, sizeof msg, "fmi2SetReal: brake_reduction %g Pa: a reduction of the pipe pressure is >= 0", x);
        return fail(c, msg);
      }
      c->brake = x;
    }
    else if (v == FMU_VR_EMERGENCY) c->emergency = x;
    else if (in_range(v, FMU_VR_FEXT, SYMTRAIN_NV)) {
      if (fabs(x) > FMU_MAX_FORCE) {
        snprintf(msg, sizeof msg, "fmi2SetReal: F_ext of vehicle %u: %g N; at most %g N either way",
                 (unsigned)(v - FMU_VR_FEXT + 1), x, FMU_MAX_FORCE);
        return fail(c, msg);
      }
      c->F_ext[v - FMU_VR_FEXT] = x;
    }
    else if (in_range(v, FMU_VR_PAYLOAD, SYMTRAIN_NV) && params_ok) c->payload[v - FMU_VR_PAYLOAD] = x;
    else if (v == FMU_VR_DELAY && params_ok) c->delay_s = x;
    else return fail(c, "fmi2SetReal: not an input, or a parameter after initialisation");
  }
  if (c->phase == PH_STEP) {
    int st = apply_inputs(c);
    if (st) return input_failed(c, st, "fmi2SetReal");
  }
  return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Integer value[])
{
  instance_t* c = (instance_t*)comp;
  if (!c || (n && (!vr || !value))) return fmi2Error;
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] != FMU_VR_STATUS) return fail(c, "fmi2GetInteger: unknown value reference");
    value[k] = c->status;
  }
  return fmi2OK;
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real H, fmi2Boolean no_prior)
{
  (void)no_prior;
  instance_t* c = (instance_t*)comp;
  if (!c || c->phase != PH_STEP) return fail(c, "fmi2DoStep: not initialised");
  if (!isfinite(t) || !isfinite(H)) return fail(c, "fmi2DoStep: the time and the communication step must be finite");
  double n_real = H / FMU_H;
  if (n_real > (double)FMU_MAX_SUBSTEPS) {
    char msg[256];
    snprintf(msg, sizeof msg, "fmi2DoStep: a communication step of %g s is more than %lld model steps of %g s; "
             "step in shorter communication steps", (double)H, (long long)FMU_MAX_SUBSTEPS, (double)FMU_H);
    return fail(c, msg);
  }
  long long n = (long long)floor(n_real + 0.5);
  if (n < 1 || fabs(n_real - (double)n) > 1e-6) return fail(c, "fmi2DoStep: the communication step must be a multiple of the model step");
  if (fabs(t - SYMTRAIN_TIME(&c->mem)) > 1e-9 * (1.0 + fabs(t))) return fail(c, "fmi2DoStep: time does not match the FMU's");
  for (long long k = 0; k < n; ++k) {
    int st = SYMTRAIN_STEP(&c->mem);
    if (st) {
      char msg[200];
      c->status = st;
      snprintf(msg, sizeof msg, "the train simulation stopped at t = %g s (status %d: %s)", SYMTRAIN_TIME(&c->mem), st,
               st == ST_NONFINITE ? "a state became non-finite" : st == ST_EVAL ? "an evaluation failed" : "refused");
      return fail(c, msg);
    }
  }
  c->y_valid = 0;
  return fmi2OK;
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* v) { (void)c; (void)s; (void)v; return fmi2Discard; }
FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* v) { (void)c; (void)s; (void)v; return fmi2Discard; }
FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* v) { (void)c; (void)s; (void)v; return fmi2Discard; }
FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* v) { (void)c; (void)s; (void)v; return fmi2Discard; }
FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* v) { (void)c; (void)s; (void)v; return fmi2Discard; }

/* not provided (declared false in the model description) */
FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { (void)vr; (void)v; return n ? fail((instance_t*)c, "no Boolean variables") : fmi2OK; }
FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { (void)vr; (void)v; return n ? fail((instance_t*)c, "no String variables") : fmi2OK; }
FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { (void)vr; (void)v; return n ? fail((instance_t*)c, "no settable Integer variables") : fmi2OK; }
FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { (void)vr; (void)v; return n ? fail((instance_t*)c, "no Boolean variables") : fmi2OK; }
FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { (void)vr; (void)v; return n ? fail((instance_t*)c, "no String variables") : fmi2OK; }
FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* s) { (void)s; return fail((instance_t*)c, "FMU state not supported"); }
FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return fail((instance_t*)c, "FMU state not supported"); }
FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s) { (void)s; return fail((instance_t*)c, "FMU state not supported"); }
FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t* n) { (void)s; (void)n; return fail((instance_t*)c, "FMU state not supported"); }
FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { (void)s; (void)b; (void)n; return fail((instance_t*)c, "FMU state not supported"); }
FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s) { (void)b; (void)n; (void)s; return fail((instance_t*)c, "FMU state not supported"); }
FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[], size_t na, const fmi2ValueReference b[], size_t nb, const fmi2Real d[], fmi2Real e[]) { (void)a; (void)na; (void)b; (void)nb; (void)d; (void)e; return fail((instance_t*)c, "directional derivatives not provided"); }
FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) { (void)vr; (void)o; (void)v; return n ? fail((instance_t*)c, "input derivatives not supported") : fmi2OK; }
FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) { (void)vr; (void)o; (void)v; return n ? fail((instance_t*)c, "output derivatives not supported") : fmi2OK; }
