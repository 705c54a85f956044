// exodyn native backend: the walking sets' task model per phase and the double support's
// torque allocation (arc/walking/task_model.py, arc/walking/allocation.py; docs/design.md
// §10.3), the same operations in the same order as the Python reference.
//
//   K = [J_c; J_x] (9 x 9), M_X = [K^-T M K^-1]_xx, B_X = [K^-T S]_x,
//   n_X = [K^-T (M a_0 + h + B v)]_x, a_0 = -K^-1 [dJ_c v; dJ_x v];
//   single support: X = [x_b, y_b, x_f, y_f] (n = 4, m = 5 constraint rows); double support:
//   X = [x_b, y_b] (n = 2, m = 7). C2's regressor: the task rows of K^-T Y_pin(q, v, a_r) for
//   the back body's [m, m c_x, m c_y, I_zz] (Pinocchio's computeJointTorqueRegressor).
//   Allocation: tau = W A^T (A W A^T)^-1 b, W = diag(tau_avail^2), A = [B_X; share rows].
// Fixed-capacity Eigen types: no heap allocation per control period.

#pragma once

#include "failure.hpp"
#include "walking_measurement.hpp"
#include "walking_model.hpp"

#include <Eigen/LU>
#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <cmath>
#include <string>

namespace exodyn {

using Mat4 = Eigen::Matrix4d;
// at most 4 task rows, 7 constraint rows
using TaskV = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4, 1>;
using TaskM = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>;
using ConV = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 7, 1>;
using ConM = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 7, 4>;
using TaskRegressor = Eigen::Matrix<double, Eigen::Dynamic, 4, 0, 4, 4>;

// the walking modes (exodyn.walking.constraints DOUBLE, LEFT, RIGHT)
constexpr int kDouble = 0, kLeftSupport = 1, kRightSupport = 2;
// the swing foot of a mode: -1 (double support), 0 left, 1 right
inline int swing_of(int mode) { return mode == kDouble ? -1 : (mode == kLeftSupport ? 1 : 0); }


// TaskModel (arc/walking/task_model.py): the leading n rows / m_c rows of each block are used
struct WTaskModel {
  int mode = 0, n = 2, m_c = 7;
  TaskV X, dX, rest, gravity;
  TaskM M;
  Eigen::Matrix<double, Eigen::Dynamic, 4, 0, 4, 4> B;
  ConV constraint_rest;
  ConM constraint_M_x;
  Eigen::Matrix<double, Eigen::Dynamic, 4, 0, 7, 4> constraint_B;
  Mat9 Kinv;
  Vec9 a0;
  Vec10 q;
  Vec9 v;
  bool has_gravity = false;
  // the constraint rows' indices of a foot's tangential (x) and normal (y) force (double
  // support: left_x 0, left_y 1, right_x 3, right_y 4)
  static int row_x(int foot) { return 3 * foot; }
  static int row_y(int foot) { return 3 * foot + 1; }
};

// WalkingTaskModel (arc/walking/task_model.py) on the controller's own model
class WalkingTaskModelN {
 public:
  // v index of each cylinder's joint (left knee 4, left hip 3, right knee 7, right hip 6)
  static constexpr int kCylinderV[4] = {4, 3, 7, 6};
  static constexpr double kConditionLimit = 1e9;

  WalkingTaskModelN(const std::string &urdf, double payload_mass, double gravity,
                    const Vec9 &damping)
      : damping_(damping) {
    model_.build(urdf, payload_mass, gravity);
    const auto p = model_.model.inertias[1].toDynamicParameters();
    beta_nominal = Vec4(p[0], p[1], p[2], p[9]);
  }

  Vec4 beta_nominal = Vec4::Zero();
  const WalkingModelN &model() const { return model_; }

