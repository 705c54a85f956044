// exodyn native backend: what a compiled walking controller reads each control period (the
// exact-sensor exodyn.walking.plant.WalkingMeasurement) and the failure of a pose the legs
// cannot reach; shared by walk-pd (walk_pd.hpp) and the walking sets (walking_arc.hpp).

#pragma once

#include "walking_model.hpp"

#include <stdexcept>
#include <string>

namespace exodyn {

// WalkingMeasurement (exact sensors), SI units
struct WalkMeasurement {
  double t = 0.0;
  Vec9 q = Vec9::Zero(), v = Vec9::Zero();  // world coordinates and their rates
  Vec4 p1 = Vec4::Zero(), p2 = Vec4::Zero();
  Vec2 foot_force = Vec2::Zero();  // ground normal force per foot (left, right), N
  Vec2 force_back = Vec2::Zero();  // the back strap's force on the exoskeleton, N
  Vec2 force_foot[2] = {Vec2::Zero(), Vec2::Zero()};  // the foot straps' (left, right), N
  // the model's terms at (q, v) when the caller holds them for the same model (the plant's
  // measurement, WalkingPlant.cycle): read instead of computed again; null: computed here
  const WTerms *terms = nullptr;
};

// A pose the legs cannot reach: what() = "kinematics:<message>" (the Python wrapper re-raises
// exodyn.errors.KinematicsError)
struct KinematicsFailure : std::runtime_error {
  explicit KinematicsFailure(const std::string &m) : std::runtime_error("kinematics:" + m) {}
};

}  // namespace exodyn
