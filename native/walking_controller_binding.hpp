// exodyn._native.WalkPD's binding class (walk_pd.hpp): a PyWalkingController (walking_log.hpp)
// whose log holds, after the plant's signals, walk-pd's; included by walking_bindings.cpp.

#pragma once

#include "walk_pd.hpp"
#include "walking_config.hpp"
#include "walking_log.hpp"
#include "walking_plant.hpp"

#include <memory>
#include <vector>

namespace exodyn {
namespace {

// walk-pd's logged signals (arc/walk_pd.py WalkPD.signals), after the plant's (walking_log.hpp)
constexpr LogField kControllerLog[] = {
    {"tau_g", 4}, {"mode_estimate", 1}, {"tau_d", 4}, {"F_Ld", 4}, {"u_cmd", 4}};
static_assert(log_width(kControllerLog, 5) == 17, "walk-pd's log layout");

// exodyn._native.WalkPD: walk-pd in C++ (walk_pd.hpp) with the run's log; built from
// arc.walk_pd.WalkPD.native_config's dict.
class PyWalkPD : public PyWalkingController {
 public:
  explicit PyWalkPD(const nb::dict &c) : pd_(build(c)) {}

  WalkPDN &pd() { return *pd_; }

  void initialise(const WalkMeasurement &m, double dt) override { pd_->initialise(m, dt); }
  Vec4 step(const WalkMeasurement &m) override { return pd_->step(m); }
  const WalkingModelN &model() const override { return pd_->model(); }
  double valve_limit() const override { return pd_->config().valve_limit; }
  std::string name() const override { return "walk-pd"; }
  const LogField *log_fields(int &count) const override {
    count = 5;
    return kControllerLog;
  }
  void record_controller() override {
    const WalkPDN &p = *pd_;
    for (int i = 0; i < 4; ++i) controller_rows.push_back(p.tau_g[i]);
    controller_rows.push_back(p.mode_estimate);
    for (int i = 0; i < 4; ++i) controller_rows.push_back(p.tau_d[i]);
    for (int i = 0; i < 4; ++i) controller_rows.push_back(p.F_Ld[i]);
    for (int i = 0; i < 4; ++i) controller_rows.push_back(p.u_cmd[i]);
  }
  // the supports' balance (A, b) at a measurement, for tests
  nb::tuple support(double t, const VecX &q, const VecX &v, const std::string &feet,
                    bool dynamic) {
    WalkMeasurement m;
    m.t = t;
    m.q = Vec9(q);
    m.v = Vec9(v);
    const int code = feet == "both" ? 3 : (feet == "left" ? 1 : (feet == "right" ? 2 : -1));
    if (code < 0) throw std::invalid_argument("exodyn._native.WalkPD.support: feet = '" + feet +
                                              "'; allowed: both, left, right");
    WalkPDN::SupportA A;
    WalkPDN::SupportB b;
    pd_->support(m, code, dynamic, A, b);
    return nb::make_tuple(MatX(A), VecX(b));
  }

 private:
  std::unique_ptr<WalkPDN> pd_;

  static std::unique_ptr<WalkPDN> build(const nb::dict &c) {
    const std::string w = "(walk-pd)";
    WalkPDConfig k;
    k.kp = Vec4(wget_v(c, "kp", w, 4));
    k.kd = Vec4(wget_v(c, "kd", w, 4));
    k.contact_threshold = wget_f(c, "contact_threshold", w);
    k.transfer_time = wget_f(c, "transfer_time", w);
    k.feedforward = wget_f(c, "feedforward", w);
    k.landing_depth = wget_f(c, "landing_depth", w);
    k.back_length = wget_f(c, "back_length", w);
    k.thigh_length = wget_f(c, "thigh_length", w);
    k.shank_length = wget_f(c, "shank_length", w);
    k.ankle_height = wget_f(c, "ankle_height", w);
    k.gait_shank = wget_f(c, "gait_shank_length", w);
    k.gait_thigh = wget_f(c, "gait_thigh_length", w);
    k.valve_limit = wget_f(c, "valve_limit", w);
    // the controller's own model and the gait
    const WalkingModelArgs pc = parse_model(nb::cast<nb::dict>(witem(c, "model", w)), w);
    const nb::dict g = nb::cast<nb::dict>(witem(c, "gait", w));
    WalkingGaitParams gp;
    const std::string wg = "(walk-pd)['gait']";
    gp.stride_period = wget_f(g, "stride_period", wg);
    gp.duty_factor = wget_f(g, "duty_factor", wg);
    gp.step_length = wget_f(g, "step_length", wg);
    gp.clearance = wget_f(g, "clearance", wg);
    gp.hip_height = wget_f(g, "hip_height", wg);
    gp.back_oscillation = wget_f(g, "back_oscillation", wg);
    gp.back_angle = wget_f(g, "back_angle", wg);
    gp.back_angle_amplitude = wget_f(g, "back_angle_amplitude", wg);
    gp.back_length = wget_f(g, "back_length", wg);
    gp.ankle_height = wget_f(g, "ankle_height", wg);
    // L1 (arc.low_level.ForceTrackingController's constants)
    const Low low = parse_low(nb::cast<nb::dict>(witem(c, "low", w)), w, k.derivative_bandwidth);
    return std::make_unique<WalkPDN>(pc.urdf, pc.payload_mass, pc.gravity, pc.damping, gp, k,
                                     low);
  }
};

}  // namespace
}  // namespace exodyn
