// exodyn native backend: the walking plant (exodyn/walking/plant.py WalkingPlant.evaluate,
// actuators.py WalkingActuators) and its hybrid stepper (exodyn/walking/events.py
// HybridStepper), docs/design.md §10.1; the same operations in the same order as the Python
// reference, the KKT solves by Eigen's PartialPivLU (numpy's LAPACK gesv in the reference).
//
// Hybrid stepper: one control period is `substeps` RK4 steps within the contact mode; after
// each step the event functions are evaluated at its end: a touch-down of an armed swing foot
// (sole height y_s crosses 0 downward), a welded foot leaving its friction cone
// g = mu lambda_n - |lambda_t| < 0 (a lift-off once the human has lifted that foot, else a pull
// in double support, else a ContactError "pull" or "slip"). An event's time is the root of its
// function along the RK4 step from the step's start (bisection to 1e-13 s); a touch-down is a
// plastic impact [M J^T; J 0] [v+; -Lambda] = [M v-; v_ref] with the energy loss
// 1/2 dv^T M dv (J).

#pragma once

#include "failure.hpp"
#include "walking_model.hpp"

#include <algorithm>
#include <optional>
#include <tuple>
#include <utility>
#include <vector>

namespace exodyn {

// What exodyn.walking.native.native_config gives (SI units).
struct WalkingConfig {
  std::string urdf;
  double payload_mass = -1.0;  // < 0: the file's payload
  double gravity = 9.81;
  Vec9 damping = Vec9::Zero();  // joint viscous damping (0 on the root), N m s/rad
  HydParams hp;
  std::array<Cylinder, 4> cyl;  // left knee, left hip, right knee, right hip
  Vec2 Kb = Vec2::Zero(), Bb = Vec2::Zero(), Kf = Vec2::Zero(), Bf = Vec2::Zero();
  WalkingGaitParams gait;
  double baumgarte = 50.0, mu = 0.8, clearance = 1e-3, dt = 1e-3;
  long substeps = 20;
};

// A contact event (exodyn.walking.events.Event); kind 0 lift-off, 1 pull (recorded as a
// lift-off flagged pull), 2 touch-down (the order of the Python strings); foot 0 left, 1 right.
struct WEvent {
  double time = 0.0;
  int kind = 0;
  int foot = 0;
  double impact_loss = 0.0;
  bool has_landing = false;
  double landing_error = 0.0;
  double landing_delay = 0.0;
};

// A contact the model cannot hold: what() = "contact:<status>:<message>" (the Python wrapper
// re-raises exodyn.walking.events.ContactError(message, status)).
struct ContactFailure : std::runtime_error {
  explicit ContactFailure(const std::string &status, const std::string &message)
      : std::runtime_error("contact:" + status + ":" + message) {}
};

inline std::string wfmt(const char *format, double a) { return fmt(format, a); }
constexpr const char *kFeet[2] = {"left", "right"};

class WalkingPlantN {
 public:
  explicit WalkingPlantN(const WalkingConfig &c) : cfg_(c), gait_(c.gait) {
    model_.build(c.urdf, c.payload_mass, c.gravity);
    spool_ = c.hp.has_spool();
    friction_ = c.hp.has_friction();
    i_mode = 26 + (spool_ ? 8 : 0);
    i_anchor = i_mode + 1;
    i_armed = i_anchor + 6;
    i_weld_time = i_armed + 2;
    state_size = i_weld_time + 2;
  }

  int state_size = 37, i_spool = 26, i_mode = 26, i_anchor = 27, i_armed = 33, i_weld_time = 35;
  long evaluations = 0;
  std::vector<WEvent> events;
  std::optional<std::pair<std::string, std::string>> flag;

  const WalkingModelN &model() const { return model_; }
  const WalkingGait &gait() const { return gait_; }
  const WalkingConfig &config() const { return cfg_; }

  int mode_of(const WState &x) const { return static_cast<int>(std::nearbyint(x[i_mode])); }

