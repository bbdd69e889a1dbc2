// The discrete truth plant of smartbeam_plant.h (GENERATED_HEADERS.md, "Plant header"), two implementations:
//
//  * BlockPlant: the one the loop uses. The state is interleaved per mode, [eta_1, eta_1', eta_2, eta_2', ...],
//    and Ad is block diagonal (one 2x2 block per mode), so a step costs 4 multiply-adds of state per mode
//    instead of NX. The coefficients are stored as structure of arrays (a11[i], a12[i], ... over the modes),
//    padded with zero modes to a whole number of SIMD packets (2 doubles or 4 floats with SSE2), so that every
//    operation is a whole packet; the padding modes have zero coefficients and stay exactly zero.
//  * DensePlant: the textbook x' = Ad x + Bd w, y = C x + D w_prev with dense fixed-size matrices; the
//    benchmark's baseline and the block plant's cross-check in the tests.
//
// Inputs w = [actuator voltage u [V], tip force F [N]]. Outputs: sensor voltage [V] and tip displacement [m].
// The feedthrough D (the static correction of the truncated modes) acts on the inputs HELD OVER THE PREVIOUS
// INTERVAL: the sensor is sampled at t_k before the controller computes u_k, so the sample sees w_{k-1}:
//     y_k = C x_k + D w_{k-1},   x_{k+1} = Ad x_k + Bd w_k.
// The plant therefore keeps w_{k-1} (the held input) as part of its state: advance(u, F) stores it, reset()
// sets it (zero from rest; [0, INITIAL_FORCE_N] for the initial field, whose holding force the first sample
// still sees). Control path (output, advance, step): no heap, no exceptions, no I/O.
#pragma once

#include <cmath>

#include "smartbeam/types.hpp"

namespace smartbeam {

// A view of the plant header (scalars by value, pointers into its double arrays); read at construction only.
struct PlantSpec {
  const char* symbol;             // "sb_plant"
  const char* generator_version;  // SB_PLANT_GENERATOR_VERSION
  const char* input_hash;         // SB_PLANT_INPUT_HASH
  int n_modes;                    // SB_PLANT_N_MODES
  int nx;                         // SB_PLANT_NX = 2 * N_MODES
  double rate_hz;                 // SB_PLANT_RATE_HZ
  double ts_s;                    // SB_PLANT_TS_S
  double noise_std_n;             // SB_PLANT_NOISE_STD_N
  int noise_hold_steps;           // SB_PLANT_NOISE_HOLD_STEPS
  double initial_tip_m;           // SB_PLANT_INITIAL_TIP_M
  double initial_force_n;         // SB_PLANT_INITIAL_FORCE_N: the tip force held before the release at t = 0
  const double* Ad;               // [N_MODES*4] per mode its 2x2 block, row-major
  const double* Bd;               // [N_MODES*4] per mode 2x2: rows (eta, eta'), columns (u [V], F [N])
  const double* C;                // [2*NX] rows: sensor [V], tip [m]
  const double* D;                // [2*2] rows: sensor, tip; columns: u [V], F [N] (acts on w_{k-1})
  const double* x0_initial;       // [NX]
  const double* freq_hz;          // [N_MODES]
  const double* zeta;             // [N_MODES]
};

// Why a plant spec is refused (nullptr: accepted), checked by both plants' constructors in every build type (not
// an assert: a 1-mode spec on a 4-mode plant would otherwise be read past its arrays in a release build). A
// refused plant keeps every coefficient zero (its state and outputs stay 0) and reports the reason in
// spec_error(). `n_modes` is the plant's compiled number of modes.
#if defined(__GNUC__)
__attribute__((noinline, cold))
#endif
inline const char* plant_spec_problem(const PlantSpec& s, int n_modes) noexcept {
  if (s.n_modes != n_modes) return "n_modes is not the compiled N_MODES";
  if (s.nx != 2 * n_modes) return "nx is not 2 * n_modes";
  if (!(std::isfinite(s.rate_hz) && s.rate_hz > 0)) return "rate_hz must be finite and > 0";
  if (!(std::isfinite(s.ts_s) && s.ts_s > 0) || std::abs(s.ts_s * s.rate_hz - 1.0) > 1e-6)
    return "ts_s must be 1 / rate_hz";
  if (!s.Ad || !s.Bd || !s.C || !s.D) return "a null array";
  const int n4 = 4 * n_modes, nc = 4 * n_modes;
  for (int i = 0; i < n4; ++i)
    if (!std::isfinite(s.Ad[i]) || !std::isfinite(s.Bd[i])) return "a non-finite number";
  for (int i = 0; i < nc; ++i)
    if (!std::isfinite(s.C[i])) return "a non-finite number";
  for (int i = 0; i < 4; ++i)
    if (!std::isfinite(s.D[i])) return "a non-finite number";
  return nullptr;
}

// The two outputs of the plant at one step.
template <class Scalar>
struct PlantOutput {
  Scalar sensor_v;  // y[0]: sensor voltage
  Scalar tip_m;     // y[1]: tip displacement
};

template <class Scalar, int N_MODES>
class BlockPlant {
  static_assert(is_supported_scalar<Scalar>::value, "Scalar must be float or double");
  static_assert(N_MODES >= 1, "the plant needs at least one mode");

