// exodyn._native.WalkPD's binding class (walk_pd.hpp) and the walking run's log: the layout
// of one logged sample (exodyn.walking.plant.WalkingPlant.log_sample's signals, then walk-pd's),
// included by walking_bindings.cpp after its config helpers (witem, wget_f, wget_v,
// parse_hydraulics, kWho).

#pragma once

#include "walk_pd.hpp"
#include "walking_plant.hpp"

#include <memory>
#include <vector>

namespace exodyn {
namespace {

// The logged signals of one sample (exodyn.walking.plant.WalkingPlant.log_sample, then
// walk-pd's signals, arc/walk_pd.py WalkPD.signals): name, entries (0: a scalar).
struct LogField {
  const char *name;
  int width;
};
constexpr LogField kPlantLog[] = {
    {"t", 0},           {"q", 9},           {"v", 9},          {"P1", 4},
    {"P2", 4},          {"u", 4},           {"F_back", 2},     {"F_foot_left", 2},
    {"F_foot_right", 2}, {"grf_left", 2},   {"grf_right", 2},  {"mode", 0},
    {"tau_wearer", 2},  {"drift", 0},       {"x_h_back", 2},   {"x_h_foot_left", 2},
    {"x_h_foot_right", 2}, {"F_L", 4},      {"x_L", 4},        {"F_f", 4},
    {"x_v", 4}};
constexpr LogField kControllerLog[] = {
    {"tau_g", 4}, {"mode_estimate", 1}, {"tau_d", 4}, {"F_Ld", 4}, {"u_cmd", 4}};
constexpr int log_width(const LogField *f, int n) {
  int w = 0;
  for (int i = 0; i < n; ++i) w += f[i].width ? f[i].width : 1;
  return w;
}
constexpr int kPlantLogWidth = log_width(kPlantLog, 21);
constexpr int kControllerLogWidth = log_width(kControllerLog, 5);
static_assert(kPlantLogWidth == 67 && kControllerLogWidth == 17, "the log's layout");

// One sample's plant signals (log_sample's order) from the outputs at (t, x) (the forces do
// not depend on u: the valves move the pressures' rates only) and the command u
void plant_row(double t, const WState &x, const Vec4 &u, const WOutputs &o, bool spool,
               int i_spool, double *r) {
  int k = 0;
  auto put = [&](const auto &v, int n) {
    for (int i = 0; i < n; ++i) r[k++] = v[i];
  };
  r[k++] = t;
  put(x.segment<9>(0), 9);
  put(x.segment<9>(9), 9);
  put(x.segment<4>(18), 4);
  put(x.segment<4>(22), 4);
  put(u, 4);
  put(o.Fb, 2);
  put(o.Ff[0], 2);
  put(o.Ff[1], 2);
  for (int f = 0; f < 2; ++f) {
    r[k++] = o.welded[f] ? o.weld[f][1] : 0.0;
    r[k++] = o.welded[f] ? o.weld[f][0] : 0.0;
  }
  r[k++] = static_cast<double>(o.mode);
  put(o.tau_wearer, 2);
  r[k++] = o.drift;
  put(o.hb, 2);
  put(o.ha[0], 2);
  put(o.ha[1], 2);
  put(o.force, 4);
  put(o.x_l, 4);
  put(o.friction, 4);
  if (spool)
    put(x.segment<4>(i_spool), 4);
  else
    put(u, 4);
}

nb::dict log_dict(const std::vector<double> &rows, long n, const LogField *fields, int count,
                  int width) {
  nb::dict d;
  int offset = 0;
  for (int f = 0; f < count; ++f) {
    const int w = fields[f].width;
    if (w == 0) {
      VecX a(n);
      for (long i = 0; i < n; ++i) a[i] = rows[static_cast<size_t>(i * width + offset)];
      d[fields[f].name] = a;
      offset += 1;
    } else {
      MatXR a(n, w);
      for (long i = 0; i < n; ++i)
        for (int j = 0; j < w; ++j) a(i, j) = rows[static_cast<size_t>(i * width + offset + j)];
      d[fields[f].name] = a;
      offset += w;
    }
  }
  return d;
}

Vec2 vec2(const nb::dict &d, const char *key, const std::string &where) {
  return Vec2(wget_v(d, key, where, 2));
}

// exodyn._native.WalkPD: walk-pd in C++ (walk_pd.hpp) with the run's log; built from
// arc.walk_pd.WalkPD.native_config's dict.
class PyWalkPD {
 public:
  explicit PyWalkPD(const nb::dict &c) : pd_(build(c)) {}