  // WalkingPlant.evaluate: the state rate and the outputs at (t, x, u)
  void evaluate(double t, const WState &x, const Vec4 &u, WOutputs &o) {
    ++evaluations;
    const int mode = mode_of(x);
    Eigen::Matrix<double, 10, 1> q;
    Vec9 v;
    WalkingModelN::pinocchio_state(x, q, v);
    model_.terms(q, v, T_);
    if (!(g_valid_ && t == g_t_)) {  // RK4's k2 and k3 share t: one gait sample for both
      gait_.sample(t, g_);
      g_t_ = t;
      g_valid_ = true;
    }
    // interaction springs (docs/design.md §4): back contact point and each ankle strap
    {
      const Vec2 vb = T_.J[F_BACK].topRows<2>() * v;
      for (int i = 0; i < 2; ++i) {
        o.hb[i] = g_.back(0, i);
        o.Fb[i] = cfg_.Kb[i] * (o.hb[i] - T_.pose[F_BACK][i]) +
                  cfg_.Bb[i] * (g_.back(1, i) - vb[i]);
      }
    }
    for (int f = 0; f < 2; ++f) {
      const int fr = F_LANKLE + f;
      const Vec2 va = T_.J[fr].topRows<2>() * v;
      for (int i = 0; i < 2; ++i) {
        o.ha[f][i] = g_.ankle[f](0, i);
        o.Ff[f][i] = cfg_.Kf[i] * (g_.ankle[f](0, i) - T_.pose[fr][i]) +
                     cfg_.Bf[i] * (g_.ankle[f](1, i) - va[i]);
      }
    }
    // the cylinders (WalkingActuators.evaluate)
    Vec9 tau = Vec9::Zero();
    for (int i = 0; i < 4; ++i) {
      const Cylinder &cyl = cfg_.cyl[i];
      const int j = kJointIndex[i];
      const double qj = x[3 + j];
      const double arm = cyl.moment_arm(qj);
      const double xl = cyl.length(qj) - cyl.l_ret;
      const double dxl = arm * x[12 + j];
      const double p1 = x[18 + i], p2 = x[22 + i];
      const double valve = spool_ ? x[i_spool + i] : u[i];
      double dp1, dp2;
      cyl.pressure_rates(xl, dxl, p1, p2, valve, dp1, dp2);
      const double fl = cyl.A1 * p1 - cyl.A2 * p2;
      const double ff = friction_ ? friction_force(dxl, cyl.hp) : 0.0;
      o.x_l[i] = xl;
      o.dx_l[i] = dxl;
      o.force[i] = fl;
      o.friction[i] = ff;
      o.torque[i] = (fl - ff) * arm;
      dp1_[i] = dp1;
      dp2_[i] = dp2;
    }
    double jt[6] = {0, 0, 0, 0, 0, 0};
    for (int i = 0; i < 4; ++i) jt[kJointIndex[i]] += o.torque[i];
    for (int i = 0; i < 6; ++i) tau[3 + i] = jt[i];
    tau -= cfg_.damping.cwiseProduct(v);
    tau += T_.J[F_BACK].topRows<2>().transpose() * o.Fb;
    for (int f = 0; f < 2; ++f) tau += T_.J[F_LANKLE + f].topRows<2>().transpose() * o.Ff[f];
    // the phase's constrained dynamics (constraints.phase_dynamics)
    Vec3 anchors[2];
    read_anchors(x, anchors);
    const int swing = mode == 0 ? -1 : (mode == 1 ? 1 : 0);
    const Vec3 held_back = g_.back.col(2);
    const Vec3 held_foot = swing >= 0 ? Vec3(g_.sole[swing].col(2)) : Vec3::Zero();
    constraint_rows(T_, v, mode, anchors, held_back, held_foot, R_);
    const double w = cfg_.baumgarte;
    const RowVec gamma = -R_.drift + R_.aref - 2.0 * w * R_.vres - w * w * R_.pos;
    Vec9 a;
    RowVec lam;
    kkt_solve(T_.M, Vec9(tau - T_.h), R_.J, gamma, a, lam);
    // the rate (world-frame accelerations, plant._world_acceleration)
    WState &rate = o.rate;
    rate.setZero(state_size);
    for (int i = 0; i < 9; ++i) rate[i] = x[9 + i];
    {
      const double th = x[2], om = x[11];
      const double c = std::cos(th), s = std::sin(th);
      const double nux = x[9], nuy = x[10];
      rate[9] = c * a[0] - s * a[1] - om * nuy;
      rate[10] = s * a[0] + c * a[1] + om * nux;
      for (int i = 2; i < 9; ++i) rate[9 + i] = a[i];
    }
    for (int i = 0; i < 4; ++i) {
      rate[18 + i] = dp1_[i];
      rate[22 + i] = dp2_[i];
    }
    if (spool_) {
      const int s = i_spool;
      const double wv = cfg_.hp.wv;
      for (int i = 0; i < 4; ++i) {
        rate[s + i] = x[s + 4 + i];
        rate[s + 4 + i] =
            wv * wv * (u[i] - x[s + i]) - 2.0 * cfg_.hp.zv * wv * x[s + 4 + i];
      }
    }
    o.mode = mode;
    const int first = mode == 2 ? 1 : 0, n_feet = mode == 0 ? 2 : 1;
    o.welded[0] = o.welded[1] = false;
    for (int k = 0; k < n_feet; ++k) {
      o.welded[first + k] = true;
      o.weld[first + k] = lam.segment<3>(3 * k);
    }
    const int kw = 3 * n_feet;
    o.tau_wearer = Vec2(lam[kw], R_.m > kw + 1 ? lam[kw + 1] : 0.0);
    o.drift = R_.m ? R_.pos.cwiseAbs().maxCoeff() : 0.0;
    for (int f = 0; f < 2; ++f) o.sole_y[f] = T_.pose[F_LSOLE + f][1];
  }