  // WalkingTaskModel.evaluate at the measured world coordinates q9 and rates v9; `terms`:
  // the model's terms at (q, v) when the caller holds them (the same numbers), else null
  void evaluate(const Vec9 &q9, const Vec9 &v9, int mode, bool gravity, const WTerms *terms,
                WTaskModel &tm) const {
    tm.q = walking_configuration(q9);
    tm.v = walking_velocity(tm.q, v9);
    if (!terms) {
      model_.terms(tm.q, tm.v, T_);
      terms = &T_;
    }
    const WTerms &t = *terms;
    const int swing = swing_of(mode);
    Mat9 K;
    Vec9 drift;
    int r = 0;
    auto put = [&](int frame, int row) {
      K.row(r) = t.J[frame].row(row);
      drift[r] = t.drift[frame][row];
      ++r;
    };
    for (int f = 0; f < 2; ++f) {
      if (f == swing) continue;
      for (int i = 0; i < 3; ++i) put(F_LSOLE + f, i);
    }
    put(F_BACK, 2);
    if (swing >= 0) put(F_LSOLE + swing, 2);
    const int m_c = r;
    const int n = 9 - m_c;
    put(F_BACK, 0);
    put(F_BACK, 1);
    if (swing >= 0) {
      put(F_LANKLE + swing, 0);
      put(F_LANKLE + swing, 1);
    }
    tm.mode = mode;
    tm.n = n;
    tm.m_c = m_c;
    const Mat9 Kinv = Eigen::PartialPivLU<Mat9>(K).inverse();
    // 1-norm condition number ||K||_1 ||K^-1||_1 (numpy.linalg.norm(., 1): the largest
    // column sum of magnitudes)
    const double cond = K.cwiseAbs().colwise().sum().maxCoeff() *
                        Kinv.cwiseAbs().colwise().sum().maxCoeff();
    if (!Kinv.allFinite() || !(cond <= kConditionLimit)) {
      std::string qs;
      for (int i = 0; i < 9; ++i) qs += (i ? ", " : "") + fmt("%.4f", q9[i]);
      throw KinematicsFailure("the task model of mode " + std::to_string(mode) +
                              " is singular at q = [" + qs + "] (a straight knee?)");
    }
    tm.Kinv = Kinv;
    const Mat9 KT = Kinv.transpose();
    tm.a0 = -Kinv * drift;
    const Vec9 damping = damping_.cwiseProduct(tm.v);
    const Vec9 force = t.M * tm.a0 + t.h + damping;
    const Vec9 full = KT * force;
    const Mat9 KTM = KT * t.M;
    const Mat9 Lam = KTM * Kinv;
    tm.X.resize(n);
    tm.X.head<2>() = t.pose[F_BACK].head<2>();
    if (swing >= 0) tm.X.tail<2>() = t.pose[F_LANKLE + swing].head<2>();
    tm.dX = K.bottomRows(n) * tm.v;
    tm.M = Lam.bottomRightCorner(n, n);
    tm.rest = full.tail(n);
    tm.B.resize(n, 4);
    tm.constraint_B.resize(m_c, 4);
    for (int k = 0; k < 4; ++k) {  // K^-T S: S selects the cylinders' columns
      tm.B.col(k) = KT.col(kCylinderV[k]).tail(n);
      tm.constraint_B.col(k) = KT.col(kCylinderV[k]).head(m_c);
    }
    tm.constraint_rest = full.head(m_c);
    tm.constraint_M_x = Lam.topRightCorner(m_c, n);
    tm.has_gravity = gravity;
    if (gravity) {
      pinocchio::computeGeneralizedGravity(model_.model, model_.data, tm.q);
      const Vec9 g = model_.data.g;
      const Vec9 KTg = KT * g;
      tm.gravity = KTg.tail(n);
    } else {
      tm.gravity.resize(0);
    }
  }

  // WalkingTaskModel.regressor: (f0, Y) with M_X ddX_r + n_X = f0 + Y beta at ddX_r
  void regressor(const WTaskModel &tm, const TaskV &ddX_r, TaskV &f0, TaskRegressor &Y) const {
    const int n = tm.n;
    const Vec9 a_r = tm.a0 + tm.Kinv.rightCols(n) * ddX_r;
    pinocchio::computeJointTorqueRegressor(model_.model, model_.data, tm.q, tm.v, a_r);
    Eigen::Matrix<double, 9, 4> Yp;
    const auto &R = model_.data.jointTorqueRegressor;
    Yp.col(0) = R.col(0);
    Yp.col(1) = R.col(1);
    Yp.col(2) = R.col(2);
    Yp.col(3) = R.col(9);
    const Mat9 KT = tm.Kinv.transpose();
    const Eigen::Matrix<double, 9, 4> KTY = KT * Yp;
    Y = KTY.bottomRows(n);
    const TaskV total = tm.M * ddX_r + tm.rest;
    f0 = total - Y * beta_nominal;
  }

