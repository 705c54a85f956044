// exodyn native backend: the walking plant's baseline controller set walk-pd (arc/walk_pd.py
// WalkPD, docs/design.md §10.3), the same operations in the same order as the Python reference.
//
//   tau_d = tau_g(q, contact) + K_p (q_h - q) + K_d (dq_h/dt - dq/dt)     (knee and hip, 4)
//
// q_h by inverse kinematics (a leg on the ground from the human's back to the exoskeleton's
// sole, a leg in the air from the exoskeleton's back to the human's sole, landing_depth below
// the ground once the human's foot has landed); dq_h/dt the gait's analytic joint rates. The
// support's balance A tau = b: A = N^T S, N a basis of the left null space of J_c^T (from
// J_c^T by column-pivoted QR, rank at 1e-10 of the largest pivot; numpy.linalg.svd in the
// reference), b = N^T (M a_h + h + B v) with a_h the minimum-norm least-squares accelerations
// of the human's back and swing sole (a complete orthogonal decomposition, numpy.linalg.lstsq's
// SVD in the reference), or b = N^T g(q) at rest. tau_g = A^+ b and the
// PD's least-norm equivalent A^+ A tau_pd (A^+ by SVD with numpy.linalg.pinv's cutoff 1e-15).
// The result does not depend on the null-space basis: for N' = N Q (Q orthogonal)
// (Q^T A)^+ Q^T = A^+. A contact change blends the previous contact's allocation into the new
// one over transfer_time. The two legs' L1 (low_level.hpp) give the valve commands.

#pragma once

#include "low_level.hpp"
#include "walking_measurement.hpp"
#include "walking_model.hpp"

#include <Eigen/QR>
#include <Eigen/SVD>
#include <pinocchio/algorithm/rnea.hpp>

#include <limits>

namespace exodyn {

// WalkPDGains and the geometry the controller reads (SI units)
struct WalkPDConfig {
  Vec4 kp = Vec4::Zero(), kd = Vec4::Zero();  // cylinder order: left knee, left hip, ...
  double contact_threshold = 5.0, transfer_time = 0.06, feedforward = 1.0, landing_depth = 0.01;
  // the controller's model (WalkingGeometry): back to hip, hip to knee, knee to ankle, ankle
  // above the sole (m)
  double back_length = 0.3, thigh_length = 0.43, shank_length = 0.43, ankle_height = 0.08;
  // the gait's own segment lengths (GaitParams.shank_length, thigh_length) for its joint rates
  double gait_shank = 0.43, gait_thigh = 0.43;
  double valve_limit = 10.0;  // the nominal valves' u_max (V): the loop's saturation
  double derivative_bandwidth = 500.0;  // L1's filter of dF_Ld/dt (rad/s)
};

class WalkPDN {
 public:
  // feet as a bit set: 1 left, 2 right (a tuple of arc/walk_pd.py, left first)
  static constexpr int kLeft = 1, kRight = 2, kBoth = 3;

  WalkPDN(const std::string &urdf, double payload_mass, double gravity, const Vec9 &damping,
          const WalkingGaitParams &gait, const WalkPDConfig &c, const Low &low)
      : cfg_(c), gait_(gait), damping_(damping), low_template_(low) {
    model_.build(urdf, payload_mass, gravity);
  }

  Vec4 tau_g = Vec4::Zero(), tau_d = Vec4::Zero(), F_Ld = Vec4::Zero(), u_cmd = Vec4::Zero();
  double mode_estimate = 0.0;

  const WalkPDConfig &config() const { return cfg_; }
  const WalkingModelN &model() const { return model_; }

  // WalkPD.initialise: fresh L1 and contact states for a run sampled at dt (s)
  void initialise(const WalkMeasurement &m, double dt) {
    feet_ = -1;
    previous_ = -1;
    switched_ = -std::numeric_limits<double>::infinity();
    for (auto &l : l1_) {
      l = low_template_;
      l.dt = dt;
      l.alpha = std::exp(-cfg_.derivative_bandwidth * dt);  // ForceTrackingController.alpha
    }
    const Vec4 tau = desired_torques(m);
    for (int leg = 0; leg < 2; ++leg)
      l1_[leg].initialise(tau.segment<2>(2 * leg), leg_angles(m.q, leg));
  }