  // The terms of the last evaluation (at its (q, v)).
  const WTerms &last_terms() const { return T_; }

  WState rate(double t, const WState &x, const Vec4 &u) {
    evaluate(t, x, u, out_);
    return out_.rate;
  }

  // WalkingPlant.rk4_step from k1 = rate(t, x, u) (given: the same numbers, one evaluation
  // less)
  WState rk4_from(double t, const WState &x, const WState &k1, const Vec4 &u, double h) {
    const WState k2 = rate(t + h / 2.0, x + h / 2.0 * k1, u);
    const WState k3 = rate(t + h / 2.0, x + h / 2.0 * k2, u);
    const WState k4 = rate(t + h, x + h * k3, u);
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }

  // HybridStepper.period: one control period of dt with `substeps` RK4 steps, u held
  WState period(double t, const WState &x0, const Vec4 &u) {
    const double h = cfg_.dt / static_cast<double>(cfg_.substeps);
    WState x = x0;
    for (long j = 0; j < cfg_.substeps; ++j) {
      const double ta = t + static_cast<double>(j) * h, tb = t + static_cast<double>(j + 1) * h;
      x = step(ta, tb, x, u);
    }
    return x;
  }

  // The rate at (t, x, u) from the outputs o of evaluate(t, x, u0): only the valves' terms
  // depend on the command (the pressure rates without the spool, the spool's acceleration
  // with it), recomputed here by the same operations; kept as the next RK4 step's k1 at
  // (t, x, u) (step_start), so a period after a measurement saves one evaluation.
  void prime_step_start(double t, const WState &x, const Vec4 &u, const WOutputs &o) {
    end_rate_ = o.rate;
    for (int i = 0; i < 4; ++i) {
      if (spool_) {
        const int s = i_spool;
        const double wv = cfg_.hp.wv;
        end_rate_[s + 4 + i] =
            wv * wv * (u[i] - x[s + i]) - 2.0 * cfg_.hp.zv * wv * x[s + 4 + i];
      } else {
        double dp1, dp2;
        cfg_.cyl[i].pressure_rates(o.x_l[i], o.dx_l[i], x[18 + i], x[22 + i], u[i], dp1, dp2);
        end_rate_[18 + i] = dp1;
        end_rate_[22 + i] = dp2;
      }
    }
    end_valid_ = true;
    end_t_ = t;
    end_x_ = x;
    end_u_ = u;
    end_sole_y_[0] = o.sole_y[0];
    end_sole_y_[1] = o.sole_y[1];
  }

