// exodyn._native.WalkingARC: the walking controller sets walk-farc-c1, walk-farc-c2,
// walk-fsmc-c3 in C++ (walking_arc.hpp), a translation unit of its own. Built from
// arc.walking.WalkingARC.native_config's dict; stepped with its plant by WalkingPlant.cycle
// (a PyWalkingController, walking_log.hpp).

#include "walking_arc.hpp"
#include "walking_config.hpp"
#include "walking_log.hpp"

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/string.h>

#include <memory>

namespace nb = nanobind;
using namespace nb::literals;

namespace exodyn {
namespace {

// the walking sets' logged signals (arc/walking/controller.py WalkingARC.signals' order)
constexpr LogField kArcLog[] = {{"mode_estimate", 0}, {"tau_d", 4}, {"u_cmd", 4},
                                {"F_Ld", 4},          {"x_m", 4},   {"z2", 4},
                                {"weight_share", 0},  {"internal_force", 0},
                                {"friction_ratio", 2}};
constexpr int kArcLogCount = 9;
static_assert(log_width(kArcLog, kArcLogCount) == 25, "the walking sets' log layout");

BlockGain block(const nb::dict &g, const std::string &prefix, const std::string &w) {
  BlockGain b;
  b.single_back = wget_f(g, (prefix + "_single_back").c_str(), w);
  b.single_foot = wget_f(g, (prefix + "_single_foot").c_str(), w);
  b.double_back = wget_f(g, (prefix + "_double_back").c_str(), w);
  return b;
}

class PyWalkingARC : public PyWalkingController {
 public:
  explicit PyWalkingARC(const nb::dict &c) : arc_(build(c)) {}

  void initialise(const WalkMeasurement &m, double dt) override { arc_->initialise(m, dt); }
  Vec4 step(const WalkMeasurement &m) override { return arc_->step(m); }
  const WalkingModelN &model() const override { return arc_->model(); }
  double valve_limit() const override { return arc_->config().valve_limit; }
  std::string name() const override { return arc_->config().name; }
  const LogField *log_fields(int &count) const override {
    count = kArcLogCount;
    return kArcLog;
  }
  void record_controller() override {
    const WalkingARCN &a = *arc_;
    auto put4 = [&](const Vec4 &v) {
      for (int i = 0; i < 4; ++i) controller_rows.push_back(v[i]);
    };
    controller_rows.push_back(a.mode_estimate);
    put4(a.tau_d);
    put4(a.u_cmd);
    put4(a.F_Ld);
    put4(a.x_m);
    put4(a.z2);
    controller_rows.push_back(a.weight_share);
    controller_rows.push_back(a.internal_force);
    controller_rows.push_back(a.friction_ratio[0]);
    controller_rows.push_back(a.friction_ratio[1]);
  }

  // WalkingTaskModel.evaluate at (q, v) (world coordinates and rates, 9 each), for tests
  nb::dict task_model(const VecX &q, const VecX &v, int mode, bool gravity) {
    const WTaskModel &tm = evaluate(q, v, mode, gravity);
    nb::dict d;
    d["X"] = VecX(tm.X);
    d["dX"] = VecX(tm.dX);
    d["M"] = MatX(tm.M);
    d["rest"] = VecX(tm.rest);
    d["gravity"] = gravity ? nb::object(nb::cast(VecX(tm.gravity))) : nb::none();
    d["B"] = MatX(tm.B);
    d["constraint_rest"] = VecX(tm.constraint_rest);
    d["constraint_M_x"] = MatX(tm.constraint_M_x);
    d["constraint_B"] = MatX(tm.constraint_B);
    d["Kinv"] = MatX(tm.Kinv);
    d["a0"] = VecX(tm.a0);
    return d;
  }

  // WalkingTaskModel.regressor at the task model of (q, v, mode) and ddX_r: (f0, Y)
  nb::tuple regressor(const VecX &q, const VecX &v, int mode, const VecX &ddX_r) {
    const WTaskModel &tm = evaluate(q, v, mode, false);
    if (ddX_r.size() != tm.n)
      throw std::invalid_argument("exodyn._native.WalkingARC.regressor: ddX_r has " +
                                  std::to_string(ddX_r.size()) + " entries, the mode " +
                                  std::to_string(tm.n));
    TaskV f0;
    TaskRegressor Y;
    arc_->tasks().regressor(tm, TaskV(ddX_r), f0, Y);
    return nb::make_tuple(VecX(f0), MatX(Y));
  }