 public:
  using scalar_type = Scalar;
  static constexpr int n_modes = N_MODES;
  static constexpr int nx = 2 * N_MODES;
  static constexpr int packet = Eigen::internal::packet_traits<Scalar>::size;
  static constexpr int padded_modes = (N_MODES + packet - 1) / packet * packet;
  using Coefficients = ModalArray<Scalar, padded_modes>;  // aligned: padded_modes is whole packets
  using StateVector = Vector<Scalar, nx>;

  explicit BlockPlant(const PlantSpec& s) noexcept
      : problem_(plant_spec_problem(s, N_MODES)), symbol_(s.symbol), rate_hz_(s.rate_hz), ts_s_(s.ts_s) {
    Coefficients* all[] = {&a11_, &a12_, &a21_, &a22_, &b1u_, &b1f_, &b2u_, &b2f_,
                           &cs1_, &cs2_, &ct1_, &ct2_, &q1_,  &q2_};
    for (Coefficients* c : all) c->setZero();  // the padding modes: zero coefficients, zero state, forever
    dsu_ = dsf_ = dtu_ = dtf_ = Scalar(0);
    y_ = {Scalar(0), Scalar(0)};
    if (problem_ != nullptr) return;  // refused: all zero, never reads the arrays
    for (int i = 0; i < N_MODES; ++i) {
      a11_(i) = static_cast<Scalar>(s.Ad[4 * i + 0]);
      a12_(i) = static_cast<Scalar>(s.Ad[4 * i + 1]);
      a21_(i) = static_cast<Scalar>(s.Ad[4 * i + 2]);
      a22_(i) = static_cast<Scalar>(s.Ad[4 * i + 3]);
      b1u_(i) = static_cast<Scalar>(s.Bd[4 * i + 0]);
      b1f_(i) = static_cast<Scalar>(s.Bd[4 * i + 1]);
      b2u_(i) = static_cast<Scalar>(s.Bd[4 * i + 2]);
      b2f_(i) = static_cast<Scalar>(s.Bd[4 * i + 3]);
      cs1_(i) = static_cast<Scalar>(s.C[2 * i]);
      cs2_(i) = static_cast<Scalar>(s.C[2 * i + 1]);
      ct1_(i) = static_cast<Scalar>(s.C[nx + 2 * i]);
      ct2_(i) = static_cast<Scalar>(s.C[nx + 2 * i + 1]);
    }
    dsu_ = static_cast<Scalar>(s.D[0]);
    dsf_ = static_cast<Scalar>(s.D[1]);
    dtu_ = static_cast<Scalar>(s.D[2]);
    dtf_ = static_cast<Scalar>(s.D[3]);
    velocity_output_ = !(cs2_.isZero(0) && ct2_.isZero(0));
    y_ = {Scalar(0), Scalar(0)};
  }

