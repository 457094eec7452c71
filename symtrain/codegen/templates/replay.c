/* Example host of the stepping library: replays a recorded manoeuvre.
 *
 *   ./replay [S0.bin P.bin commands.bin]
 *
 * commands.bin holds, per step, the command of each locomotive (float64, NL per step, the
 * manoeuvre's driver as simulated by symtrain); the brake events of the manoeuvre are in
 * the parameter vector P.  It prints the max tension and compression per train and, when
 * built with -DSYMTRAIN_COUNT_ALLOC and -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,
 * the heap allocations made after init (there must be none).
 */
#include <stdio.h>
#include <stdlib.h>
#include "symtrain_stepper.h"
#include "symtrain_train.h"

#ifdef SYMTRAIN_COUNT_ALLOC
static long allocations = 0;
void* __real_malloc(size_t n);
void* __real_calloc(size_t n, size_t s);
void* __real_realloc(void* p, size_t n);
void* __wrap_malloc(size_t n) { ++allocations; return __real_malloc(n); }
void* __wrap_calloc(size_t n, size_t s) { ++allocations; return __real_calloc(n, s); }
void* __wrap_realloc(void* p, size_t n) { ++allocations; return __real_realloc(p, n); }
#endif

static double* load(const char* f, long n)
{
  FILE* fh = fopen(f, "rb");
  if (!fh) { fprintf(stderr, "cannot open %s\n", f); exit(2); }
  double* a = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
  if (!a || fread(a, sizeof(double), (size_t)n, fh) != (size_t)n) { fprintf(stderr, "short file %s\n", f); exit(2); }
  fclose(fh);
  return a;
}

static symtrain_stepper_mem mem;   /* compile-time size: no allocation by the library */
static double y[SYMTRAIN_NY];

int main(int argc, char** argv)
{
  const char* f_s0 = argc > 3 ? argv[1] : "S0.bin";
  const char* f_p = argc > 3 ? argv[2] : "P.bin";
  const char* f_u = argc > 3 ? argv[3] : "commands.bin";
  double* S0 = load(f_s0, SYMTRAIN_NS);
  double* P = load(f_p, SYMTRAIN_NP);
  double* U = load(f_u, (long)SYMTRAIN_REPLAY_STEPS * (SYMTRAIN_NL > 0 ? SYMTRAIN_NL : 1));
  double tmax = 0.0, cmax = 0.0;
  int it = -1, ic = -1;
  int st = SYMTRAIN_INIT(&mem, S0, P, 0.0, SYMTRAIN_REPLAY_H, SYMTRAIN_REPLAY_DELAY, SYMTRAIN_REPLAY_HOLD);
#ifdef SYMTRAIN_COUNT_ALLOC
  long before = allocations;
#endif
  for (long k = 0; st == ST_OK && k < SYMTRAIN_REPLAY_STEPS; ++k) {
    if (SYMTRAIN_NL > 0) st = SYMTRAIN_SET_COMMAND(&mem, U + k * SYMTRAIN_NL);
    if (st == ST_OK) st = SYMTRAIN_GET_OUTPUTS(&mem, y);
    for (int c = 0; st == ST_OK && c < SYMTRAIN_NC; ++c) {
      double f = y[SYMTRAIN_Y_F + c];
      if (f > tmax) { tmax = f; it = c; }
      if (-f > cmax) { cmax = -f; ic = c; }
    }
    if (st == ST_OK && k + 1 < SYMTRAIN_REPLAY_STEPS) st = SYMTRAIN_STEP(&mem);
  }
#ifdef SYMTRAIN_COUNT_ALLOC
  long after = allocations - before;
#endif
  double t_end = SYMTRAIN_TIME(&mem);
  SYMTRAIN_TERMINATE(&mem);
  printf("status %d time %.6f\nmax_tension_N %.9e coupler %d\nmax_compression_N %.9e coupler %d\n",
         st, t_end, tmax, it, cmax, ic);
#ifdef SYMTRAIN_COUNT_ALLOC
  printf("allocations_after_init %ld\n", after);
#endif
  free(S0); free(P); free(U);
  return st == ST_OK ? 0 : 1;
}
