// exodyn native backend: a failure inside the closed loop, reported to Python.

#pragma once

#include "types.hpp"

#include <cmath>
#include <cstdio>
#include <exception>
#include <string>

namespace exodyn {

// ---------------------------------------------------------------------------------------------
// A failure inside the closed loop. The Python side turns it into the same exception the
// reference raises (it re-runs the reference check on the reported values to get the identical
// message; `message` is the C++ fallback).
//   kind "state":       Plant.check_state failed at time t for the state `values` (10)
//   kind "kinematics":  StanceLeg.inverse_kinematics_unchecked failed for x_e = `values` (3) (inside an RK4 stage)
//   kind "measurement": check_measurement: `name` ("t", "force_xy", ..., "tau_ez") not finite
//   kind "observer":    DifferentialObserver.update: the sample `values` is not finite
//   kind "tau":         Projection.step: tau[index] = values[0] is not finite
//   kind "command":     ControllerSet.step: the valve command `values` is not finite
//   kind "parameter":   an initial estimate outside its bounds (Projection.check_estimate)
// ---------------------------------------------------------------------------------------------
struct StepFailure : std::exception {
  std::string kind;
  std::string name;
  std::string message;
  double t = 0.0;
  long index = -1;
  VecX values;

  StepFailure(std::string kind_, std::string message_) : kind(std::move(kind_)), message(std::move(message_)) {}
  const char *what() const noexcept override { return message.c_str(); }
};

inline std::string fmt(const char *format, double value) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, value);
  return buf;
}

inline std::string list_repr(const double *v, int n) {
  std::string s = "[";
  for (int i = 0; i < n; ++i) {
    if (i) s += ", ";
    s += fmt("%.17g", v[i]);
  }
  return s + "]";
}

}  // namespace exodyn
