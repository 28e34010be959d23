/* fuzz_main.c -- memory-safety fuzz harness of the generated controllers.
 *
 * A tool of the checkout (tools/templates/fuzz_main.c), not generated and not shipped:
 * the same file drives every generated controller.  Build it in a directory written by
 * `pavedesign codegen` with the project's flags, the sanitizers and one of
 * -DPAVE_FUZZ_DMPC, -DPAVE_FUZZ_CDMPC, -DPAVE_FUZZ_DMPC_OBS, -DPAVE_FUZZ_DMPC_OBS_CONSTRAINED,
 * -DPAVE_FUZZ_MRAC, -DPAVE_FUZZ_PID:
 *
 *   gcc -std=c99 -Wall -Wextra -Werror -pedantic -ffp-contract=off -O2 \
 *       -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g \
 *       -DPAVE_FUZZ_CDMPC -I. fuzz_main.c pave_cdmpc.c pave_plant.c -o fuzz -lm
 *   ./fuzz STEPS SEED XLO_1 .. XLO_n XHI_1 .. XHI_n
 *   ./fuzz replay < commands
 *
 * XLO and XHI are the plant's equilibrium states at the valve limits U_MIN and U_MAX
 * (pavedesign: plant.steady_state(u)); the equilibria in between are affine in u.
 * (tools.fuzz.build_fuzz_harness and run_fuzz do both.)
 *
 * What it does: two controller instances A and B, each in a closed loop with its own
 * copy of the generated plant and its own random stream, are stepped interleaved in a
 * random order, STEPS samples each; then A's stream is replayed alone on a fresh
 * instance.  Every sample the measurement (the state xm and the load y) and the
 * reference r may be replaced by one of the input classes below:
 *   - extreme magnitudes: +-m 2^e, e uniform in [-1075, 1023] (about 1e-324 .. 1.8e308);
 *   - NaN, +inf, -inf;
 *   - denormals (+-m 2^-1022 .. 2^-1074), +-0, +-DBL_MAX;
 *   - the plausible value plus an extreme offset;
 * a NULL state measurement (state feedback) now and then; reference jumps (-2 .. 12 t,
 * beyond what the plant reaches) and reference samples from the classes above; random
 * re-inits (init with the equilibrium of a random voltage, with NULL xm0 or NaN y0, and
 * now and then a non-finite or out-of-range u0).  The plant is driven by the returned
 * voltage (it is restarted at an equilibrium if its state ever leaves +-1e12).
 *
 * Checks: every returned voltage is finite and inside [U_MIN, U_MAX]; the replay of A
 * alone gives bit-for-bit the voltages A gave interleaved with B (no hidden shared
 * state).  A sanitizer report aborts the program.  Output: one line
 *   fuzz <kind> steps=<total> bad_u=<n> mismatches=<n> faults=<n> reinits=<n> checksum=<x>
 * (steps, faults: hostile samples, and reinits count all three runs: A, B, A again),
 * exit status 0 when bad_u and mismatches are 0, 1 otherwise, 2 on wrong arguments.
 *
 * Replay mode (`./fuzz replay`, to rerun given inputs, e.g. a regression): one command
 * per stdin line, "i u0 y0 0" (init, xm0 = NULL), "i u0 y0 1 x_1 .. x_n" (init with
 * xm0), "s 0 y r" (step, xm = NULL) or "s 1 x_1 .. x_n y r"; prints "u status" per step
 * (status: pave_cdmpc_state.status for the constrained DMPC, else 0).
 */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pave_plant.h"