  // WalkPD.step: valve commands u (4, V) from one measurement
  Vec4 step(const WalkMeasurement &m) {
    const Vec4 tau = desired_torques(m);
    Vec4 u;
    for (int leg = 0; leg < 2; ++leg) {
      const int j = 3 + 3 * leg;
      const Vec3 qa = leg_angles(m.q, leg);
      const Vec3 dqa(m.v[j + 2], m.v[j + 1], m.v[j]);
      const Vec2 ul = l1_[leg].step(tau.segment<2>(2 * leg), qa, dqa, m.p1.segment<2>(2 * leg),
                                    m.p2.segment<2>(2 * leg));
      u.segment<2>(2 * leg) = ul;
      u_cmd.segment<2>(2 * leg) = l1_[leg].u_cmd;
      F_Ld.segment<2>(2 * leg) = l1_[leg].F_Ld;
    }
    tau_d = tau;
    return u;
  }

  // WalkPD.contact: the feet above contact_threshold or on the ground in the gait's schedule
  int contact(const WalkMeasurement &m) const {
    const GaitSampleN &g = gait_at(m.t);
    int feet = 0;
    for (int f = 0; f < 2; ++f)
      if (m.foot_force[f] > cfg_.contact_threshold || g.on_ground[f]) feet |= (1 << f);
    return feet ? feet : kBoth;
  }

  // WalkPD.targets: the human's knee and hip angles (cylinder order) seen from the exoskeleton;
  // the soles' poses from the terms at m.q (the forward kinematics of q: the same numbers as
  // WalkingModel.frame_pose)
  Vec4 targets(const WalkMeasurement &m, int feet, const WTerms &T) const {
    const GaitSampleN &g = gait_at(m.t);
    Vec4 out;
    for (int leg = 0; leg < 2; ++leg) {
      Vec3 back, sole;
      if (feet & (1 << leg)) {
        back = g.back.row(0).transpose();
        sole = T.pose[F_LSOLE + leg];
      } else {
        back = m.q.head<3>();
        sole = g.sole[leg].row(0).transpose();
        if (g.on_ground[leg]) sole[1] -= cfg_.landing_depth;  // reach for the ground
      }
      double hip, knee, ankle;
      leg_inverse_kinematics(back, sole, leg, hip, knee, ankle);
      out[2 * leg] = knee;
      out[2 * leg + 1] = hip;
    }
    return out;
  }

  // The support's balance A tau = b: A is (9 - rank) x 4, b (9 - rank); at most 9 rows (4 in
  // single support, 2 in double support), on the stack.
  using SupportA = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 9, 4>;
  using SupportB = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 9, 1>;

  // WalkPD.support: (A, b) of the support's balance A tau = b (dynamic: the feedforward of
  // the human's motion; else at rest, b = N^T g(q))
  void support(const WalkMeasurement &m, int feet, bool dynamic, SupportA &A,
               SupportB &b) const {
    support(m, feet, dynamic, terms_at(m, dynamic), A, b);
  }

