// The processor-in-the-loop application: every controller of the built-in case runs its closed loop against
// the compiled truth plant on the target, as Embedded Coder's PIL does on hardware, and the records go to the
// host for comparison with the host build of this same file (tools/mcu-pil.sh).
//
// Per controller <id> (firmware/generated/smartbeam_<id>.h), in the order of kControllers:
//  1. the closed loop of GENERATED_HEADERS.md for PIL_N_STEPS steps (initial field: the plant from x0, no
//     force; white noise: the contract's held force, read from the table pil_forces.h that the generator's
//     Python noise wrote: the noise's double log/cos are not on the control path, and newlib and glibc round
//     them differently in the last bit), every sample printed: "R <id> <k> <tip> <sensor> <u> <fault>", the
//     numbers as the hex of their IEEE bits;
//  2. the controller alone, from reset, on the loop's recorded sensor samples (the PIL replay): its outputs
//     must be the loop's to the bit, and each step is timed with SysTick, the stack under it painted;
//  3. "S <id> <ctrl ticks sum> <max> <min> <loop ticks sum> <max> <stack bytes> <replay mismatches> <steps>";
//  4. the generated C step of the same header (pil_cstep.c) from reset on the same samples, timed and its stack
//     painted the same way: "Q <id> <ticks sum> <max> <min> <stack bytes> <hash> <mismatches vs C++> <steps>",
//     the hash (FNV-1a over the bits of every output and fault code) compared with the host's.
// First "C <ticks> <instructions>": SysTick against a loop of known length (the calibration), and
// "O <ticks sum> <calls>": the cost of timing an empty call (subtracted by the analysis).
// With "profile [N]" on the command line only N (PIL_PROFILE_STEPS) steps per controller run and nothing is
// printed but the "P" lines (the instruction trace of tools/mcu_pil.py counts them exactly).
//
// Scalar is PIL_SCALAR (float: the product; double: soft-float contrast). No heap, no exceptions, no stdio on
// the target: the output is formatted by hand into a static buffer.
#include <stdint.h>
#include <string.h>

#include "bsp.h"
#include "pil_cstep.h"
#include "pil_forces.h"
#include "smartbeam/builtin.hpp"

#ifndef PIL_SCALAR
#define PIL_SCALAR float
#endif

namespace sb = smartbeam;
namespace bi = smartbeam::builtin;
using Scalar = PIL_SCALAR;

#if !defined(__arm__)
extern "C" void bsp_host_set_cmdline(int argc, char** argv);  // bsp_host.c
#endif