  // allocate_double_support at the double support's task model of (q, v), with tau_avail of
  // the controller's cylinders at q: dict torques, share, internal_force, normal, tangential
  nb::dict allocate(const VecX &q, const VecX &v, const VecX &force, const VecX &ddX,
                    double share, const std::string &leading) {
    if (leading != "left" && leading != "right")
      throw std::invalid_argument("exodyn._native.WalkingARC.allocate: leading = '" + leading +
                                  "'; allowed: left, right");
    const WTaskModel &tm = evaluate(q, v, kDouble, false);
    const WAllocation a =
        allocate_double_support(tm, Vec2(vec_arg(force, 2, "force")), Vec2(vec_arg(ddX, 2, "ddX")),
                                share, leading == "left" ? 0 : 1, arc_->available(Vec9(q)));
    nb::dict d;
    d["torques"] = VecX(a.torques);
    d["share"] = a.share;
    d["internal_force"] = a.internal_force;
    d["normal"] = VecX(a.normal);
    d["tangential"] = VecX(a.tangential);
    return d;
  }

  // WalkingL1.pressure_torques and WalkingARC._available at q, for tests
  VecX pressure_torques(const VecX &q, const VecX &p1, const VecX &p2) const {
    return VecX(arc_->pressure_torques(Vec9(vec_arg(q, 9, "q")), Vec4(vec_arg(p1, 4, "p1")),
                                       Vec4(vec_arg(p2, 4, "p2"))));
  }
  VecX available(const VecX &q) const { return VecX(arc_->available(Vec9(vec_arg(q, 9, "q")))); }

 private:
  std::unique_ptr<WalkingARCN> arc_;
  WTaskModel tm_;

  static const VecX &vec_arg(const VecX &v, long n, const char *what) {
    if (v.size() != n)
      throw std::invalid_argument(std::string("exodyn._native.WalkingARC: ") + what + " has " +
                                  std::to_string(v.size()) + " entries, expected " +
                                  std::to_string(n));
    return v;
  }
  const WTaskModel &evaluate(const VecX &q, const VecX &v, int mode, bool gravity) {
    if (mode < 0 || mode > 2)
      throw std::invalid_argument("exodyn._native.WalkingARC: mode = " + std::to_string(mode) +
                                  "; allowed: 0 (double), 1 (left), 2 (right support)");
    arc_->tasks().evaluate(Vec9(vec_arg(q, 9, "q")), Vec9(vec_arg(v, 9, "v")), mode, gravity,
                           nullptr, tm_);
    return tm_;
  }