  // WalkingPlant.lift_allowed: the human's foot is in the air at t, or the human lifted it
  // since the exoskeleton's foot was welded
  bool lift_allowed(double t, const WState &x, int foot) const {
    if (!gait_.on_ground(t, foot)) return true;
    const double since = x[i_weld_time + foot];
    return gait_.lift_off_between(foot, since, t + 1e-12, t);
  }

  // WalkingPlant.check_state's conditions held with room to spare (every entry finite, the
  // pressures within [0, Ps + margin] and the pistons within [0, stroke], each 1e-9 of its
  // range inside): false sends the state to the Python check, which names what is wrong
  bool state_clearly_valid(const WState &x, double pressure_margin) const {
    if (!x.allFinite()) return false;
    const double hi = cfg_.hp.ps + pressure_margin, room = 1e-9 * hi;
    for (int k = 18; k < 26; ++k)
      if (!(x[k] >= room && x[k] <= hi - room)) return false;
    const double stroke = cfg_.hp.stroke, sroom = 1e-9 * stroke;
    for (int i = 0; i < 4; ++i) {
      const double xl = cfg_.cyl[i].piston_position(x[3 + kJointIndex[i]]);
      if (!(xl >= sroom && xl <= stroke - sroom)) return false;
    }
    return true;
  }

  double sole_height(const WState &x, int foot) const {
    Eigen::Matrix<double, 10, 1> q;
    Vec9 v;
    WalkingModelN::pinocchio_state(x, q, v);
    return model_.frame_pose(q, F_LSOLE + foot)[1];
  }

 private:
  static constexpr int kJointIndex[4] = {1, 0, 4, 3};  // CYLINDERS in JOINTS
  static constexpr double kTimeTolerance = 1e-13;
  WalkingConfig cfg_;
  WalkingModelN model_;
  WalkingGait gait_;
  GaitSampleN g_;
  bool g_valid_ = false;  // g_ is the gait at g_t_
  double g_t_ = 0.0;
  WTerms T_;
  WRows R_;
  WOutputs out_;
  Vec4 dp1_, dp2_;
  bool spool_ = false, friction_ = false;
  // the outputs at the last step's end (first_event), reused as the next step's k1
  WOutputs end_;
  bool end_valid_ = false;
  double end_t_ = 0.0;
  WState end_x_, end_rate_;
  Vec4 end_u_ = Vec4::Zero();
  double end_sole_y_[2] = {0.0, 0.0};

  // k1 = rate(t, x, u) of an RK4 step from (t, x) and the soles' heights there (y): the rate
  // the last step's end (first_event) or the measurement (prime_step_start) evaluated when
  // (t, x, u) is the same bit for bit, else evaluated
  WState step_start(double t, const WState &x, const Vec4 &u, double y[2]) {
    if (end_valid_ && t == end_t_ && u == end_u_ && x == end_x_) {
      y[0] = end_sole_y_[0];
      y[1] = end_sole_y_[1];
      return end_rate_;
    }
    evaluate(t, x, u, out_);
    y[0] = out_.sole_y[0];
    y[1] = out_.sole_y[1];
    return out_.rate;
  }

  void read_anchors(const WState &x, Vec3 anchors[2]) const {
    anchors[0] = x.segment<3>(i_anchor);
    anchors[1] = x.segment<3>(i_anchor + 3);
  }