  std::vector<double> plant_rows, controller_rows;
  long rows = 0;

  WalkPDN &pd() { return *pd_; }

  nb::dict logs() const {
    nb::dict d = log_dict(plant_rows, rows, kPlantLog, 21, kPlantLogWidth);
    nb::dict c = log_dict(controller_rows, rows, kControllerLog, 5, kControllerLogWidth);
    for (auto item : c) d[item.first] = item.second;
    return d;
  }
  void clear() {
    plant_rows.clear();
    controller_rows.clear();
    rows = 0;
  }
  // room for n samples in the log (a run's length is known: no reallocation while it runs)
  void reserve(long n) {
    if (n < 0) throw std::invalid_argument("exodyn._native.WalkPD.reserve: n < 0");
    plant_rows.reserve(static_cast<size_t>(n) * kPlantLogWidth);
    controller_rows.reserve(static_cast<size_t>(n) * kControllerLogWidth);
  }
  void record_controller() {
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
    // the plant part of the dict: the model and the gait
    WalkingConfig pc;
    const nb::dict pd = nb::cast<nb::dict>(witem(c, "model", w));
    pc.urdf = nb::cast<std::string>(witem(pd, "urdf", w));
    const nb::object pm = witem(pd, "payload_mass", w);
    pc.payload_mass = pm.is_none() ? -1.0 : nb::cast<double>(pm);
    pc.gravity = wget_f(pd, "gravity", w);
    pc.damping = wget_v(pd, "damping", w, 9);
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
    const nb::dict l = nb::cast<nb::dict>(witem(c, "low", w));
    const std::string wl = "(walk-pd)['low']";
    Low low;
    low.hp = parse_hydraulics(nb::cast<nb::dict>(witem(l, "hydraulics", wl)));
    const nb::list cyls = nb::cast<nb::list>(witem(l, "cylinders", wl));
    if (cyls.size() != 2)
      throw std::invalid_argument(kWho + "walk-pd's L1 needs 2 cylinders (knee, hip)");
    for (size_t i = 0; i < 2; ++i) {
      const nb::dict d = nb::cast<nb::dict>(cyls[i]);
      Cylinder &cy = low.cyl[i];
      cy.name = nb::cast<std::string>(witem(d, "name", wl));
      cy.A1 = wget_f(d, "A1", wl);
      cy.A2 = wget_f(d, "A2", wl);
      cy.A1sq = wget_f(d, "A1sq", wl);
      cy.A2sq = wget_f(d, "A2sq", wl);
      cy.ab = wget_f(d, "ab", wl);
      cy.a2b2 = wget_f(d, "a2b2", wl);
      cy.phi0 = wget_f(d, "phi0", wl);
      cy.l_ret = wget_f(d, "l_retracted", wl);
      cy.hp = low.hp;
      cy.ideal_chambers = low.hp.cli == 0.0 && low.hp.eps == 0.0;
    }
    low.K4 = vec2(l, "K4", wl);
    low.proj.lower = wget_v(l, "lower", wl, 4);
    low.proj.upper = wget_v(l, "upper", wl, 4);
    low.proj.rate = wget_v(l, "rate", wl, 4);
    k.derivative_bandwidth = wget_f(l, "derivative_bandwidth", wl);
    low.beta_min = wget_f(l, "beta_min", wl);
    low.theta = Vec4(low.hp.be, low.hp.be, 0.0, 0.0);
    return std::make_unique<WalkPDN>(pc.urdf, pc.payload_mass, pc.gravity, pc.damping, gp, k,
                                     low);
  }
};

}  // namespace
}  // namespace exodyn