  // WalkingModel.frame_pose of a sole (F_LSOLE, F_RSOLE) at Pinocchio's q
  Vec3 frame_pose(const Vec10 &q, int frame) const { return model_.frame_pose(q, frame); }

 private:
  WalkingModelN model_;
  Vec9 damping_;
  mutable WTerms T_;
};

// Allocation (arc/walking/allocation.py)
struct WAllocation {
  Vec4 torques = Vec4::Zero();
  double share = 0.0, internal_force = 0.0;
  Vec2 normal = Vec2::Zero(), tangential = Vec2::Zero();  // per foot (left, right), N
};

// allocate_double_support with the friction row: the torques that give the back force F
// (2, N) with the leading foot (0 left, 1 right) carrying the share s of the normal and the
// tangential ground force, at the commanded task acceleration ddX (2, m/s^2); available:
// tau_avail (4, N m)
inline WAllocation allocate_double_support(const WTaskModel &tm, const Vec2 &F, const Vec2 &ddX,
                                           double share, int leading, const Vec4 &available) {
  if (tm.n != 2)
    throw std::runtime_error("model:the allocation is for double support (2 task rows), got " +
                             std::to_string(tm.n));
  const double s = std::min(std::max(share, 0.0), 1.0);  // np.clip
  const int trail = 1 - leading;
  const ConV lam0 = tm.constraint_rest + tm.constraint_M_x * ddX;
  Mat4 A;
  Vec4 b;
  A.topRows<2>() = tm.B;
  b.head<2>() = F;
  const int rows_y[2] = {WTaskModel::row_y(leading), WTaskModel::row_y(trail)};
  const int rows_x[2] = {WTaskModel::row_x(leading), WTaskModel::row_x(trail)};
  for (int k = 0; k < 2; ++k) {  // the weight share ("y"), then the friction share ("x")
    const int *rr = k == 0 ? rows_y : rows_x;
    // (1 - s) lambda_lead - s lambda_trail = 0, lambda = lambda_0 - B_c tau
    A.row(2 + k) = (1.0 - s) * tm.constraint_B.row(rr[0]) + (-s) * tm.constraint_B.row(rr[1]);
    b[2 + k] = (1.0 - s) * lam0[rr[0]] + (-s) * lam0[rr[1]];
  }
  // weighted_least_norm: x = W A^T (A W A^T)^-1 b
  const Vec4 w = available.cwiseProduct(available);
  if (!w.allFinite() || (w.array() <= 0.0).any())
    throw std::runtime_error("model:allocation weights must be finite and > 0, got [" +
                             fmt("%g", w[0]) + ", " + fmt("%g", w[1]) + ", " + fmt("%g", w[2]) +
                             ", " + fmt("%g", w[3]) + "]");
  const Mat4 AW = A * w.asDiagonal();
  const Mat4 G = AW * A.transpose();
  Eigen::PartialPivLU<Mat4> lu(G);
  const Vec4 y = lu.solve(b);
  if (!y.allFinite()) {
    const long rank = Eigen::FullPivLU<Mat4>(A).rank();
    throw std::runtime_error("model:the allocation's rows are dependent (rank " +
                             std::to_string(rank) + " of 4)");
  }
  WAllocation out;
  out.torques = AW.transpose() * y;
  const ConV lam = lam0 - tm.constraint_B * out.torques;
  for (int f = 0; f < 2; ++f) {
    out.normal[f] = lam[WTaskModel::row_y(f)];
    out.tangential[f] = lam[WTaskModel::row_x(f)];
  }
  out.share = s;
  out.internal_force = 0.5 * (out.tangential[leading] - out.tangential[trail]);
  return out;
}

}  // namespace exodyn
