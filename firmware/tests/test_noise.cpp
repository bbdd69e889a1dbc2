// RNG known values. The expected numbers were computed by an independent Python implementation of the
// contract's white noise (python3 firmware/tests/make_fixtures.py --rng: Python ints masked to 64 bits,
// math.log / math.cos / math.sqrt). The splitmix64 words for seeds 0 and 1234567 are also the published
// splitmix64 outputs (Vigna's reference; Java's SplittableRandom), which the counter form reproduces because
// state_i = seed + (i + 1) * golden is exactly what the sequential generator holds.
#include <cmath>
#include <cstdint>

#include "check.hpp"
#include "smartbeam/noise.hpp"

using namespace smartbeam;

int main() {
  using noise::splitmix64;
  using noise::standard_normal;
  using noise::uniform;
  static_assert(splitmix64(0, 0) == 0xE220A8397B1DCDAFULL, "splitmix64 is constexpr and known");
  CHECK(splitmix64(0, 1) == 0x6E789E6AA1B965F4ULL);
  CHECK(splitmix64(0, 2) == 0x06C45D188009454FULL);
  CHECK(splitmix64(1234567, 0) == 6457827717110365317ULL);
  CHECK(splitmix64(1234567, 1) == 3203168211198807973ULL);
  CHECK(splitmix64(1234567, 2) == 0x883EBCE5A3F27C77ULL);
  CHECK(splitmix64(1, 0) == 0x910A2DEC89025CC1ULL);
  CHECK(splitmix64(1, 1) == 0xBEEB8DA1658EEC67ULL);
  CHECK(splitmix64(1, 2) == 0xF893A2EEFB32555EULL);
  CHECK(splitmix64(0xFFFFFFFFFFFFFFFFULL, 0) == 0xE4D971771B652C20ULL);  // the seed wraps mod 2^64

  // The uniforms are exact (integer shift, one rounded addition, a power-of-two scale).
  CHECK(uniform(0, 0) == 0.88331080821364272);
  CHECK(uniform(0, 2) == 0.026433771592597799);
  CHECK(uniform(1, 0) == 0.56656157517228101);
  CHECK(uniform(1, 1) == 0.74578175726270124);
  CHECK(uniform(1, 2) == 0.97100275358679622);

  // The normals go through libm's log/cos/sqrt: equal to the last bit on glibc; allow 4 ulps elsewhere.
  struct Ref {
    std::uint64_t seed, j;
    double g;
  } refs[] = {
      {0, 0, -0.45275774021745807},   {0, 1, 2.6506058120796698},     {0, 1000, -0.24833855349812606},
      {1, 0, -0.028249746095854695},  {1, 1, -0.22791952286763517},   {1, 2, 0.10309095168573973},
      {1, 1000, 0.47400573176992183}, {1234567, 0, 0.66874184747591137}, {1234567, 2, -0.42845664947665085},
  };
  for (const Ref& r : refs) CHECK_NEAR(standard_normal(r.seed, r.j), r.g, 4 * std::abs(r.g) * 2.220446049250313e-16);

  // The held force: F_k = std * g_{floor(k / HOLD)}, rounded once to Scalar.
  WhiteNoiseForce<double> f(1, 0.02, 10);
  for (int k = 0; k < 35; ++k) CHECK(f(k) == 0.02 * standard_normal(1, static_cast<std::uint64_t>(k / 10)));
  CHECK(f(5) == 0.02 * standard_normal(1, 0));  // going back is fine (counter-based)
  WhiteNoiseForce<float> ff(1, 0.02, 1);
  for (int k = 0; k < 5; ++k) CHECK(ff(k) == static_cast<float>(0.02 * standard_normal(1, static_cast<std::uint64_t>(k))));

  // Sanity of the distribution over many draws: mean ~ 0, variance ~ 1 (a loose, statistical check).
  double m = 0, v = 0;
  const int n = 200000;
  for (int j = 0; j < n; ++j) {
    const double g = standard_normal(42, static_cast<std::uint64_t>(j));
    m += g;
    v += g * g;
  }
  m /= n;
  v = v / n - m * m;
  CHECK(std::abs(m) < 0.01);
  CHECK(std::abs(v - 1.0) < 0.015);
  return smartbeam_test::report("test_noise");
}
