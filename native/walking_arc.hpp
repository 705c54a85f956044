// exodyn native backend: the walking controller sets walk-farc-c1, walk-farc-c2, walk-fsmc-c3
// (arc/walking/controller.py WalkingARC, docs/design.md §10.3, docs/walking_control.md), the
// same operations in the same order as the Python reference.
//
// Per control period: the phase from the foot normal forces (PhaseEstimator: hysteresis
// F_on / F_off), the high level (Eq. 14, FARC or FSMC: high_level.hpp) on the back strap force
// and in single support on the swing foot's, each x_m through a first-order-hold observer
// (observer.hpp), the phase's task model (walking_task_model.hpp), the middle level on the task
// coordinates (C1: F_c = G_X - Kp z2 - Ki int z2 - Kd dz2; C2/C3: Eq. 17-19 with the back
// body's regressor, C3 without adaptation), the torques (single support B_X^-1 F_c, double
// support the allocation with the leading leg's share ramping to share_max), the smoothstep
// blend over blend_time after a phase change, and L1 per cylinder (low_level.hpp, two per leg).

#pragma once

#include "high_level.hpp"
#include "low_level.hpp"
#include "observer.hpp"
#include "walking_friction.hpp"
#include "walking_task_model.hpp"

#include <limits>

namespace exodyn {

// arc/walking/phase.py PhaseEstimator
struct PhaseEstimatorN {
  double on = 30.0, off = 10.0;
  bool contacts[2] = {true, true};
  int mode = kDouble;
  bool started = false;
  long airborne_samples = 0;

  static void check(const Vec2 &f) {
    if (!f.allFinite())
      throw std::runtime_error("nonfinite:foot_force must be finite, got (" + fmt("%g", f[0]) +
                               ", " + fmt("%g", f[1]) + ") N");
  }
  int set(bool left, bool right) {
    contacts[0] = left;
    contacts[1] = right;
    if (left && right)
      mode = kDouble;
    else if (left)
      mode = kLeftSupport;
    else if (right)
      mode = kRightSupport;
    else
      ++airborne_samples;  // neither foot on: the previous mode is kept
    return mode;
  }
  int reset(const Vec2 &f) {
    check(f);
    const double thr = 0.5 * (on + off);
    mode = kDouble;
    airborne_samples = 0;
    started = true;
    return set(f[0] > thr, f[1] > thr);
  }
  int update(const Vec2 &f) {
    if (!started) return reset(f);
    check(f);
    bool flags[2];
    for (int i = 0; i < 2; ++i) flags[i] = f[i] > on ? true : (f[i] < off ? false : contacts[i]);
    return set(flags[0], flags[1]);
  }
};

// A gain per phase and block of task coordinates (arc/walking/middle.py block_gains): (2,)
// [double_back]*2 in double support, (4,) [single_back]*2 + [single_foot]*2 in single support
struct BlockGain {
  double single_back = 0.0, single_foot = 0.0, double_back = 0.0;
  TaskV vec(bool is_double) const {
    TaskV g(is_double ? 2 : 4);
    if (is_double) {
      g << double_back, double_back;
    } else {
      g << single_back, single_back, single_foot, single_foot;
    }
    return g;
  }
};

// The walking sets' constants (arc.walking.WalkingARC.native_config), SI units
struct WalkingARCConfig {
  bool farc = true;
  int middle = 2;  // 1: C1, 2: C2, 3: C3
  double dt = 1e-3;
  // high level (per strap: back, foot)
  double K1[2] = {0.0, 0.0}, Gamma1[2] = {0.0, 0.0}, stiffness[2] = {1e4, 1e4};
  double delta_range = 1e3, compliance_lo = 1e-6, compliance_hi = 1e3;
  // observer (hold "foh"): DifferentialObserver's exact discrete matrices at dt
  Mat3 transition = Mat3::Zero();
  Vec3 input_gain = Vec3::Zero(), slope_gain = Vec3::Zero();
  // middle level
  double K2 = 0.0, K2_foot = 0.0;
  BlockGain K3, Gamma2, Kp, Ki, Kd;
  double beta_rate = 0.0;
  Eigen::Matrix<double, 8, 1> theta_lower, theta_upper;
  Vec4 beta_nominal = Vec4::Zero();
  // switching and allocation
  double blend_time = 0.01, double_support_time = 0.1, share_max = 0.95;
  double contact_on = 30.0, contact_off = 10.0;  // the phase estimate's thresholds (N)
  double friction_limit = 0.75, normal_min = 30.0;  // the single support's friction cone
  double force_max = 0.0;    // A_1 (P_s - P_t) of the nominal hydraulics (N)
  double valve_limit = 10.0;  // the nominal valves' u_max (V): the loop's saturation
  double derivative_bandwidth = 500.0;  // L1's filter of dF_Ld/dt (rad/s)
  std::string name = "walk-farc-c2";
};

// arc/walking/middle.py TaskPID (C1) and TaskARC (C2, C3): states per task coordinate (4)
struct TaskLevelN {
  const WalkingARCConfig *cfg = nullptr;
  const WalkingTaskModelN *tasks = nullptr;
  Vec4 z2 = Vec4::Zero(), z3 = Vec4::Zero();
  Vec4 integral = Vec4::Zero();  // C1: Ki int z2 dt (N)
  Eigen::Matrix<double, 8, 1> theta = Eigen::Matrix<double, 8, 1>::Zero();  // C2/C3

