// exodyn native backend: the measurement and its check (arc/base.py).

#pragma once

#include "failure.hpp"
#include "types.hpp"

namespace exodyn {

// ---------------------------------------------------------------------------------------------
// Controllers (arc/)
// ---------------------------------------------------------------------------------------------
struct Measurement {  // arc/base.py Measurement
  double t = 0.0;
  Vec2 force_xy = Vec2::Zero();
  double tau_ez = 0.0;
  Vec3 q = Vec3::Zero(), dq = Vec3::Zero();
  Vec2 p1 = Vec2::Zero(), p2 = Vec2::Zero();
};

// arc/base.py check_measurement
inline void check_measurement(const Measurement &m) {
  auto fail = [&](const std::string &name, const double *v, int n) {
    StepFailure f("measurement", "measurement " + name + " = " + list_repr(v, n) + " at t = " +
                                     fmt("%.17g", m.t) + " s is not finite");
    f.name = name;
    f.t = m.t;
    f.values = Eigen::Map<const VecX>(v, n);
    throw f;
  };
  if (!std::isfinite(m.t)) {
    StepFailure f("measurement", "measurement t = " + fmt("%g", m.t) + " s is not finite");
    f.name = "t";
    f.t = m.t;
    throw f;
  }
  if (!m.force_xy.allFinite()) fail("force_xy", m.force_xy.data(), 2);
  if (!m.q.allFinite()) fail("q", m.q.data(), 3);
  if (!m.dq.allFinite()) fail("dq", m.dq.data(), 3);
  if (!m.p1.allFinite()) fail("p1", m.p1.data(), 2);
  if (!m.p2.allFinite()) fail("p2", m.p2.data(), 2);
  if (!std::isfinite(m.tau_ez)) fail("tau_ez", &m.tau_ez, 1);
}

}  // namespace exodyn