  // y_k = C x_k + D w_{k-1} of the current state and the held input. Kept up to date by advance() and reset(),
  // so this is two loads.
  PlantOutput<Scalar> output() const noexcept { return y_; }

  // x <- Ad x + Bd [u, F], one 2x2 block per mode, all modes at once, then y = C x of the new state. Per mode
  // the operands are combined in the textbook order, a11 eta + a12 eta' + b1u u + b1f F (left to right, no
  // FMA), which is also the order of the Python reference (smartbeam.discrete.reference.ReferencePlant), so that
  // the states agree to the bit for the same inputs; only the two output sums differ in association.
  // w = [u, F] is then the held input of the next output.
  SMARTBEAM_HOT void advance(Scalar u, Scalar f) noexcept {
#if SMARTBEAM_EXACT_ORDER
    // The MCU's build and the host builds compared with it: whole-array expressions, the outputs by Eigen's sum
    // (the same association on both sides of the PIL, which builds its host side unvectorised).
    const Coefficients eta = a11_ * q1_ + a12_ * q2_ + b1u_ * u + b1f_ * f;
    q2_ = a21_ * q1_ + a22_ * q2_ + b2u_ * u + b2f_ * f;
    q1_ = eta;
    held_u_ = u;
    held_f_ = f;
    update_output();
#else
    // The desktop: one pass over the modes, a SIMD packet at a time. Each packet's state is loaded once,
    // updated, stored, and its terms of C x summed while it is in registers (the whole-array form above sends
    // the new eta through a temporary and reads the state back for the outputs: in double, 410 instead of 310
    // instructions per plant step, and the closed loop of tools/bench_firmware.py 62 instead of 55 ns). The
    // state is the same to the bit; the outputs are summed per SIMD lane over the packets, then across the
    // lanes (another association than Eigen's sum: the tests compare outputs with a tolerance).
    if (velocity_output_)
      advance_packets<true>(u, f);
    else  // both outputs are displacement outputs (the beam's case): skip the zero eta' columns of C
      advance_packets<false>(u, f);
#endif
  }

  // y_k = C x_k + D w_{k-1}, then x_{k+1} = Ad x_k + Bd [u_k, F_k]; returns y_k (the output of the state the
  // inputs act on).
  SMARTBEAM_HOT PlantOutput<Scalar> step(Scalar u, Scalar f) noexcept {
    const PlantOutput<Scalar> y = output();
    advance(u, f);
    return y;
  }

  // At rest: x = 0 and no held input.
  void reset() noexcept {
    q1_.setZero();
    q2_.setZero();
    held_u_ = held_f_ = Scalar(0);
    y_ = {Scalar(0), Scalar(0)};
  }
  // x0: NX values in the contract's interleaved order; (held_u, held_f): the input w_{-1} held before t_0 that
  // the first sample sees through D (the initial field: 0 V and the spec's initial_force_n).
  template <class T>
  void reset(const T* x0, Scalar held_u = Scalar(0), Scalar held_f = Scalar(0)) noexcept {
    q1_.setZero();
    q2_.setZero();
    if (problem_ != nullptr) held_u = held_f = Scalar(0);  // a refused plant stays at rest
    for (int i = 0; i < N_MODES && problem_ == nullptr; ++i) {
      q1_(i) = static_cast<Scalar>(x0[2 * i]);
      q2_(i) = static_cast<Scalar>(x0[2 * i + 1]);
    }
    held_u_ = held_u;
    held_f_ = held_f;
    update_output();
  }
  // The state in the contract's interleaved order.
  StateVector state() const noexcept {
    StateVector x;
    for (int i = 0; i < N_MODES; ++i) {
      x(2 * i) = q1_(i);
      x(2 * i + 1) = q2_(i);
    }
    return x;
  }