  void initialise() {
    z2.setZero();
    z3.setZero();
    integral.setZero();
    theta.head<4>() = cfg->beta_nominal;
    theta.tail<4>().setZero();
  }
  // start: the swing foot's coordinates (2, 3) at zero
  void start_foot() {
    if (cfg->middle == 1)
      integral.segment<2>(2).setZero();
    else
      theta.segment<2>(6).setZero();
    z2.segment<2>(2).setZero();
    z3.segment<2>(2).setZero();
  }

  TaskV force(const WTaskModel &tm, const Vec4 &x_m, const Vec4 &dx_m, const Vec4 &ddx_m,
              bool commit) {
    const int n = tm.n;
    const bool is_double = n == 2;
    const TaskV e2 = tm.X - x_m.head(n);  // z2 = X - x_m_hat (Eq. 17)
    const TaskV de2 = tm.dX - dx_m.head(n);
    const double dt = cfg->dt;
    if (cfg->middle == 1) {  // Eq. (35), the model's gravity in place of G_ea(q0)
      const TaskV kp = cfg->Kp.vec(is_double), ki = cfg->Ki.vec(is_double),
                  kd = cfg->Kd.vec(is_double);
      const TaskV F = tm.gravity - kp.cwiseProduct(e2) - integral.head(n) - kd.cwiseProduct(de2);
      if (commit) {
        const TaskV inc = ki.cwiseProduct(e2) * dt;
        integral.head(n) += inc;
        z2.head(n) = e2;
        z3.head(n) = de2;
      }
      return F;
    }
    TaskV K2(n);
    if (is_double)
      K2 << cfg->K2, cfg->K2;
    else
      K2 << cfg->K2, cfg->K2, cfg->K2_foot, cfg->K2_foot;
    const TaskV K3 = cfg->K3.vec(is_double);
    const TaskV dX_r = dx_m.head(n) - K2.cwiseProduct(e2);
    const TaskV ddX_r = ddx_m.head(n) - K2.cwiseProduct(de2);
    const TaskV e3 = tm.dX - dX_r;
    TaskV f0;
    TaskRegressor Y;
    tasks->regressor(tm, ddX_r, f0, Y);
    const Vec4 beta = theta.head<4>();
    const TaskV d3 = theta.segment(4, n);
    const TaskV Yb = Y * beta;
    const TaskV F = f0 + Yb - d3 - K3.cwiseProduct(e3);  // Eq. (19)
    if (commit) {
      if (cfg->middle == 2) {
        Eigen::Matrix<double, 8, 1> tau = Eigen::Matrix<double, 8, 1>::Zero();
        const Vec4 YTz = Y.transpose() * e3;
        tau.head<4>() = -cfg->beta_rate * YTz;
        tau.segment(4, n) = cfg->Gamma2.vec(is_double).cwiseProduct(e3);
        static const Eigen::Matrix<double, 8, 1> ones = Eigen::Matrix<double, 8, 1>::Ones();
        Eigen::Matrix<double, 8, 1> out;
        projection_step(theta.data(), tau.data(), dt, cfg->theta_lower.data(),
                        cfg->theta_upper.data(), ones.data(), 8, out.data());
        theta = out;
      }
      z2.head(n) = e2;
      z3.head(n) = e3;
    }
    return F;
  }
};

// arc/walking/controller.py WalkingARC
class WalkingARCN {
 public:
  WalkingARCN(const WalkingARCConfig &c, const std::string &urdf, double payload_mass,
              double gravity, const Vec9 &damping, const Low &low)
      : cfg_(c), tasks_(urdf, payload_mass, gravity, damping), low_template_(low) {
    middle_.cfg = &cfg_;
    middle_.tasks = &tasks_;
  }