  // the same with the terms at (q, v) (v = 0 when not dynamic) given
  void support(const WalkMeasurement &m, int feet, bool dynamic, const WTerms &T, SupportA &A,
               SupportB &b) const {
    using Rows = Eigen::Matrix<double, Eigen::Dynamic, 9, 0, 7, 9>;
    using RowsT = Eigen::Matrix<double, 9, Eigen::Dynamic, 0, 9, 7>;
    using RowVec7 = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 7, 1>;
    const GaitSampleN &g = gait_at(m.t);
    const bool single = feet != kBoth;
    const int n_feet = single ? 1 : 2;
    const int rows = 3 * n_feet + 1 + (single ? 1 : 0);
    Rows Jc(rows, 9);
    RowVec7 refs(rows);
    int r = 0;
    for (int f = 0; f < 2; ++f) {
      if (!(feet & (1 << f))) continue;
      Jc.middleRows<3>(r) = T.J[F_LSOLE + f];
      refs.segment<3>(r) = -T.drift[F_LSOLE + f];
      r += 3;
    }
    Jc.row(r).setZero();
    Jc(r, 2) = 1.0;  // the wearer holds the back angle (the root's rotation rate)
    refs[r] = g.back(2, 2);
    ++r;
    int swing = -1;
    if (single) {
      swing = (feet == kLeft) ? 1 : 0;
      Jc.row(r) = T.J[F_LSOLE + swing].row(2);
      refs[r] = g.sole[swing](2, 2) - T.drift[F_LSOLE + swing][2];
      ++r;
    }
    // left null space of J_c^T: N^T J_c^T = 0, the last 9 - rank columns of Q in the
    // column-pivoted QR J_c^T P = Q R (rank at 1e-10 of the largest pivot; the reference
    // takes the right singular vectors: another basis of the same space, the same result)
    Eigen::ColPivHouseholderQR<RowsT> qr(RowsT(Jc.transpose()));
    qr.setThreshold(1e-10);
    const int rank = static_cast<int>(qr.rank());
    const int n = 9 - rank;
    Mat9 Q = qr.householderQ();
    const auto N = Q.rightCols(n);
    A.resize(n, 4);
    for (int k = 0; k < 4; ++k) A.col(k) = N.row(3 + kCylJoint[k]).transpose();  // N^T S
    if (!dynamic) {
      const Vec10 q = walking_configuration(m.q);
      pinocchio::computeGeneralizedGravity(model_.model, model_.data, q);
      b = N.transpose() * Vec9(model_.data.g);
      return;
    }
    // the human's accelerations as tasks: the back point and the swing sole (x, y)
    const int n_tasks = single ? 4 : 2;
    Tasks K(rows + n_tasks, 9);
    TaskVec rhs(rows + n_tasks);
    K.topRows(rows) = Jc;
    rhs.head(rows) = refs;
    K.middleRows<2>(rows) = T.J[F_BACK].topRows<2>();
    rhs.segment<2>(rows) = g.back.row(2).head<2>().transpose() - T.drift[F_BACK].head<2>();
    if (single) {
      K.middleRows<2>(rows + 2) = T.J[F_LSOLE + swing].topRows<2>();
      rhs.segment<2>(rows + 2) =
          g.sole[swing].row(2).head<2>().transpose() - T.drift[F_LSOLE + swing].head<2>();
    }
    const Vec9 a_h = lstsq(K, rhs);
    const Vec9 v = walking_velocity(walking_configuration(m.q), m.v);
    const Vec9 force = T.M * a_h + T.h + damping_.cwiseProduct(v);
    b = N.transpose() * force;
  }

 private:
  // the q indices of each cylinder's joint less 3 (left knee, left hip, right knee, right hip)
  static constexpr int kCylJoint[4] = {1, 0, 4, 3};
  WalkPDConfig cfg_;
  WalkingModelN model_;
  WalkingGait gait_;
  Vec9 damping_;
  Low low_template_;
  std::array<Low, 2> l1_;
  int feet_ = -1, previous_ = -1;
  double switched_ = 0.0;
  // the gait sampled at g_t_ (contact, targets, support and the joint rates read the same t)
  mutable GaitSampleN g_;
  mutable bool g_valid_ = false;
  mutable double g_t_ = 0.0;
  // the model's terms at (q_, v_), one cache for v = velocity (dynamic) and one for v = 0
  struct TermsCache {
    bool valid = false;
    Vec10 q = Vec10::Zero();
    Vec9 v = Vec9::Zero();
    WTerms T;
  };
  mutable TermsCache cache_[2];

  const GaitSampleN &gait_at(double t) const {
    if (!(g_valid_ && t == g_t_)) {
      gait_.sample(t, g_);
      g_t_ = t;
      g_valid_ = true;
    }
    return g_;
  }

  // the terms at (q, v) of m (v = 0 unless dynamic): the measurement's when it holds them
  // (dynamic only: they are at the measured v), else computed once per (q, v)
  const WTerms &terms_at(const WalkMeasurement &m, bool dynamic) const {
    if (dynamic && m.terms) return *m.terms;
    const Vec10 q = walking_configuration(m.q);
    const Vec9 v = dynamic ? walking_velocity(q, m.v) : Vec9::Zero();
    TermsCache &c = cache_[dynamic ? 1 : 0];
    if (!(c.valid && c.q == q && c.v == v)) {
      model_.terms(q, v, c.T);
      c.q = q;
      c.v = v;
      c.valid = true;
    }
    return c.T;
  }