  // HybridStepper._step
  WState step(double ta, double tb, WState xa, const Vec4 &u) {
    for (int n = 0; n < 8; ++n) {
      double ya[2];
      const WState k1 = step_start(ta, xa, u, ya);
      WState xb = rk4_from(ta, xa, k1, u, tb - ta);
      double te;
      int kind, foot;
      if (!first_event(ta, tb, xa, k1, ya, xb, u, te, kind, foot)) return xb;
      const WState xe = te > ta ? rk4_from(ta, xa, k1, u, te - ta) : xa;
      xa = apply(te, xe, kind, foot);
      ta = te;
      if (tb - ta <= kTimeTolerance) return xa;
    }
    throw std::runtime_error("simulation:t = " + wfmt("%.6f", ta) +
                             " s: more than 8 contact events in one step");
  }

  // HybridStepper._root: bisection on s of g(ta + s, rk4(ta, xa, u, s)), g > 0 on the left
  // (k1 = rate(ta, xa, u))
  template <class G>
  double root(double ta, double tb, const WState &xa, const WState &k1, const Vec4 &u, G g) {
    double lo = 0.0, hi = tb - ta;
    while (hi - lo > kTimeTolerance) {
      const double mid = 0.5 * (lo + hi);
      if (g(ta + mid, rk4_from(ta, xa, k1, u, mid)) > 0.0)
        lo = mid;
      else
        hi = mid;
    }
    return ta + hi;
  }

  double cone(double t, const WState &x, const Vec4 &u, int foot) {
    evaluate(t, x, u, out_);
    const Vec3 &wf = out_.weld[foot];
    return cfg_.mu * wf[1] - std::abs(wf[0]);
  }

  // HybridStepper._first_event: the earliest event in (ta, tb] (time, kind, foot); k1 and ya
  // the rate and the soles' heights at (ta, xa). The evaluation at the step's end comes
  // first: the soles' heights at xb are its (the same forward kinematics as sole_height), and
  // it is kept as the next step's k1 (step_start).
  bool first_event(double ta, double tb, const WState &xa, const WState &k1, const double ya[2],
                   WState &xb, const Vec4 &u, double &te_out, int &kind_out, int &foot_out) {
    const int mode = mode_of(xa);
    std::array<std::tuple<double, int, int>, 3> found;
    int n_found = 0;
    const int swing = mode == 0 ? -1 : (mode == 1 ? 1 : 0);
    const bool armed = swing >= 0 && xa[i_armed + swing] > 0.5;
    const double mu = cfg_.mu;
    WOutputs &ob = end_;
    evaluate(tb, xb, u, ob);
    const double yb[2] = {ob.sole_y[0], ob.sole_y[1]};
    if (swing >= 0 && !armed) {
      if (yb[swing] > cfg_.clearance) xb[i_armed + swing] = 1.0;
    }
    if (armed) {
      if (ya[swing] > 0.0 && 0.0 >= yb[swing]) {
        const double te = root(ta, tb, xa, k1, u, [&](double, const WState &xx) {
          return sole_height(xx, swing);
        });
        found[n_found++] = std::make_tuple(te, 2, swing);
      }
    }
    for (int foot = 0; foot < 2; ++foot) {
      if (!ob.welded[foot]) continue;
      const double lam_t = ob.weld[foot][0], lam_n = ob.weld[foot][1];
      if (mu * lam_n - std::abs(lam_t) >= 0.0) continue;
      const double te = root(ta, tb, xa, k1, u, [&](double tt, const WState &xx) {
        return cone(tt, xx, u, foot);
      });
      if (mode == 0 && lift_allowed(te, xa, foot)) {
        found[n_found++] = std::make_tuple(te, 0, foot);
      } else if (mode == 0 && lam_n < 0.0) {
        found[n_found++] = std::make_tuple(te, 1, foot);
      } else if (lam_n < 0.0) {
        throw ContactFailure("pull", "t = " + wfmt("%.6f", te) + " s: the " + kFeet[foot] +
                                         " foot's ground normal force would pull (" +
                                         wfmt("%.4g", lam_n) + " N at t = " + wfmt("%.6f", tb) +
                                         " s) on the only support");
      } else {
        throw ContactFailure(
            "slip", "t = " + wfmt("%.6f", te) + " s: the " + kFeet[foot] +
                        " foot slips: friction ratio |lambda_t|/lambda_n = " +
                        wfmt("%.4g", std::abs(lam_t) / lam_n) + " > mu = " + wfmt("%g", mu) +
                        " (lambda_t = " + wfmt("%.4g", lam_t) + " N, lambda_n = " +
                        wfmt("%.4g", lam_n) + " N at t = " + wfmt("%.6f", tb) + " s)");
      }
    }
    // the next step's k1 when it starts from (tb, xb) (step_start); the roots above
    // evaluated into out_, end_ (ob) holds the evaluation at (tb, xb)
    end_valid_ = true;
    end_t_ = tb;
    end_x_ = xb;
    end_u_ = u;
    end_rate_ = ob.rate;
    end_sole_y_[0] = yb[0];
    end_sole_y_[1] = yb[1];
    if (n_found == 0) return false;
    const auto best = *std::min_element(found.begin(), found.begin() + n_found);
    te_out = std::get<0>(best);
    kind_out = std::get<1>(best);
    foot_out = std::get<2>(best);
    return true;
  }