  // the logged signals (WalkingARC.signals)
  double mode_estimate = 0.0, weight_share = 0.0, internal_force = 0.0;
  Vec2 friction_ratio = Vec2::Zero();
  Vec4 tau_d = Vec4::Zero(), u_cmd = Vec4::Zero(), F_Ld = Vec4::Zero(), x_m = Vec4::Zero(),
       z2 = Vec4::Zero();
  long transitions = 0;

  const WalkingARCConfig &config() const { return cfg_; }
  const WalkingModelN &model() const { return tasks_.model(); }
  const WalkingTaskModelN &tasks() const { return tasks_; }
  int mode() const { return mode_; }

  // WalkingARC.initialise: fresh states for a run sampled at dt (s), from the first measurement
  void initialise(const WalkMeasurement &m, double dt) {
    if (dt != cfg_.dt)
      throw std::invalid_argument("exodyn._native.WalkingARC: the config was made for dt = " +
                                  fmt("%g", cfg_.dt) + " s, the run samples at dt = " +
                                  fmt("%g", dt) + " s");
    phase_ = PhaseEstimatorN();
    phase_.on = cfg_.contact_on;
    phase_.off = cfg_.contact_off;
    mode_ = phase_.reset(m.foot_force);
    for (int k = 0; k < 2; ++k) {
      HighLevel &h = high_[k];
      h = HighLevel();
      h.K1 = Vec2(cfg_.K1[k], cfg_.K1[k]);
      h.kf0 = Vec2(1.0 / cfg_.stiffness[k], 1.0 / cfg_.stiffness[k]);
      h.dt = dt;
      h.delta_range = cfg_.delta_range;
      h.cb_lo = cfg_.compliance_lo;
      h.cb_hi = cfg_.compliance_hi;
      h.gamma1 = Vec4(0.0, 0.0, cfg_.Gamma1[k], cfg_.Gamma1[k]);
      h.adaptive = cfg_.farc;
      h.rate = cfg_.farc ? h.gamma1 : Vec4::Zero();
      Observer &o = obs_[k];
      o = Observer();
      o.transition = cfg_.transition;
      o.input_gain = cfg_.input_gain;
      o.slope_gain = cfg_.slope_gain;
    }
    middle_.initialise();
    for (auto &l : l1_) {
      l = low_template_;
      l.dt = dt;
      l.alpha = std::exp(-cfg_.derivative_bandwidth * dt);  // ForceTrackingController.alpha
    }
    const WTaskModel &tm = evaluate(m, mode_);
    const Vec2 Xb = tm.X.head<2>(), dXb = tm.dX.head<2>();
    high_[0].initialise(m.force_back, Xb, &dXb);
    // the observer one period back on the measured motion (below); first on it
    obs_[0].reset(Xb);
    obs_[0].set_rate(dXb);
    x_m << Xb, 0.0, 0.0;
    start_foot(m, tm);
    if (mode_ != kDouble) {
      obs_[1].reset(tm.X.tail<2>());
      obs_[1].set_rate(tm.dX.tail<2>());
    }
    leading_ = front_foot(tm);
    ds_start_ = mode_ == kDouble ? m.t : -std::numeric_limits<double>::infinity();
    share_start_ = mode_ == kDouble ? measured_share(m) : 0.0;
    transitions = 0;
    // a bumpless start: from the torques the measured pressures give
    t_switch_ = m.t;
    tau_from_ = pressure_torques(m.q, m.p1, m.p2);
    const Vec4 tau = torques(m, tm, false);
    tau_ = tau;
    shift_back(obs_[0], Xb, dXb);
    if (mode_ != kDouble) shift_back(obs_[1], tm.X.tail<2>(), tm.dX.tail<2>());
    for (int leg = 0; leg < 2; ++leg)
      l1_[leg].initialise(tau.segment<2>(2 * leg), leg_angles(m.q, leg));
    record(tau, Vec4::Zero(), Vec4::Zero(), Vec4::Zero());
  }