  static Vec3 leg_angles(const Vec9 &q, int leg) {
    const int j = 3 + 3 * leg;
    return Vec3(q[j + 2], q[j + 1], q[j]);  // [ankle, knee, hip]
  }

  // the task rows of support (at most 9 x 9) and their right-hand side
  using Tasks = Eigen::Matrix<double, Eigen::Dynamic, 9, 0, 9, 9>;
  using TaskVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 9, 1>;

  // numpy.linalg.lstsq(K, r, rcond=None): the minimum-norm least-squares solution (here by a
  // complete orthogonal decomposition, rank at eps * max(rows, cols) of the largest pivot;
  // the reference's SVD gives the same minimum-norm solution)
  static Vec9 lstsq(const Tasks &K, const TaskVec &r) {
    Eigen::CompleteOrthogonalDecomposition<Tasks> cod(K);
    cod.setThreshold(std::numeric_limits<double>::epsilon() *
                     static_cast<double>(std::max(K.rows(), K.cols())));
    return cod.solve(r);
  }

  // numpy.linalg.pinv(A) (singular values below 1e-15 of the largest dropped): 4 x rows
  using Pinv = Eigen::Matrix<double, 4, Eigen::Dynamic, 0, 4, 9>;
  static Pinv pinv(const SupportA &A) {
    Eigen::JacobiSVD<SupportA> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
    const auto &s = svd.singularValues();
    Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4, 1> inv =
        Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4, 1>::Zero(s.size());
    for (int i = 0; i < s.size(); ++i)
      if (s[i] > 1e-15 * s[0]) inv[i] = 1.0 / s[i];
    return svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose();
  }

  // WalkingModel.leg_inverse_kinematics: [hip, knee, ankle] (rad), knee branch q2 > 0
  void leg_inverse_kinematics(const Vec3 &b, const Vec3 &s, int leg, double &hip, double &knee,
                              double &ankle) const {
    const double ha = cfg_.ankle_height, lb = cfg_.back_length;
    const double ax = s[0] - ha * std::sin(s[2]);
    const double ay = s[1] + ha * std::cos(s[2]);
    const double hx = b[0] + lb * std::cos(b[2]) - ax;
    const double hy = b[1] + lb * std::sin(b[2]) - ay;
    const double l1 = cfg_.shank_length, l2 = cfg_.thigh_length;
    const double r2 = hx * hx + hy * hy;
    const double r = std::sqrt(r2);
    const double reach_min = std::abs(l1 - l2), reach_max = l1 + l2;
    if (r > reach_max * (1.0 + 1e-12) || r < reach_min * (1.0 - 1e-12))
      throw KinematicsFailure(std::string(kFeetPD[leg]) + " leg: back pose (" +
                              fmt("%.6f", b[0]) + ", " + fmt("%.6f", b[1]) + ", " +
                              fmt("%.6f", b[2]) + ") with sole pose (" + fmt("%.6f", s[0]) +
                              ", " + fmt("%.6f", s[1]) + ", " + fmt("%.6f", s[2]) +
                              ") is unreachable: the hip would be " + fmt("%.6f", r) +
                              " m from the ankle, reach is [" + fmt("%.6f", reach_min) + ", " +
                              fmt("%.6f", reach_max) + "] m");
    const double c2 = std::min(1.0, std::max(-1.0, (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)));
    const double q2 = std::acos(c2);
    const double q1 = std::atan2(hy, hx) - std::atan2(l2 * std::sin(q2), l1 + l2 * c2);
    const double q3 = b[2] + kPi - q1 - q2;
    hip = wrap_angle(q3);
    knee = q2;
    ankle = wrap_angle(q1 - s[2]);
  }
  static constexpr const char *kFeetPD[2] = {"left", "right"};