  static std::unique_ptr<WalkingARCN> build(const nb::dict &c) {
    const std::string w = "(walking set)";
    WalkingARCConfig k;
    k.name = nb::cast<std::string>(witem(c, "name", w));
    const std::string high = nb::cast<std::string>(witem(c, "high", w));
    const std::string middle = nb::cast<std::string>(witem(c, "middle", w));
    if ((high != "farc" && high != "fsmc") ||
        (middle != "c1" && middle != "c2" && middle != "c3"))
      throw std::invalid_argument("exodyn._native.WalkingARC: high = '" + high +
                                  "', middle = '" + middle + "': farc|fsmc, c1|c2|c3");
    k.farc = high == "farc";
    k.middle = middle == "c1" ? 1 : (middle == "c2" ? 2 : 3);
    k.dt = wget_f(c, "dt", w);
    const nb::dict g = nb::cast<nb::dict>(witem(c, "gains", w));
    const std::string wg = w + "['gains']";
    k.K1[0] = wget_f(g, "K1_back", wg);
    k.K1[1] = wget_f(g, "K1_foot", wg);
    k.Gamma1[0] = wget_f(g, "Gamma1_back", wg);
    k.Gamma1[1] = wget_f(g, "Gamma1_foot", wg);
    k.delta_range = wget_f(g, "delta_range", wg);
    k.K2 = wget_f(g, "K2", wg);
    k.K2_foot = wget_f(g, "K2_foot", wg);
    k.K3 = block(g, "K3", wg);
    k.Gamma2 = block(g, "Gamma2", wg);
    k.Kp = block(g, "Kp", wg);
    k.Ki = block(g, "Ki", wg);
    k.Kd = block(g, "Kd", wg);
    k.blend_time = wget_f(g, "blend_time", wg);
    k.double_support_time = wget_f(g, "double_support_time", wg);
    k.share_max = wget_f(g, "share_max", wg);
    k.contact_on = wget_f(g, "contact_on", wg);
    k.contact_off = wget_f(g, "contact_off", wg);
    k.friction_limit = wget_f(g, "friction_limit", wg);
    k.normal_min = wget_f(g, "normal_min", wg);
    k.stiffness[0] = wget_f(c, "back_stiffness", w);
    k.stiffness[1] = wget_f(c, "foot_stiffness", w);
    const VecX cb = wget_v(c, "compliance_bounds", w, 2);
    k.compliance_lo = cb[0];
    k.compliance_hi = cb[1];
    const nb::dict o = nb::cast<nb::dict>(witem(c, "observer", w));
    const std::string wo = w + "['observer']";
    const MatX tr = nb::cast<MatX>(witem(o, "transition", wo));
    if (tr.rows() != 3 || tr.cols() != 3)
      throw std::invalid_argument(kWho + "config " + wo + "['transition'] must be 3 x 3");
    k.transition = tr;
    k.input_gain = wget_v(o, "input_gain", wo, 3);
    k.slope_gain = wget_v(o, "slope_gain", wo, 3);
    k.beta_nominal = wget_v(c, "beta_nominal", w, 4);
    k.theta_lower = wget_v(c, "theta_lower", w, 8);
    k.theta_upper = wget_v(c, "theta_upper", w, 8);
    k.beta_rate = wget_f(c, "beta_rate", w);
    k.force_max = wget_f(c, "force_max", w);
    k.valve_limit = wget_f(c, "valve_limit", w);
    const WalkingModelArgs ma = parse_model(nb::cast<nb::dict>(witem(c, "model", w)), w);
    const Low low = parse_low(nb::cast<nb::dict>(witem(c, "low", w)), w, k.derivative_bandwidth);
    return std::make_unique<WalkingARCN>(k, ma.urdf, ma.payload_mass, ma.gravity, ma.damping,
                                         low);
  }
};

}  // namespace

void bind_walking_arc(nb::module_ &m) {
  nb::class_<PyWalkingARC, PyWalkingController>(
      m, "WalkingARC",
      "A walking controller set (arc.walking.WalkingARC: walk-farc-c1, walk-farc-c2,\n"
      "walk-fsmc-c3) in C++, with the log of a run stepped by WalkingPlant.cycle (logs: the\n"
      "plant's signals, then mode_estimate, tau_d, u_cmd, F_Ld, x_m, z2, weight_share,\n"
      "internal_force, friction_ratio). Built from arc.walking.WalkingARC.native_config(dt).")
      .def(nb::init<const nb::dict &>(), "config"_a)
      .def("task_model", &PyWalkingARC::task_model, "q"_a, "v"_a, "mode"_a, "gravity"_a = true,
           "WalkingTaskModel.evaluate at the world coordinates q and rates v (9 each): dict X,\n"
           "dX, M, rest, gravity (None without), B, constraint_rest, constraint_M_x,\n"
           "constraint_B, Kinv, a0.")
      .def("regressor", &PyWalkingARC::regressor, "q"_a, "v"_a, "mode"_a, "ddX_r"_a,
           "WalkingTaskModel.regressor at the task model of (q, v, mode): (f0, Y).")
      .def("allocate", &PyWalkingARC::allocate, "q"_a, "v"_a, "force"_a, "ddX"_a, "share"_a,
           "leading"_a,
           "allocate_double_support (friction row on) at the double support's task model of\n"
           "(q, v), tau_avail of the controller's cylinders: dict torques, share,\n"
           "internal_force, normal, tangential (left, right).")
      .def("pressure_torques", &PyWalkingARC::pressure_torques, "q"_a, "p1"_a, "p2"_a,
           "WalkingL1.pressure_torques (4, N m).")
      .def("available", &PyWalkingARC::available, "q"_a,
           "tau_avail (4, N m): |h_i(q)| A_1 (P_s - P_t).");
}

}  // namespace exodyn
