// A minimal test harness (no dependency, quick to build): CHECK / CHECK_NEAR record failures and go on;
// main() returns smartbeam_test::report(), non-zero when anything failed.
#pragma once

#include <cmath>
#include <cstdio>

namespace smartbeam_test {

inline int& failures() {
  static int n = 0;
  return n;
}
inline int& checks() {
  static int n = 0;
  return n;
}

inline bool check(bool ok, const char* what, const char* file, int line) {
  ++checks();
  if (!ok) {
    ++failures();
    std::fprintf(stderr, "%s:%d: CHECK failed: %s\n", file, line, what);
  }
  return ok;
}

inline bool check_near(double a, double b, double tol, const char* what, const char* file, int line) {
  ++checks();
  const bool ok = std::fabs(a - b) <= tol;  // false for NaN, on purpose
  if (!ok) {
    ++failures();
    std::fprintf(stderr, "%s:%d: CHECK_NEAR failed: %s: %.17g vs %.17g (diff %.3g > tol %.3g)\n", file, line, what,
                 a, b, std::fabs(a - b), tol);
  }
  return ok;
}

inline int report(const char* name) {
  std::printf("%s: %d checks, %d failures\n", name, checks(), failures());
  return failures() == 0 ? 0 : 1;
}

}  // namespace smartbeam_test

#define CHECK(cond) ::smartbeam_test::check(static_cast<bool>(cond), #cond, __FILE__, __LINE__)
#define CHECK_NEAR(a, b, tol) \
  ::smartbeam_test::check_near(static_cast<double>(a), static_cast<double>(b), static_cast<double>(tol), \
                               #a " ~ " #b, __FILE__, __LINE__)