  // Gait.joint_rates(t): per foot d/dt [hip q3, knee q2, ankle q1] (rad/s), from D = H - A,
  // dD/dt = l1 E e1 dth1 + l2 E e2 dth2 (a 2x2 solve, LU with partial pivoting)
  void joint_rates(double t, Vec3 rates[2]) const {
    const GaitSampleN &g = gait_at(t);
    const double lb = gait_.params().back_length;
    const double th = g.back(0, 2), dth = g.back(1, 2);
    const double c[2] = {std::cos(th), std::sin(th)};
    const double e[2] = {-c[1], c[0]};
    double hip0[2], hip1[2];
    for (int i = 0; i < 2; ++i) {
      hip0[i] = g.back(0, i) + lb * c[i];
      hip1[i] = g.back(1, i) + lb * dth * e[i];
    }
    const double l1 = cfg_.gait_shank, l2 = cfg_.gait_thigh;
    for (int f = 0; f < 2; ++f) {
      const auto &ankle = g.ankle[f];
      const double dx = hip0[0] - ankle(0, 0), dy = hip0[1] - ankle(0, 1);
      const double d = std::hypot(dx, dy);
      if (d > l1 + l2 || d < std::abs(l1 - l2))
        throw KinematicsFailure("t = " + fmt("%.4f", t) + " s, " + kFeetPD[f] +
                                " leg: the gait is out of reach (hip-ankle distance " +
                                fmt("%.4f", d) + " m)");
      const double cc = (d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
      const double q2 = std::acos(std::min(1.0, std::max(-1.0, cc)));
      const double th1 = std::atan2(dy, dx) - std::atan2(l2 * std::sin(q2), l1 + l2 * std::cos(q2));
      const double th2 = th1 + q2;
      Mat2 mm;
      mm << -l1 * std::sin(th1), -l2 * std::sin(th2), l1 * std::cos(th1), l2 * std::cos(th2);
      const Vec2 rhs(hip1[0] - ankle(1, 0), hip1[1] - ankle(1, 1));
      const Vec2 sol = Eigen::PartialPivLU<Mat2>(mm).solve(rhs);
      const double dth1 = sol[0], dth2 = sol[1];
      const double dphi = g.sole[f](1, 2);
      rates[f] = Vec3(g.back(1, 2) - dth2, dth2 - dth1, dth1 - dphi);
    }
  }

  // WalkPD._allocation: (tau_g, tau_g + the PD's least-norm equivalent) under the contact
  void allocation(const WalkMeasurement &m, int feet, const Vec4 &tau_pd, Vec4 &tg,
                  Vec4 &tau) const {
    const double share = cfg_.feedforward;
    SupportA A;
    SupportB b;
    support(m, feet, share > 0.0, A, b);
    if (0.0 < share && share < 1.0) {
      SupportA A0;
      SupportB b0;
      support(m, feet, false, A0, b0);
      b = share * b + (1.0 - share) * b0;
    }
    const Pinv P = pinv(A);
    tg = P * b;
    tau = tg + P * (A * tau_pd);
  }

  // WalkPD._desired_torques
  Vec4 desired_torques(const WalkMeasurement &m) {
    Vec3 rate[2];
    joint_rates(m.t, rate);
    const Vec4 dq_h(rate[0][1], rate[0][0], rate[1][1], rate[1][0]);
    Vec4 q, dq;
    for (int k = 0; k < 4; ++k) {
      q[k] = m.q[3 + kCylJoint[k]];
      dq[k] = m.v[3 + kCylJoint[k]];
    }
    const int feet = contact(m);
    const Vec4 q_h = targets(m, feet, terms_at(m, cfg_.feedforward > 0.0));
    if (feet != feet_) {
      previous_ = feet_;
      feet_ = feet;
      switched_ = m.t;
    }
    const Vec4 tau_pd = cfg_.kp.cwiseProduct(q_h - q) + cfg_.kd.cwiseProduct(dq_h - dq);
    Vec4 tg, tau;
    allocation(m, feet, tau_pd, tg, tau);
    // a contact change passes from the previous contact's allocation to the new one linearly
    // over transfer_time (no step in the desired torques)
    const double T = cfg_.transfer_time;
    const double alpha = T <= 0.0 ? 1.0 : std::min(1.0, (m.t - switched_) / T);
    if (alpha < 1.0 && previous_ >= 0) {
      Vec4 g_prev, tau_prev;
      allocation(m, previous_, tau_pd, g_prev, tau_prev);
      tg = alpha * tg + (1.0 - alpha) * g_prev;
      tau = alpha * tau + (1.0 - alpha) * tau_prev;
    }
    tau_g = tg;
    mode_estimate = feet == kBoth ? 0.0 : (feet == kLeft ? 1.0 : 2.0);
    return tau;
  }
};

}  // namespace exodyn
