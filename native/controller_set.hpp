// exodyn native backend: one controller set: high, observer, middle, low (arc/controller_set.py).

#pragma once

#include "high_level.hpp"
#include "low_level.hpp"
#include "middle_level.hpp"
#include "observer.hpp"

namespace exodyn {

// arc/controller_set.py ControllerSet
struct ControllerSet {
  std::string name;
  Leg *leg = nullptr;
  HighLevel high;
  Observer observer;
  Middle middle;
  Low low;
  Vec2 x_m = Vec2::Zero(), xm_hat = Vec2::Zero(), dxm_hat = Vec2::Zero(), ddxm_hat = Vec2::Zero();
  Vec2 tau_actd = Vec2::Zero();

  void initialise(const Measurement &m) {
    check_measurement(m);
    const Vec3 x_e = leg->back_pose(m.q);
    x_m = high.initialise(m.force_xy, x_e.head<2>());
    observer.reset(x_m);
    xm_hat = x_m;
    dxm_hat.setZero();
    ddxm_hat.setZero();
    middle.initialise(m.q, m.dq);
    const Vec2 tau0 = middle.step(m.q, m.dq, xm_hat, dxm_hat, ddxm_hat, false);
    low.initialise(tau0, m.q);
    tau_actd = tau0;
  }

  Vec2 step(const Measurement &m) {
    check_measurement(m);
    x_m = high.step(m.force_xy);
    observer.update(x_m, xm_hat, dxm_hat, ddxm_hat);
    tau_actd = middle.step(m.q, m.dq, xm_hat, dxm_hat, ddxm_hat, true);
    const Vec2 u = low.step(tau_actd, m.q, m.dq, m.p1, m.p2);
    if (!u.allFinite()) {
      StepFailure f("command", "controller " + name + " produced a non-finite valve command " +
                                   list_repr(u.data(), 2) + " at t = " + fmt("%.17g", m.t) + " s");
      f.t = m.t;
      f.values = u;
      throw f;
    }
    return u;
  }
};

}  // namespace exodyn
