/* symtrain fixed-step runner.  Compiled together with the CasADi-generated code of one
 * train structure; STEP, OUTPUT and RUN are defined on the command line with the kernel's
 * unique prefix, so several kernels can live in one process.
 *
 * The whole time loop runs here: no Python per step.  Per step it
 *   - calls STEP(S, P, t, h, u_del) -> (S_next, u, F),
 *   - keeps the radio-delay ring buffer of the driver command (exact fixed-step delay),
 *   - keeps running extremes of every coupler force with their times,
 *   - stops on a non-finite state or a runaway coupler force and reports where,
 *   - records OUTPUT(S, P, t, u_del) every `stride` steps,
 *   - writes time-series inputs (the offline brake solution) into the parameter vector:
 *     n_series columns sampled every dts from t0s, linearly interpolated, at P[p_off..].
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE2__)
#include <xmmintrin.h>
/* Flush denormals to zero during the run: relaxing internal states (Maxwell forces of
 * separated buffers) decay into the denormal range, where x86 arithmetic is ~100x
 * slower.  Values below 1e-308 carry no physics; the caller's mode is restored. */
#define FTZ_ON unsigned int csr_saved = _mm_getcsr(); _mm_setcsr(csr_saved | 0x8040);
#define FTZ_OFF _mm_setcsr(csr_saved);
#else
#define FTZ_ON
#define FTZ_OFF
#endif

#ifndef casadi_real
#define casadi_real double
#endif
#ifndef casadi_int
#define casadi_int long long int
#endif

int STEP(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int STEP_WORK(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);
int OUTPUT(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int OUTPUT_WORK(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);

/* status codes */
#define ST_OK 0
#define ST_NONFINITE 1
#define ST_RUNAWAY 2
#define ST_STOPPED 3
#define ST_NOMEM 4
#define ST_EVAL 5

/* info[0]: steps done, info[1]: records written, info[2]: index of the bad quantity,
   info[3]: step of failure.  ext: per coupler (max, t_max, min, t_min). */
static void series_at(double t, const double* series, int n_series, long n_samp, double t0s,
                      double dts, double* dst)
{
  double s = (t - t0s) / dts;
  long i = (long)floor(s);
  if (i < 0) { i = 0; s = 0.0; }
  if (i >= n_samp - 1) { memcpy(dst, series + (n_samp - 1) * n_series, sizeof(double) * n_series); return; }
  double f = s - (double)i;
  const double* a = series + i * n_series;
  const double* b = a + n_series;
  for (int j = 0; j < n_series; ++j) dst[j] = a[j] + f * (b[j] - a[j]);
}

__attribute__((visibility("default")))
int RUN(int nS, int nC, int nY, int nv_off, int nv, int nP,
        const double* S0, const double* P0, double t0, double h, long nsteps, long stride,
        long delay, double F_runaway, double v_stop,
        const double* series, int n_series, long n_samp, double t0s, double dts, int p_off,
        double* S_out, double* Y, double* T, double* ext, long* info)
{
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
  long nbuf = delay > 0 ? delay : 1;  /* ring[k % delay] holds u of step k - delay */
  double* ring = malloc(sizeof(double) * nbuf);
  double* P = malloc(sizeof(double) * (nP + 1));
  int status = ST_OK;
  FTZ_ON
  if (!arg || !res || !iw || !w || !S || !Sn || !F || !ring || !P) { status = ST_NOMEM; goto done; }
  memcpy(S, S0, sizeof(double) * nS);
  memcpy(P, P0, sizeof(double) * nP);
  for (long k = 0; k < nbuf; ++k) ring[k] = 0.0;   /* remotes see no command before t0 */
  for (int c = 0; c < nC; ++c) { ext[4*c] = -INFINITY; ext[4*c+1] = t0; ext[4*c+2] = INFINITY; ext[4*c+3] = t0; }
  long nrec = 0;
  info[2] = -1; info[3] = -1;
  double t = t0, u = 0.0, udel = 0.0;
  for (long k = 0; k <= nsteps; ++k) {
    t = t0 + (double)k * h;
    udel = delay > 0 ? ring[k % nbuf] : 0.0;
    if (n_series > 0) series_at(t, series, n_series, n_samp, t0s, dts, P + p_off);
    if (k % stride == 0 || k == nsteps) {
      double tt = t, ud = udel;
      arg[0] = S; arg[1] = P; arg[2] = &tt; arg[3] = &ud;
      res[0] = Y + nrec * nY;
      if (OUTPUT(arg, res, iw, w, 0)) { status = ST_EVAL; break; }
      T[nrec] = t;
      nrec++;
      if (v_stop > 0 && k > 0) {
        double vmax = 0.0;
        for (int i = 0; i < nv; ++i) { double a = fabs(S[nv_off + i]); if (a > vmax) vmax = a; }
        if (vmax < v_stop) { status = ST_STOPPED; break; }
      }
    }
    if (k == nsteps) break;
    double tt = t, hh = h, ud = udel;
    arg[0] = S; arg[1] = P; arg[2] = &tt; arg[3] = &hh; arg[4] = &ud;
    res[0] = Sn; res[1] = &u; res[2] = F;
    if (STEP(arg, res, iw, w, 0)) { status = ST_EVAL; break; }
    if (delay > 0) ring[k % nbuf] = u;  /* read back `delay` steps later */
    for (int c = 0; c < nC; ++c) {
      double f = F[c];
      if (!(fabs(f) <= F_runaway)) { status = isfinite(f) ? ST_RUNAWAY : ST_NONFINITE; info[2] = nS + c; break; }
      if (f > ext[4*c]) { ext[4*c] = f; ext[4*c+1] = t; }
      if (f < ext[4*c+2]) { ext[4*c+2] = f; ext[4*c+3] = t; }
    }
    if (status) { info[3] = k; break; }
    for (int i = 0; i < nS; ++i) {
      if (!isfinite(Sn[i])) { status = ST_NONFINITE; info[2] = i; info[3] = k; break; }
    }
    if (status) break;
    memcpy(S, Sn, sizeof(double) * nS);
    info[0] = k + 1;
  }
  info[1] = nrec;
  memcpy(S_out, S, sizeof(double) * nS);
done:
  FTZ_OFF
  free(arg); free(res); free(iw); free(w); free(S); free(Sn); free(F); free(ring); free(P);
  return status;
}