  // The held input w_{k-1} = [u, F] that the current output sees through D.
  Scalar held_u() const noexcept { return held_u_; }
  Scalar held_f() const noexcept { return held_f_; }

  const char* symbol() const noexcept { return symbol_; }
  double rate_hz() const noexcept { return rate_hz_; }
  double ts_s() const noexcept { return ts_s_; }
  bool velocity_output() const noexcept { return velocity_output_; }
  // Why the spec was refused (nullptr: accepted); see plant_spec_problem().
  const char* spec_error() const noexcept { return problem_; }

 private:
#if !SMARTBEAM_EXACT_ORDER
  using Pk = typename Eigen::internal::packet_traits<Scalar>::type;  // one SIMD packet of modes
  // The packet of modes i .. i + packet - 1 of a coefficient or state array (aligned: i is a whole packet).
  static SMARTBEAM_INLINE Pk ld(const Coefficients& c, int i) noexcept {
    return Eigen::internal::pload<Pk>(c.data() + i);
  }
  // advance() on the desktop, VELOCITY: C has eta' columns.
  template <bool VELOCITY>
  SMARTBEAM_INLINE void advance_packets(Scalar u, Scalar f) noexcept {
    namespace ei = Eigen::internal;
    const Pk pu = ei::pset1<Pk>(u), pf = ei::pset1<Pk>(f);
    Pk s = ei::pset1<Pk>(Scalar(0)), t = s;  // C x: sensor, tip (one accumulator each: more spill registers)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC unroll 16
#endif
    for (int i = 0; i < padded_modes; i += packet) {
      const Pk x1 = ld(q1_, i), x2 = ld(q2_, i);
      // ((a11 x1 + a12 x2) + b1u u) + b1f F: the order of the exact-order expression, lane by lane
      const Pk e = ei::padd(ei::padd(ei::padd(ei::pmul(ld(a11_, i), x1), ei::pmul(ld(a12_, i), x2)),
                                     ei::pmul(ld(b1u_, i), pu)),
                            ei::pmul(ld(b1f_, i), pf));
      const Pk d = ei::padd(ei::padd(ei::padd(ei::pmul(ld(a21_, i), x1), ei::pmul(ld(a22_, i), x2)),
                                     ei::pmul(ld(b2u_, i), pu)),
                            ei::pmul(ld(b2f_, i), pf));
      ei::pstore(q1_.data() + i, e);
      ei::pstore(q2_.data() + i, d);
      s = ei::padd(s, ei::pmul(ld(cs1_, i), e));
      t = ei::padd(t, ei::pmul(ld(ct1_, i), e));
      if (VELOCITY) {
        s = ei::padd(s, ei::pmul(ld(cs2_, i), d));
        t = ei::padd(t, ei::pmul(ld(ct2_, i), d));
      }
    }
    held_u_ = u;
    held_f_ = f;
    y_.sensor_v = ei::predux(s) + (dsu_ * u + dsf_ * f);
    y_.tip_m = ei::predux(t) + (dtu_ * u + dtf_ * f);
  }
#endif

  // C x, then + (D_u u + D_F F) of the held input: the order of the Python reference's output.
  SMARTBEAM_HOT void update_output() noexcept {
    if (velocity_output_) {
      y_.sensor_v = (cs1_ * q1_ + cs2_ * q2_).sum();
      y_.tip_m = (ct1_ * q1_ + ct2_ * q2_).sum();
    } else {  // both outputs are displacement outputs (the beam's case): skip the zero eta' columns of C
      y_.sensor_v = (cs1_ * q1_).sum();
      y_.tip_m = (ct1_ * q1_).sum();
    }
    y_.sensor_v += dsu_ * held_u_ + dsf_ * held_f_;
    y_.tip_m += dtu_ * held_u_ + dtf_ * held_f_;
  }