  // WalkingARC.step: valve commands u (4, V) from one measurement
  Vec4 step(const WalkMeasurement &m) {
    const int mode = phase_.update(m.foot_force);
    const WTaskModel &tm = evaluate(m, mode);
    if (mode != mode_) switch_to(m, mode, tm);
    const Vec2 xb = high_[0].step(m.force_back);
    x_m.head<2>() = xb;
    const int swing = swing_of(mode_);
    if (swing >= 0) {
      const Vec2 xf = high_[1].step(m.force_foot[swing]);
      x_m.tail<2>() = xf;
      Vec2 a, b, c;
      obs_[1].update(xf, a, b, c);
    }
    {
      Vec2 a, b, c;
      obs_[0].update(xb, a, b, c);
    }
    Vec4 tau = torques(m, tm, true);
    const double T = cfg_.blend_time;
    const double r = T <= 0.0 ? 1.0 : std::min(1.0, (m.t - t_switch_) / T);
    const double alpha = r * r * (3.0 - 2.0 * r);  // smoothstep
    if (alpha < 1.0) tau = alpha * tau + (1.0 - alpha) * tau_from_;
    tau_ = tau;
    Vec4 u;
    for (int leg = 0; leg < 2; ++leg) {
      const int j = 3 + 3 * leg;
      const Vec3 qa = leg_angles(m.q, leg);
      const Vec3 dqa(m.v[j + 2], m.v[j + 1], m.v[j]);
      u.segment<2>(2 * leg) = l1_[leg].step(tau.segment<2>(2 * leg), qa, dqa,
                                            m.p1.segment<2>(2 * leg), m.p2.segment<2>(2 * leg));
    }
    Vec4 uc, fld;
    for (int leg = 0; leg < 2; ++leg) {
      uc.segment<2>(2 * leg) = l1_[leg].u_cmd;
      fld.segment<2>(2 * leg) = l1_[leg].F_Ld;
    }
    record(tau, uc, fld, middle_.z2);
    return u;
  }

  // WalkingL1.moment_arms: dl/dq (4, m/rad) of each cylinder at q (the legs' L1 are built
  // from one template: the same cylinders)
  Vec4 moment_arms(const Vec9 &q) const {
    Vec4 out;
    for (int leg = 0; leg < 2; ++leg) {
      const Vec3 qa = leg_angles(q, leg);
      for (int i = 0; i < 2; ++i)
        out[2 * leg + i] = low_template_.cyl[static_cast<size_t>(i)].moment_arm(qa[i + 1]);
    }
    return out;
  }
  // WalkingL1.pressure_torques: h_i(q) (A_1 P_1 - A_2 P_2) (4, N m)
  Vec4 pressure_torques(const Vec9 &q, const Vec4 &p1, const Vec4 &p2) const {
    Vec4 force;
    for (int k = 0; k < 4; ++k) {
      const Cylinder &c = low_template_.cyl[static_cast<size_t>(k % 2)];  // both legs' L1 alike
      force[k] = c.A1 * p1[k] - c.A2 * p2[k];
    }
    return moment_arms(q).cwiseProduct(force);
  }
  // WalkingARC._available: tau_avail = |h_i(q)| A_1 (P_s - P_t)
  Vec4 available(const Vec9 &q) const { return moment_arms(q).cwiseAbs() * cfg_.force_max; }

  // the task model of a mode at the measurement (the plant's terms when they are this model's)
  const WTaskModel &evaluate(const WalkMeasurement &m, int mode) {
    tasks_.evaluate(m.q, m.v, mode, cfg_.middle == 1, m.terms, tm_);
    return tm_;
  }

 private:
  WalkingARCConfig cfg_;
  WalkingTaskModelN tasks_;
  Low low_template_;
  std::array<Low, 2> l1_;
  PhaseEstimatorN phase_;
  HighLevel high_[2];  // back, swing foot
  Observer obs_[2];
  TaskLevelN middle_;
  WTaskModel tm_;
  int mode_ = kDouble, leading_ = 0;
  double ds_start_ = 0.0, share_start_ = 0.0, t_switch_ = 0.0;
  Vec4 tau_from_ = Vec4::Zero(), tau_ = Vec4::Zero();
  double share_ = 0.0, internal_ = 0.0;
  bool share_nan_ = true;
  Vec2 friction_ = Vec2::Zero();  // the asked and kept friction ratio (single support)