  // HybridStepper._apply: the state right after the event at t
  WState apply(double t, const WState &x0, int kind, int foot) {
    WState x = x0;
    if (kind != 2) {  // lift-off (or pull): the other foot is the support
      x[i_mode] = foot == 0 ? 2.0 : 1.0;
      x[i_armed + foot] = 0.0;
      if (kind == 1 && !flag)
        flag = std::make_pair(
            std::string("pull"),
            "t = " + wfmt("%.6f", t) + " s: the " + kFeet[foot] +
                " foot's ground normal force would pull before the human lifts it: the "
                "contact opened (events.json: the lift-offs flagged pull)");
      WEvent e;
      e.time = t;
      e.kind = kind;
      e.foot = foot;
      events.push_back(e);
      return x;
    }
    // touch-down: weld at the sole's pose, plastic impact into double support
    Eigen::Matrix<double, 10, 1> q;
    Vec9 v;
    WalkingModelN::pinocchio_state(x, q, v);
    const Vec3 pose = model_.frame_pose(q, F_LSOLE + foot);
    x.segment<3>(i_anchor + 3 * foot) = pose;
    x[i_mode] = 0.0;
    x[i_weld_time + foot] = t;
    gait_.sample(t, g_);
    g_t_ = t;
    g_valid_ = true;
    const Vec3 held_back = g_.back.col(2);
    Vec3 anchors[2];
    read_anchors(x, anchors);
    model_.terms(q, v, T_);
    constraint_rows(T_, v, 0, anchors, held_back, Vec3::Zero(), R_);
    Vec9 v_plus;
    VecX lam;
    kkt_solve(T_.M, Vec9(T_.M * v), R_.J, VecX(R_.vref), v_plus, lam);
    const Vec9 dv = v_plus - v;
    const double loss = 0.5 * (dv.transpose() * T_.M).dot(dv);
    const double c = q[2], s = q[3];
    x[9] = c * v_plus[0] - s * v_plus[1];
    x[10] = s * v_plus[0] + c * v_plus[1];
    x[11] = v_plus[2];
    for (int i = 0; i < 6; ++i) x[12 + i] = v_plus[3 + i];
    WEvent e;
    e.time = t;
    e.kind = 2;
    e.foot = foot;
    e.impact_loss = loss;
    e.has_landing = true;
    e.landing_error = pose[0] - g_.sole[foot](0, 0);
    e.landing_delay = gait_.landing_delay(foot, t);
    events.push_back(e);
    return x;
  }
};

}  // namespace exodyn