  Coefficients a11_, a12_, a21_, a22_;  // Ad blocks
  Coefficients b1u_, b1f_, b2u_, b2f_;  // Bd blocks
  Coefficients cs1_, cs2_, ct1_, ct2_;  // C rows, split by eta / eta'
  Coefficients q1_, q2_;                // state: eta_i, eta_i'
  Scalar dsu_, dsf_, dtu_, dtf_;        // D: sensor / tip per u and per F
  Scalar held_u_ = Scalar(0), held_f_ = Scalar(0);  // w_{k-1}
  bool velocity_output_ = true;         // C has a non-zero eta' column (else those products are skipped)
  PlantOutput<Scalar> y_;               // C x of the current state
  const char* problem_;
  const char* symbol_;
  double rate_hz_, ts_s_;
};

template <class Scalar, int N_MODES>
class DensePlant {
  static_assert(is_supported_scalar<Scalar>::value, "Scalar must be float or double");

 public:
  using scalar_type = Scalar;
  static constexpr int n_modes = N_MODES;
  static constexpr int nx = 2 * N_MODES;
  using StateVector = Vector<Scalar, nx>;

  explicit DensePlant(const PlantSpec& s) noexcept
      : problem_(plant_spec_problem(s, N_MODES)), symbol_(s.symbol), rate_hz_(s.rate_hz), ts_s_(s.ts_s) {
    Ad_.setZero();
    Bd_.setZero();
    C_.setZero();
    D_.setZero();
    x_.setZero();
    w_.setZero();
    if (problem_ != nullptr) return;  // refused: all zero, never reads the arrays
    for (int i = 0; i < N_MODES; ++i) {
      for (int r = 0; r < 2; ++r) {
        for (int c = 0; c < 2; ++c) {
          Ad_(2 * i + r, 2 * i + c) = static_cast<Scalar>(s.Ad[4 * i + 2 * r + c]);
          Bd_(2 * i + r, c) = static_cast<Scalar>(s.Bd[4 * i + 2 * r + c]);
        }
      }
    }
    for (int r = 0; r < 2; ++r)
      for (int j = 0; j < nx; ++j) C_(r, j) = static_cast<Scalar>(s.C[r * nx + j]);
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 2; ++c) D_(r, c) = static_cast<Scalar>(s.D[2 * r + c]);
    x_.setZero();
    w_.setZero();
  }

  PlantOutput<Scalar> output() const noexcept {
    const Vector<Scalar, 2> y = C_.lazyProduct(x_) + D_.lazyProduct(w_);
    return {y(0), y(1)};
  }
  SMARTBEAM_HOT void advance(Scalar u, Scalar f) noexcept {
    Vector<Scalar, 2> w;
    w << u, f;
    StateVector next;
    small_matvec(Ad_, x_, next);  // the plain dense product, as a dense baseline would do it
    x_.noalias() = next + Bd_.col(0) * w(0) + Bd_.col(1) * w(1);
    w_ = w;
  }
  SMARTBEAM_HOT PlantOutput<Scalar> step(Scalar u, Scalar f) noexcept {
    const PlantOutput<Scalar> y = output();
    advance(u, f);
    return y;
  }
  void reset() noexcept {
    x_.setZero();
    w_.setZero();
  }
  template <class T>
  void reset(const T* x0, Scalar held_u = Scalar(0), Scalar held_f = Scalar(0)) noexcept {
    if (problem_ != nullptr) return reset();  // a refused plant stays at rest
    for (int j = 0; j < nx; ++j) x_(j) = static_cast<Scalar>(x0[j]);
    w_ << held_u, held_f;
  }
  Scalar held_u() const noexcept { return w_(0); }
  Scalar held_f() const noexcept { return w_(1); }
  StateVector state() const noexcept { return x_; }