namespace {

constexpr int kSteps = PIL_N_STEPS;
static_assert(PIL_N_FORCES >= kSteps, "the force table is shorter than the run");

// The force table in this build's Scalar (pil_forces.h has both roundings of the same double forces).
template <class S>
const S* force_table();
template <>
[[maybe_unused]] const float* force_table<float>() { return pil_forces_f; }
template <>
[[maybe_unused]] const double* force_table<double>() { return pil_forces_d; }

// ------------------------------------------------------------------------------------------------ output
char out_buf[4096];
size_t out_len = 0;

void flush() {
  if (out_len) bsp_write(out_buf, out_len);
  out_len = 0;
}
void put(const char* s) {
  while (*s) {
    if (out_len == sizeof out_buf) flush();
    out_buf[out_len++] = *s++;
  }
}
void put_u64(uint64_t v) {
  char t[24];
  int n = 0;
  do {
    t[n++] = static_cast<char>('0' + v % 10u);
    v /= 10u;
  } while (v);
  char r[24];
  for (int i = 0; i < n; ++i) r[i] = t[n - 1 - i];
  r[n] = '\0';
  put(r);
}
void put_hex(uint64_t bits, int digits) {
  char t[17];
  for (int i = 0; i < digits; ++i) t[i] = "0123456789abcdef"[(bits >> (4 * (digits - 1 - i))) & 0xFu];
  t[digits] = '\0';
  put(t);
}
[[maybe_unused]] void put_scalar(float x) {
  uint32_t b;
  memcpy(&b, &x, sizeof b);
  put_hex(b, 8);
}
[[maybe_unused]] void put_scalar(double x) {
  uint64_t b;
  memcpy(&b, &x, sizeof b);
  put_hex(b, 16);
}
bool same_bits(Scalar a, Scalar b) { return memcmp(&a, &b, sizeof a) == 0; }

// ------------------------------------------------------------------------------------------------ timing
inline uint32_t ticks_between(uint32_t t0, uint32_t t1) { return (t0 - t1) & 0x00FFFFFFu; }  // a down-counter

// The calibration loop: exactly 2 n + 1 instructions on Thumb-2 (mov; then subs/bne n times).
__attribute__((noinline)) void known_loop(uint32_t n) {
#if defined(__arm__)
  __asm__ volatile(
      "   mov r0, %0\n"
      "1: subs r0, r0, #1\n"
      "   bne 1b\n" ::"r"(n)
      : "r0", "cc");
#else
  (void)n;
#endif
}

__attribute__((noinline)) Scalar pil_nop(Scalar y) {
  __asm__ volatile("" ::: "memory");
  return y;
}

// ------------------------------------------------------------------------------------------------ stack
constexpr uint32_t kPaint = 0xC5AC5AC5u;
constexpr int kPaintWords = 1024;  // 4 KB below the caller's stack pointer

#if defined(__arm__)
__attribute__((always_inline)) inline uint32_t* stack_pointer() {
  uint32_t* sp;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  return sp;
}
#endif

// ------------------------------------------------------------------------------------------------ the runs
// One noinline step per controller header (distinct symbols, so that nm, the call graph and the instruction
// trace see each one): the controller's step and the closed loop's step, everything else inlined into them.
template <class Tag>
__attribute__((noinline, used)) Scalar pil_ctrl_step(sb::ControllerFor<Tag, Scalar>& c, Scalar y) {
  return c.step(y);
}
template <class Tag, class Loop>
__attribute__((noinline, used)) sb::LoopSample<Scalar> pil_loop_step(Loop& loop) {
  return loop.step();
}

// The C step of each header (pil_cstep.c).
template <class Tag>
struct CStep;
#define PIL_CSTEP(Tag, id)                                              \
  template <>                                                           \
  struct CStep<bi::Tag> {                                               \
    static Scalar step(Scalar y) { return pil_c_step_##id(y); }         \
    static void reset() { pil_c_reset_##id(); }                         \
    static int fault() { return pil_c_fault_##id(); }                   \
  };
PIL_CSTEP(LqgXInitial, lqg_x_initial)
PIL_CSTEP(LqgXWhiteNoise, lqg_x_white_noise)
PIL_CSTEP(LqgYInitial, lqg_y_initial)
PIL_CSTEP(LqgYWhiteNoise, lqg_y_white_noise)
PIL_CSTEP(CgvfInitial, cgvf_initial)
PIL_CSTEP(CgvfWhiteNoise, cgvf_white_noise)
PIL_CSTEP(CavfInitial, cavf_initial)
PIL_CSTEP(CavfWhiteNoise, cavf_white_noise)
static_assert(sizeof(pil_real) == sizeof(Scalar), "pil_cstep.c is built for another Scalar (SB_STEP_FLOAT)");

uint64_t fnv1a(uint64_t h, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) {
    h ^= (v >> (8 * i)) & 0xFFu;
    h *= 1099511628211ull;
  }
  return h;
}
uint64_t scalar_bits(Scalar x) {
  uint64_t b = 0;
  memcpy(&b, &x, sizeof x);
  return b;
}

#if defined(__arm__)
void paint_stack(uint32_t* sp) {
  for (int i = 1; i <= kPaintWords; ++i) *(volatile uint32_t*)(sp - i) = kPaint;
}
uint32_t painted_depth(uint32_t* sp) {
  for (int i = kPaintWords; i >= 1; --i)
    if (*(volatile uint32_t*)(sp - i) != kPaint) return static_cast<uint32_t>(4 * i);
  return 0;
}
#endif

Scalar rec_sensor[kSteps];
Scalar rec_u[kSteps];

template <class Tag>
void run_controller(const char* id, bool initial, bool profile, int n) {
  const sb::PlantSpec ps = bi::PlantData::spec();
  sb::BlockPlantFor<bi::PlantData, Scalar> plant(ps);
  auto ctrl = sb::make_controller<Tag, Scalar>();
  if (initial) {
    plant.reset(sb_plant_x0_initial, Scalar(0), static_cast<Scalar>(ps.initial_force_n));  // w_{-1} = [0, F0]
  } else {
    plant.reset();
  }
  const Scalar* forces = initial ? nullptr : force_table<Scalar>();
  sb::ArrayForce<Scalar> dist(forces, initial ? 0 : n);
  auto loop = sb::make_loop(plant, ctrl, dist, ps.ts_s);

  uint64_t loop_sum = 0;
  uint32_t loop_max = 0;
  for (int k = 0; k < n; ++k) {
    const uint32_t t0 = bsp_ticks();
    const sb::LoopSample<Scalar> s = pil_loop_step<Tag>(loop);
    const uint32_t t1 = bsp_ticks();
    const uint32_t d = ticks_between(t0, t1);
    loop_sum += d;
    if (d > loop_max) loop_max = d;
    rec_sensor[k] = s.sensor_v;
    rec_u[k] = s.u_v;
    if (!profile) {
      put("R ");
      put(id);
      put(" ");
      put_u64(static_cast<uint64_t>(s.k));
      put(" ");
      put_scalar(s.tip_m);
      put(" ");
      put_scalar(s.sensor_v);
      put(" ");
      put_scalar(s.u_v);
      put(" ");
      put_u64(s.fault);
      put("\n");
    }
  }

  // The controller alone on the recorded samples: the same outputs, timed, with its stack measured.
  ctrl.reset();
#if defined(__arm__)
  uint32_t* const sp = stack_pointer();
  for (int i = 1; i <= kPaintWords; ++i) *(volatile uint32_t*)(sp - i) = kPaint;
#endif
  uint64_t sum = 0;
  uint32_t mx = 0, mn = 0xFFFFFFFFu;
  int mismatches = 0;
  for (int k = 0; k < n; ++k) {
    const uint32_t t0 = bsp_ticks();
    const Scalar u = pil_ctrl_step<Tag>(ctrl, rec_sensor[k]);
    const uint32_t t1 = bsp_ticks();
    const uint32_t d = ticks_between(t0, t1);
    sum += d;
    if (d > mx) mx = d;
    if (d < mn) mn = d;
    mismatches += !same_bits(u, rec_u[k]);
  }
  uint32_t stack_bytes = 0;
#if defined(__arm__)
  for (int i = kPaintWords; i >= 1; --i) {
    if (*(volatile uint32_t*)(sp - i) != kPaint) {
      stack_bytes = static_cast<uint32_t>(4 * i);
      break;
    }
  }
#endif
  put(profile ? "P " : "S ");
  put(id);
  for (uint64_t v : {sum, uint64_t(mx), uint64_t(mn), loop_sum, uint64_t(loop_max), uint64_t(stack_bytes),
                     uint64_t(mismatches), uint64_t(n)}) {
    put(" ");
    put_u64(v);
  }
  put("\n");

  // The C step on the same samples, from reset (in soft double the first quarter only: its literal form takes
  // 13,000 instructions a step; the traced profile run takes every step).
  const int n_c = (sizeof(Scalar) == 8 && !profile) ? (n + 3) / 4 : n;
  CStep<Tag>::reset();
#if defined(__arm__)
  paint_stack(sp);
#endif
  uint64_t csum = 0, hash = 1469598103934665603ull;
  uint32_t cmx = 0, cmn = 0xFFFFFFFFu;
  int cmismatch = 0;
  for (int k = 0; k < n_c; ++k) {
    const uint32_t t0 = bsp_ticks();
    const Scalar u = CStep<Tag>::step(rec_sensor[k]);
    const uint32_t t1 = bsp_ticks();
    const uint32_t d = ticks_between(t0, t1);
    csum += d;
    if (d > cmx) cmx = d;
    if (d < cmn) cmn = d;
    cmismatch += !same_bits(u, rec_u[k]);
    hash = fnv1a(fnv1a(hash, scalar_bits(u), static_cast<int>(sizeof(Scalar))),
                 static_cast<uint64_t>(CStep<Tag>::fault()), 1);
  }
  uint32_t cstack = 0;
#if defined(__arm__)
  cstack = painted_depth(sp);
#endif
  put(profile ? "PQ " : "Q ");
  put(id);
  for (uint64_t v : {csum, uint64_t(cmx), uint64_t(cmn), uint64_t(cstack), hash, uint64_t(cmismatch), uint64_t(n_c)}) {
    put(" ");
    put_u64(v);
  }
  put("\n");
}

bool has_word(const char* line, const char* word) {
  const size_t w = strlen(word);
  for (const char* p = line; *p; ++p) {
    if ((p == line || p[-1] == ' ') && strncmp(p, word, w) == 0 && (p[w] == '\0' || p[w] == ' ')) return true;
  }
  return false;
}

}  // namespace

#if defined(__arm__)
int main() {
#else
int main(int argc, char** argv) {
  bsp_host_set_cmdline(argc, argv);
#endif
  char cmd[256] = {0};
  const bool profile = bsp_cmdline(cmd, sizeof cmd) == 0 && has_word(cmd, "profile");
  int n = kSteps;
  if (profile) {  // "profile [N]": N steps per controller (default PIL_PROFILE_STEPS), at most kSteps
    n = PIL_PROFILE_STEPS;
    const char* p = strstr(cmd, "profile") + 7;
    while (*p == ' ') ++p;
    if (*p >= '0' && *p <= '9') {
      n = 0;
      while (*p >= '0' && *p <= '9' && n <= kSteps) n = 10 * n + (*p++ - '0');
    }
    if (n < 1 || n > kSteps) n = kSteps;
  }

  put(sizeof(Scalar) == 4 ? "# smartbeam PIL float\n" : "# smartbeam PIL double\n");
  // Calibration: SysTick ticks for a loop of 2 * 100000 + 1 instructions, and the cost of timing a call (not in
  // the traced profile run, which uses the full run's calibration: 200,000 instructions less to trace).
  if (!profile) {
    const uint32_t t0 = bsp_ticks();
    known_loop(100000u);
    const uint32_t t1 = bsp_ticks();
    put("C ");
    put_u64(ticks_between(t0, t1));
    put(" 200001\n");
    uint64_t s = 0;
    volatile Scalar y = Scalar(1);
    for (int i = 0; i < 1000; ++i) {
      const uint32_t a = bsp_ticks();
      y = pil_nop(y);
      const uint32_t b = bsp_ticks();
      s += ticks_between(a, b);
    }
    put("O ");
    put_u64(s);
    put(" 1000\n");
  }
  run_controller<bi::LqgXInitial>("lqg_x_initial", true, profile, n);
  run_controller<bi::LqgXWhiteNoise>("lqg_x_white_noise", false, profile, n);
  run_controller<bi::LqgYInitial>("lqg_y_initial", true, profile, n);
  run_controller<bi::LqgYWhiteNoise>("lqg_y_white_noise", false, profile, n);
  run_controller<bi::CgvfInitial>("cgvf_initial", true, profile, n);
  run_controller<bi::CgvfWhiteNoise>("cgvf_white_noise", false, profile, n);
  run_controller<bi::CavfInitial>("cavf_initial", true, profile, n);
  run_controller<bi::CavfWhiteNoise>("cavf_white_noise", false, profile, n);
  put("E\n");
  flush();
  return 0;
}