#if defined(PAVE_FUZZ_DMPC)
#include "pave_dmpc.h"
typedef pave_dmpc_state fz_state;
#define FZ_KIND "dmpc"
#define FZ_STATE_FEEDBACK 1
#define FZ_INIT(s, xm0, y0, u0) pave_dmpc_init((s), (xm0), (u0))
#define FZ_STEP(s, xm, y, r) pave_dmpc_step((s), (xm), (y), (r))
#define FZ_U_MIN PAVE_DMPC_U_MIN
#define FZ_U_MAX PAVE_DMPC_U_MAX
#elif defined(PAVE_FUZZ_CDMPC)
#include "pave_cdmpc.h"
typedef pave_cdmpc_state fz_state;
#define FZ_KIND "cdmpc"
#define FZ_STATE_FEEDBACK 1
#define FZ_INIT(s, xm0, y0, u0) pave_cdmpc_init((s), (xm0), (u0))
#define FZ_STEP(s, xm, y, r) pave_cdmpc_step((s), (xm), (y), (r))
#define FZ_U_MIN PAVE_CDMPC_U_MIN
#define FZ_U_MAX PAVE_CDMPC_U_MAX
#define FZ_STATUS(s) ((s)->status)
#elif defined(PAVE_FUZZ_DMPC_OBS) || defined(PAVE_FUZZ_DMPC_OBS_CONSTRAINED)
#include "pave_dmpc_obs.h"
typedef pave_dmpc_obs_state fz_state;
#if defined(PAVE_FUZZ_DMPC_OBS)
#define FZ_KIND "dmpc_obs"
#else
#define FZ_KIND "dmpc_obs_constrained"
#define FZ_STATUS(s) ((s)->qp.status)
#endif
#define FZ_STATE_FEEDBACK 0
/* output feedback on the measured load (the first signal; further ones zero) */
#define FZ_INIT(s, xm0, y0, u0) \
  pave_dmpc_obs_init((s), (const double[PAVE_DMPC_OBS_NY]){(y0)}, (u0))
#define FZ_STEP(s, xm, y, r) \
  pave_dmpc_obs_step((s), (const double[PAVE_DMPC_OBS_NY]){(y)}, (r))
#define FZ_U_MIN PAVE_DMPC_OBS_U_MIN
#define FZ_U_MAX PAVE_DMPC_OBS_U_MAX
#elif defined(PAVE_FUZZ_MRAC)
#include "pave_mrac.h"
typedef pave_mrac_state fz_state;
#define FZ_KIND "mrac"
#define FZ_STATE_FEEDBACK 0
#define FZ_INIT(s, xm0, y0, u0) pave_mrac_init((s), (y0), (u0))
#define FZ_STEP(s, xm, y, r) pave_mrac_step((s), (y), (r))
#define FZ_U_MIN PAVE_MRAC_U_MIN
#define FZ_U_MAX PAVE_MRAC_U_MAX
#elif defined(PAVE_FUZZ_PID)
#include "pave_pid.h"
typedef pave_pid_state fz_state;
#define FZ_KIND "pid"
#define FZ_STATE_FEEDBACK 0
#define FZ_INIT(s, xm0, y0, u0) pave_pid_init((s), (y0), (u0))
#define FZ_STEP(s, xm, y, r) pave_pid_step((s), (y), (r))
#define FZ_U_MIN PAVE_PID_U_MIN
#define FZ_U_MAX PAVE_PID_U_MAX
#endif
#ifndef FZ_STATUS
#define FZ_STATUS(s) 0
#endif
#if !defined(FZ_KIND)
#error "define one of PAVE_FUZZ_DMPC, PAVE_FUZZ_CDMPC, PAVE_FUZZ_DMPC_OBS, PAVE_FUZZ_DMPC_OBS_CONSTRAINED, PAVE_FUZZ_MRAC, PAVE_FUZZ_PID"
#endif

#define NX PAVE_PLANT_NX

static double x_lo[NX], x_hi[NX]; /* equilibria at U_MIN and U_MAX (read-only after main) */

/* splitmix64: one generator per instance, so an instance's inputs depend only on its seed */
typedef struct {
  unsigned long long s;
} fz_rng;