  const char* symbol() const noexcept { return symbol_; }
  double rate_hz() const noexcept { return rate_hz_; }
  double ts_s() const noexcept { return ts_s_; }
  const char* spec_error() const noexcept { return problem_; }

 private:
  Matrix<Scalar, nx, nx> Ad_;
  Matrix<Scalar, nx, 2> Bd_;
  Matrix<Scalar, 2, nx> C_;
  Matrix<Scalar, 2, 2> D_;
  StateVector x_;
  Vector<Scalar, 2> w_;  // the held input w_{k-1}
  const char* problem_;
  const char* symbol_;
  double rate_hz_, ts_s_;
};

}  // namespace smartbeam

// SMARTBEAM_PLANT_DATA(Tag, P, p): a traits struct for the plant header with prefixes P / p (SB_PLANT, sb_plant
// for the built-in case), after that header has been included; the static_asserts tie the header to the code.
#define SMARTBEAM_PLANT_DATA(Tag, P, p)                                                                        \
  struct Tag {                                                                                                 \
    static constexpr int N_MODES = static_cast<int>(P##_N_MODES);                                              \
    static constexpr int NX = static_cast<int>(P##_NX);                                                        \
    static_assert(N_MODES >= 1, #P "_N_MODES must be >= 1");                                                   \
    static_assert(NX == 2 * N_MODES, #P "_NX must be 2 * N_MODES (two states per mode)");                      \
    static_assert(static_cast<long long>(P##_NOISE_HOLD_STEPS) >= 1, #P "_NOISE_HOLD_STEPS must be >= 1");     \
    static_assert(sizeof(p##_Ad) == sizeof(double) * N_MODES * 4, #p "_Ad must be double[N_MODES*4]");         \
    static_assert(sizeof(p##_Bd) == sizeof(double) * N_MODES * 4, #p "_Bd must be double[N_MODES*4]");         \
    static_assert(sizeof(p##_C) == sizeof(double) * 2 * NX, #p "_C must be double[2*NX]");                     \
    static_assert(sizeof(p##_D) == sizeof(double) * 4, #p "_D must be double[2*2]");                           \
    static_assert(sizeof(p##_x0_initial) == sizeof(double) * NX, #p "_x0_initial must be double[NX]");         \
    static_assert(sizeof(p##_freq_hz) == sizeof(double) * N_MODES, #p "_freq_hz must be double[N_MODES]");     \
    static_assert(sizeof(p##_zeta) == sizeof(double) * N_MODES, #p "_zeta must be double[N_MODES]");           \
    static ::smartbeam::PlantSpec spec() noexcept {                                                            \
      return ::smartbeam::PlantSpec{#p,                                                                        \
                                    P##_GENERATOR_VERSION,                                                     \
                                    P##_INPUT_HASH,                                                            \
                                    N_MODES,                                                                   \
                                    NX,                                                                        \
                                    static_cast<double>(P##_RATE_HZ),                                          \
                                    static_cast<double>(P##_TS_S),                                             \
                                    static_cast<double>(P##_NOISE_STD_N),                                      \
                                    static_cast<int>(P##_NOISE_HOLD_STEPS),                                    \
                                    static_cast<double>(P##_INITIAL_TIP_M),                                    \
                                    static_cast<double>(P##_INITIAL_FORCE_N),                                  \
                                    p##_Ad,                                                                    \
                                    p##_Bd,                                                                    \
                                    p##_C,                                                                     \
                                    p##_D,                                                                     \
                                    p##_x0_initial,                                                            \
                                    p##_freq_hz,                                                               \
                                    p##_zeta};                                                                 \
    }                                                                                                          \
  }

namespace smartbeam {
template <class Traits, class Scalar>
using BlockPlantFor = BlockPlant<Scalar, Traits::N_MODES>;
template <class Traits, class Scalar>
using DensePlantFor = DensePlant<Scalar, Traits::N_MODES>;
}  // namespace smartbeam
