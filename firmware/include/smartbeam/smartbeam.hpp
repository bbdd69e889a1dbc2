// Umbrella header of the hand-written firmware (no generated header needed; see builtin.hpp for those).
#pragma once

#include "smartbeam/arithmetic.hpp"
#include "smartbeam/controller.hpp"
#include "smartbeam/loop.hpp"
#include "smartbeam/noise.hpp"
#include "smartbeam/plant.hpp"
#include "smartbeam/rig.hpp"
#include "smartbeam/spec.hpp"
#include "smartbeam/types.hpp"
