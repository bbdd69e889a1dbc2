// The built-in case: traits for the generated headers in firmware/generated/ and the scenarios of the native
// executable and the bindings (GENERATED_HEADERS.md). Needs the generated headers on the include path.
//
// Adding a controller header is one SMARTBEAM_CONTROLLER_DATA line here plus one case in visit_controller().
#pragma once

#include <cctype>
#include <cstdint>
#include <cstring>

// The set header: includes every generated header and checks at compile time that all are of one generation.
#include "smartbeam_generated.h"

#include "smartbeam/controller.hpp"
#include "smartbeam/loop.hpp"
#include "smartbeam/noise.hpp"
#include "smartbeam/plant.hpp"

namespace smartbeam {
namespace builtin {

SMARTBEAM_PLANT_DATA(PlantData, SB_PLANT, sb_plant);

SMARTBEAM_CONTROLLER_DATA(LqgXInitial, SB_LQG_X_INITIAL, sb_lqg_x_initial);
SMARTBEAM_CONTROLLER_DATA(LqgXWhiteNoise, SB_LQG_X_WHITE_NOISE, sb_lqg_x_white_noise);
SMARTBEAM_CONTROLLER_DATA(LqgYInitial, SB_LQG_Y_INITIAL, sb_lqg_y_initial);
SMARTBEAM_CONTROLLER_DATA(LqgYWhiteNoise, SB_LQG_Y_WHITE_NOISE, sb_lqg_y_white_noise);
SMARTBEAM_CONTROLLER_DATA(CgvfInitial, SB_CGVF_INITIAL, sb_cgvf_initial);
SMARTBEAM_CONTROLLER_DATA(CgvfWhiteNoise, SB_CGVF_WHITE_NOISE, sb_cgvf_white_noise);
SMARTBEAM_CONTROLLER_DATA(CavfInitial, SB_CAVF_INITIAL, sb_cavf_initial);
SMARTBEAM_CONTROLLER_DATA(CavfWhiteNoise, SB_CAVF_WHITE_NOISE, sb_cavf_white_noise);

// The open loop has no header; this tag stands for it in visit_controller().
struct OpenData {
  static constexpr int NZ = 0;
  static constexpr int LAW = 0;  // 0 V is a linear law
};

// A controller type and its factory for a tag (a generated traits struct or OpenData).
template <class Tag, class Scalar>
struct ControllerOf {
  using type = ControllerFor<Tag, Scalar>;
  static type make() noexcept { return make_controller<Tag, Scalar>(); }
  static double rate_hz() noexcept { return Tag::spec().rate_hz; }
};
template <class Scalar>
struct ControllerOf<OpenData, Scalar> {
  using type = OpenController<Scalar>;
  static type make() noexcept { return type(); }
  static double rate_hz() noexcept { return PlantData::spec().rate_hz; }
};

enum class Name { lqg_x, lqg_y, cgvf, cavf, open };
enum class Scenario { initial, white_noise };

constexpr Name kNames[] = {Name::lqg_x, Name::lqg_y, Name::cgvf, Name::cavf, Name::open};
constexpr Scenario kScenarios[] = {Scenario::initial, Scenario::white_noise};

// The executable's spelling (also the JSON summary's).
inline const char* name_label(Name n) noexcept {
  switch (n) {
    case Name::lqg_x: return "LQG-x";
    case Name::lqg_y: return "LQG-y";
    case Name::cgvf: return "CGVF";
    case Name::cavf: return "CAVF";
    case Name::open: return "open";
  }
  return "?";
}
inline const char* scenario_label(Scenario s) noexcept {
  return s == Scenario::initial ? "initial" : "white-noise";
}
// The header id's spelling: lqg_x, white_noise.
inline const char* name_id(Name n) noexcept {
  switch (n) {
    case Name::lqg_x: return "lqg_x";
    case Name::lqg_y: return "lqg_y";
    case Name::cgvf: return "cgvf";
    case Name::cavf: return "cavf";
    case Name::open: return "open";
  }
  return "?";
}
inline const char* scenario_id(Scenario s) noexcept { return s == Scenario::initial ? "initial" : "white_noise"; }

namespace detail {
// Case-insensitive compare treating '-' and '_' alike, so "LQG-x", "lqg_x" and "LQG_X" all name LQG-x.
inline bool same_name(const char* a, const char* b) noexcept {
  for (;; ++a, ++b) {
    char x = static_cast<char>(std::tolower(static_cast<unsigned char>(*a)));
    char y = static_cast<char>(std::tolower(static_cast<unsigned char>(*b)));
    if (x == '-') x = '_';
    if (y == '-') y = '_';
    if (x != y) return false;
    if (x == '\0') return true;
  }
}
}  // namespace detail

inline bool parse_name(const char* s, Name* out) noexcept {
  for (Name n : kNames) {
    if (detail::same_name(s, name_label(n))) {
      *out = n;
      return true;
    }
  }
  return false;
}
inline bool parse_scenario(const char* s, Scenario* out) noexcept {
  for (Scenario c : kScenarios) {
    if (detail::same_name(s, scenario_label(c))) {
      *out = c;
      return true;
    }
  }
  return false;
}

// Calls fn(Tag{}) with the traits tag of the header for (name, scenario); OpenData for the open loop.
template <class Fn>
decltype(auto) visit_controller(Name n, Scenario s, Fn&& fn) {
  const bool ini = s == Scenario::initial;
  switch (n) {
    case Name::lqg_x: return ini ? fn(LqgXInitial{}) : fn(LqgXWhiteNoise{});
    case Name::lqg_y: return ini ? fn(LqgYInitial{}) : fn(LqgYWhiteNoise{});
    case Name::cgvf: return ini ? fn(CgvfInitial{}) : fn(CgvfWhiteNoise{});
    case Name::cavf: return ini ? fn(CavfInitial{}) : fn(CavfWhiteNoise{});
    case Name::open: break;
  }
  return fn(OpenData{});
}

using PlantF64 = BlockPlantFor<PlantData, double>;
using PlantF32 = BlockPlantFor<PlantData, float>;

// A scenario of the executable and the bindings. initial: from sb_plant_x0_initial, no force. white-noise: from
// rest, F_k = NOISE_STD_N * g_{floor(k / HOLD)} for the seed. forces (if not null) replaces the disturbance of
// either scenario: F_k = forces[k] for k < n_forces, 0 after. effects: the rig's (rig.hpp; ranges of 0 default
// to the controller's Y_MAX / U_MAX), validated by the caller with scenario_effects().
template <class Scalar>
struct ScenarioConfig {
  Scenario scenario = Scenario::initial;
  std::uint64_t seed = 1;
  const Scalar* forces = nullptr;
  StepIndex n_forces = 0;
  LoopEffects effects;
};

// The effects with the controller's defaults filled in; check .error() before running.
template <class Ctrl>
LoopEffects scenario_effects(const Ctrl& ctrl, const LoopEffects& e) noexcept {
  return e.with_defaults(static_cast<double>(ctrl.u_max_v()), static_cast<double>(ctrl.y_max_v()));
}

// Sets up the plant (initial state) and the disturbance of the scenario, resets the controller, and calls
// body(loop) with a ClosedLoop over them; the body runs the loop as it likes (run_into, run, in blocks).
// initial: the released beam, x0 and the held input w_{-1} = [0, INITIAL_FORCE_N] (the first sample still sees
// the holding force through D); white noise: from rest, w_{-1} = 0.
template <class Scalar, class Ctrl, class Body>
void with_scenario_loop(Ctrl& ctrl, const ScenarioConfig<Scalar>& cfg, Body&& body) noexcept {
  const PlantSpec ps = PlantData::spec();
  BlockPlantFor<PlantData, Scalar> plant(ps);
  if (cfg.scenario == Scenario::initial) {
    plant.reset(sb_plant_x0_initial, Scalar(0), static_cast<Scalar>(ps.initial_force_n));
  } else {
    plant.reset();
  }
  const LoopEffects fx = scenario_effects(ctrl, cfg.effects);
  ctrl.reset();
  if (cfg.forces != nullptr) {
    ArrayForce<Scalar> d(cfg.forces, cfg.n_forces);
    auto loop = make_loop(plant, ctrl, d, ps.ts_s, fx);
    body(loop);
  } else if (cfg.scenario == Scenario::white_noise) {
    WhiteNoiseForce<Scalar> d(cfg.seed, ps.noise_std_n, ps.noise_hold_steps);
    auto loop = make_loop(plant, ctrl, d, ps.ts_s, fx);
    body(loop);
  } else {
    NoForce<Scalar> d;
    auto loop = make_loop(plant, ctrl, d, ps.ts_s, fx);
    body(loop);
  }
}

}  // namespace builtin
}  // namespace smartbeam