static unsigned long long fz_next(fz_rng *g) {
  unsigned long long z = (g->s += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

static double fz_uniform(fz_rng *g) { return (double)(fz_next(g) >> 11) * (1.0 / 9007199254740992.0); }

static int fz_int(fz_rng *g, int n) { return (int)(fz_uniform(g) * n); }

static double fz_sign(fz_rng *g) { return (fz_next(g) & 1ULL) ? -1.0 : 1.0; }

/* A hostile replacement of the plausible value v (one of the input classes above). */
static double fz_hostile(fz_rng *g, double v) {
  switch (fz_int(g, 8)) {
    case 0: return fz_sign(g) * ldexp(1.0 + fz_uniform(g), fz_int(g, 2099) - 1075);
    case 1: return NAN;
    case 2: return INFINITY;
    case 3: return -INFINITY;
    case 4: return fz_sign(g) * ldexp(fz_uniform(g), -1022 - fz_int(g, 53));  /* denormal */
    case 5: return fz_sign(g) * (fz_int(g, 2) ? DBL_MAX : 0.0);
    case 6: return v + fz_sign(g) * ldexp(1.0 + fz_uniform(g), fz_int(g, 2099) - 1075);
    default: return fz_sign(g) * pow(10.0, 200.0 + 108.0 * fz_uniform(g));  /* 1e200..1e308 */
  }
}

typedef struct {
  fz_state s;
  fz_rng g;
  double x[NX];  /* plant state */
  double r;      /* held reference */
  long faults, reinits;
} fz_instance;

static void fz_equilibrium(double u, double x[NX]) {
  const double a = (u - FZ_U_MIN) / (FZ_U_MAX - FZ_U_MIN);
  int i;
  for (i = 0; i < NX; ++i) x[i] = x_lo[i] + a * (x_hi[i] - x_lo[i]);
}

static void fz_reinit(fz_instance *in) {
  double u0 = FZ_U_MIN + (FZ_U_MAX - FZ_U_MIN) * fz_uniform(&in->g);
  double u0_given = u0, y0;
  int mode = fz_int(&in->g, 8);
  fz_equilibrium(u0, in->x);
  y0 = pave_plant_output(in->x);
  if (mode == 0) u0_given = fz_hostile(&in->g, u0);     /* NaN, inf, huge u0 */
  if (mode == 1) u0_given = FZ_U_MAX + 10.0 * fz_uniform(&in->g); /* out of range */
  if (mode == 2) y0 = NAN;                               /* MRAC: take the first y */
  FZ_INIT(&in->s, mode == 3 ? (const double *)0 : in->x, y0, u0_given);
  (void)y0;
  in->reinits += 1;
}

static void fz_start(fz_instance *in, unsigned long long seed) {
  memset(in, 0, sizeof *in);
  in->g.s = seed;
  in->r = 4.0;
  fz_reinit(in);
  in->reinits = 0;
}

/* One closed-loop sample of an instance; returns the controller's voltage. */
static double fz_sample(fz_instance *in) {
  fz_rng *g = &in->g;
  double xm[NX], y, r, u;
  const double *xm_arg = xm;
  int i, faulty = 0;
  if (fz_uniform(g) < 1e-3) fz_reinit(in);
  if (fz_uniform(g) < 0.01) in->r = -2.0 + 14.0 * fz_uniform(g);  /* reference jump */
  for (i = 0; i < NX; ++i) xm[i] = in->x[i];
  y = pave_plant_output(in->x);
  r = in->r;
  if (fz_uniform(g) < 0.05) {  /* a hostile sample: 1-3 values replaced */
    int n = 1 + fz_int(g, 3);
    faulty = 1;
    while (n--) {
      int which = fz_int(g, NX + 3);
      if (which < NX) xm[which] = fz_hostile(g, xm[which]);
      else if (which == NX) y = fz_hostile(g, y);
      else if (which == NX + 1) r = fz_hostile(g, r);
      else xm_arg = 0;  /* no state measurement */
    }
  }
  if (fz_uniform(g) < 0.002) {  /* the held reference itself becomes hostile */
    in->r = fz_hostile(g, in->r);
    faulty = 1;
  }
  in->faults += faulty;
  u = FZ_STEP(&in->s, xm_arg, y, r);
  (void)xm_arg;
  if (isfinite(u) && u >= FZ_U_MIN && u <= FZ_U_MAX) {
    pave_plant_step(in->x, u, pave_plant_d_nominal, in->x);
  }
  for (i = 0; i < NX; ++i) {
    if (!(fabs(in->x[i]) <= 1e12)) {  /* the plant is restarted, not the controller */
      fz_equilibrium(FZ_U_MIN, in->x);
      break;
    }
  }
  if (!(fabs(in->r) <= 1e12)) in->r = 4.0;  /* a hostile held reference lasts until here */
  return u;
}

/* Replay mode: the commands of the header from stdin; 2 on a malformed line. */
static int fz_read(int n, double *v) {
  int i;
  for (i = 0; i < n; ++i) {
    if (scanf("%lf", &v[i]) != 1) return 0;
  }
  return 1;
}

static int fz_replay(void) {
  fz_state s;
  double x[NX], v[2], u;
  char cmd[2];
  int has_x;
  FZ_INIT(&s, (const double *)0, NAN, FZ_U_MIN);
  while (scanf("%1s", cmd) == 1) {
    if (cmd[0] == 'i') {
      if (!fz_read(2, v) || scanf("%d", &has_x) != 1 || !fz_read(has_x ? NX : 0, x)) return 2;
      FZ_INIT(&s, has_x ? x : (const double *)0, v[1], v[0]);
    } else if (cmd[0] == 's') {
      if (scanf("%d", &has_x) != 1 || !fz_read(has_x ? NX : 0, x) || !fz_read(2, v)) return 2;
      u = FZ_STEP(&s, has_x ? x : (const double *)0, v[0], v[1]);
      printf("%.17g %d\n", u, FZ_STATUS(&s));
    } else {
      return 2;
    }
  }
  return 0;
}

static int fz_bad(double u) { return !(isfinite(u) && u >= FZ_U_MIN && u <= FZ_U_MAX); }

int main(int argc, char **argv) {
  long steps, k, ka = 0, kb = 0, bad = 0, mismatches = 0, faults, reinits;
  unsigned long long seed, checksum = 0;
  fz_instance a, b;
  fz_rng order;
  double *ua;
  int i;
  if (argc == 2 && strcmp(argv[1], "replay") == 0) return fz_replay();
  if (argc != 3 + 2 * NX) {
    fprintf(stderr, "usage: %s STEPS SEED XLO_1..XLO_%d XHI_1..XHI_%d | %s replay\n", argv[0], NX,
            NX, argv[0]);
    return 2;
  }
  steps = strtol(argv[1], 0, 10);
  seed = strtoull(argv[2], 0, 10);
  for (i = 0; i < NX; ++i) {
    x_lo[i] = strtod(argv[3 + i], 0);
    x_hi[i] = strtod(argv[3 + NX + i], 0);
  }
  if (steps < 1) return 2;
  ua = (double *)malloc((size_t)steps * sizeof *ua);
  if (ua == 0) return 2;
  fz_start(&a, seed * 2ULL + 1ULL);
  fz_start(&b, seed * 2ULL + 2ULL);
  order.s = seed ^ 0xA5A5A5A5A5A5A5A5ULL;
  /* 1. A and B interleaved in a random order */
  while (ka < steps || kb < steps) {
    int pick_a = kb >= steps || (ka < steps && (fz_next(&order) & 1ULL));
    double u;
    if (pick_a) {
      u = fz_sample(&a);
      ua[ka++] = u;
    } else {
      u = fz_sample(&b);
      ++kb;
    }
    if (fz_bad(u)) {
      if (bad < 5) fprintf(stderr, "bad u = %.17g (instance %c)\n", u, pick_a ? 'A' : 'B');
      ++bad;
    }
  }
  faults = a.faults + b.faults;
  reinits = a.reinits + b.reinits;
  /* 2. A's stream alone, on a fresh instance: the same voltages bit for bit */
  fz_start(&b, seed * 2ULL + 1ULL);
  for (k = 0; k < steps; ++k) {
    double u = fz_sample(&b);
    unsigned long long bits;
    if (fz_bad(u)) ++bad;
    if (memcmp(&u, &ua[k], sizeof u) != 0) {
      if (mismatches < 5) fprintf(stderr, "step %ld: replay %.17g, interleaved %.17g\n", k, u, ua[k]);
      ++mismatches;
    }
    memcpy(&bits, &u, sizeof bits);
    checksum = checksum * 1099511628211ULL ^ bits;
  }
  printf("fuzz %s steps=%ld bad_u=%ld mismatches=%ld faults=%ld reinits=%ld checksum=%016llx\n",
         FZ_KIND, 3 * steps, bad, mismatches, faults + b.faults, reinits + b.reinits, checksum);
  free(ua);
  return bad == 0 && mismatches == 0 ? 0 : 1;
}