  static Vec3 leg_angles(const Vec9 &q, int leg) {
    const int j = 3 + 3 * leg;
    return Vec3(q[j + 2], q[j + 1], q[j]);  // [ankle, knee, hip]
  }

  // _front_foot: the foot whose sole is ahead (larger x)
  int front_foot(const WTaskModel &tm) const {
    const double xl = tasks_.frame_pose(tm.q, F_LSOLE)[0];
    const double xr = tasks_.frame_pose(tm.q, F_RSOLE)[0];
    return xl > xr ? 0 : 1;
  }

  void shift_back(Observer &o, const Vec2 &x, const Vec2 &dx) const {
    const Vec2 x0 = x - dx * cfg_.dt;
    o.reset(x0);
    o.set_rate(dx);
  }

  // _start_foot: the swing foot's loop at the measured ankle point and rate
  void start_foot(const WalkMeasurement &m, const WTaskModel &tm) {
    const int swing = swing_of(mode_);
    if (swing < 0) return;
    const Vec2 xf = tm.X.tail<2>(), dxf = tm.dX.tail<2>();
    high_[1].initialise(m.force_foot[swing], xf, &dxf);
    shift_back(obs_[1], xf, dxf);
    middle_.start_foot();
    x_m.tail<2>() = xf;
  }

  // _switch
  void switch_to(const WalkMeasurement &m, int mode, const WTaskModel &tm) {
    const int previous = mode_;
    mode_ = mode;
    ++transitions;
    t_switch_ = m.t;
    tau_from_ = tau_;
    if (mode == kDouble) {
      ds_start_ = m.t;
      const int landed = swing_of(previous);
      leading_ = landed >= 0 ? landed : front_foot(tm);
      share_start_ = measured_share(m);
    } else {
      start_foot(m, tm);
    }
  }

  // _measured_share: the leading foot's share of the measured normal forces
  double measured_share(const WalkMeasurement &m) const {
    const double fl = std::max(m.foot_force[0], 0.0), fr = std::max(m.foot_force[1], 0.0);
    const double total = fl + fr;
    const double lead = leading_ == 0 ? fl : fr;
    return total > 0.0 ? lead / total : 0.0;
  }

  // _torques
  Vec4 torques(const WalkMeasurement &m, const WTaskModel &tm, bool commit) {
    Vec4 xh, dxh, ddxh;
    xh << obs_[0].state.row(0).transpose(), obs_[1].state.row(0).transpose();
    dxh << obs_[0].state.row(1).transpose(), obs_[1].state.row(1).transpose();
    ddxh << obs_[0].state.row(2).transpose(), obs_[1].state.row(2).transpose();
    friction_ = Vec2::Zero();
    const TaskV F_c = middle_.force(tm, xh, dxh, ddxh, commit);
    if (tm.n == 4) {
      share_nan_ = true;
      internal_ = 0.0;
      Vec4 F4 = F_c;
      if (cfg_.friction_limit > 0.0) {  // within the stance sole's friction cone
        const int swing = swing_of(mode_);
        Vec4 Fi;
        Fi << m.force_back, m.force_foot[swing];
        const WFrictionLimit lim =
            friction_compatible_force(tm, F4, Fi, cfg_.friction_limit, cfg_.normal_min);
        F4 = lim.force;
        friction_ = Vec2(lim.ratio_asked, lim.ratio);
      }
      const Mat4 B = tm.B;
      return Eigen::PartialPivLU<Mat4>(B).solve(F4);
    }
    const double T = cfg_.double_support_time;
    const double ramp = std::min(1.0, std::max(0.0, (m.t - ds_start_) / T));
    const double top = std::max(cfg_.share_max, share_start_);
    const double share = share_start_ + (top - share_start_) * ramp;
    const WAllocation a = allocate_double_support(tm, Vec2(F_c), ddxh.head<2>(), share, leading_,
                                                  available(m.q));
    share_ = a.share;
    share_nan_ = false;
    internal_ = a.internal_force;
    return a.torques;
  }

  void record(const Vec4 &tau, const Vec4 &uc, const Vec4 &fld, const Vec4 &e2) {
    mode_estimate = static_cast<double>(mode_);
    tau_d = tau;
    u_cmd = uc;
    F_Ld = fld;
    z2 = e2;
    weight_share = share_nan_ ? 0.0 : share_;
    internal_force = internal_;
    friction_ratio = friction_;
  }
};

}  // namespace exodyn
