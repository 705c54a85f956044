// exodyn native backend: one controller set: high, observer, middle, low (arc/controller_set.py).

#pragma once

#include "high_level.hpp"
#include "low_level.hpp"
#include "middle_level.hpp"
#include "observer.hpp"

namespace exodyn {

// The controller set's own signals (arc/controller_set.py ControllerSet.signals, in its order;
// sim/model/signals.py CONTROLLER_SIGNALS): the one list the Simulator logs and the
// ControllerSet binding returns.
enum CtrlSig {
  C_x_m, C_dx_m, C_z1a, C_z2, C_z3, C_z4, C_tau_actd, C_F_Ld, C_u_cmd, C_theta_F, C_theta_q,
  C_theta_u, C_COUNT
};
static const char *kCtrlSigNames[C_COUNT] = {"x_m",      "dx_m",  "z1a",   "z2",
                                             "z3",       "z4",    "tau_actd", "F_Ld",
                                             "u_cmd",    "theta_F", "theta_q", "theta_u"};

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

  // fn(signal, value) for each of ControllerSet.signals(), in kCtrlSigNames order
  template <typename Fn>
  void visit_signals(Fn &&fn) const {
    fn(C_x_m, x_m);
    fn(C_dx_m, dxm_hat);
    fn(C_z1a, high.z1a);
    fn(C_z2, middle.z2);
    fn(C_z3, middle.z3);
    fn(C_z4, low.z4);
    fn(C_tau_actd, tau_actd);
    fn(C_F_Ld, low.F_Ld);
    fn(C_u_cmd, low.u_cmd);
    fn(C_theta_F, high.theta);
    fn(C_theta_q, middle.theta);  // (9,) for C2/C3, (0,) for C1
    fn(C_theta_u, low.theta);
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
