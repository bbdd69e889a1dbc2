// Traits for the test fixtures (written by make_fixtures.py in the format of GENERATED_HEADERS.md).
#pragma once

#include "smartbeam_fixture_linear.h"
#include "smartbeam_fixture_lqg.h"
#include "smartbeam_fixture_plant.h"
#include "smartbeam_fixture_sign.h"

#include "smartbeam/smartbeam.hpp"

namespace fixture {
SMARTBEAM_CONTROLLER_DATA(Linear, SB_FIXTURE_LINEAR, sb_fixture_linear);
SMARTBEAM_CONTROLLER_DATA(Sign, SB_FIXTURE_SIGN, sb_fixture_sign);
SMARTBEAM_CONTROLLER_DATA(Lqg, SB_FIXTURE_LQG, sb_fixture_lqg);
SMARTBEAM_PLANT_DATA(Plant, SB_FIXTURE_PLANT, sb_fixture_plant);
}  // namespace fixture
