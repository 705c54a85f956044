// exodyn native backend: one compiled controller set used alone (arc/controller_set.py
// ControllerSet: initialise, step, signals), for a plant of the user's own or hardware in the
// loop; arc.native_controller wraps it in the arc.Controller protocol.

#pragma once

#include "base.hpp"
#include "config.hpp"
#include "controller_config.hpp"
#include "controller_set.hpp"

#include <memory>
#include <string>

namespace exodyn {

class NativeControllerSet {
 public:
  // cfg: {"nominal_leg": leg config, "dt": t_s (s), "controller": the controller config}
  explicit NativeControllerSet(const nb::dict &cfg) {
    const std::string w = "";
    leg_ = std::make_unique<Leg>(parse_leg(get_d(cfg, "nominal_leg", w), "nominal_leg"));
    dt_ = get_f(cfg, "dt", w);
    if (!(dt_ > 0.0))
      throw std::invalid_argument("exodyn._native.ControllerSet: need dt > 0");
    parse_controller_set(get_d(cfg, "controller", w), leg_.get(), dt_, ctrl_);
  }

  // ControllerSet.initialise(Measurement(t, force_xy, tau_ez, q, dq, p1, p2)); throws StepFailure
  void initialise(double t, const Vec2 &F, double tau_ez, const Vec3 &q, const Vec3 &dq,
                  const Vec2 &p1, const Vec2 &p2) {
    ctrl_.initialise(Measurement{t, F, tau_ez, q, dq, p1, p2});
    initialised_ = true;
  }

  // ControllerSet.step(Measurement(...)) -> u = [u_knee, u_hip] (V); throws StepFailure
  Vec2 step(double t, const Vec2 &F, double tau_ez, const Vec3 &q, const Vec3 &dq,
            const Vec2 &p1, const Vec2 &p2) {
    if (!initialised_)
      throw std::invalid_argument("exodyn._native.ControllerSet.step: call initialise() first");
    return ctrl_.step(Measurement{t, F, tau_ez, q, dq, p1, p2});
  }

  // ControllerSet.signals()
  nb::dict signals() const { return controller_signals_dict(ctrl_); }

  const std::string &name() const { return ctrl_.name; }
  double dt() const { return dt_; }

 private:
  std::unique_ptr<Leg> leg_;
  double dt_ = 1e-3;
  ControllerSet ctrl_;
  bool initialised_ = false;
};

}  // namespace exodyn
