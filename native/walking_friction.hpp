// arc/walking/friction.py: the single support's task force kept within the stance sole's
// friction cone (docs/walking_control.md "Friction-compatible single support").
//
// lambda(F_c) = lambda_0 + P F_c on the stance sole's rows (tangential, normal), with
// P = Lambda_cx M_X^-1 - B_c B_X^-1, lambda_0 = lambda_c0 + Lambda_cx M_X^-1 (F - n_X);
// the rows (+-e_t - mu e_n)^T lambda <= 0 and -e_n^T lambda <= -lambda_min; a violated F_c is
// projected onto the active rows in the metric ||dF||^2_{M_X}:
// F_c' = F_c - M_X^-1 A^T (A M_X^-1 A^T)^-1 (A F_c - b), the active set grown from the most
// violated row (at most three).

#pragma once

#include "walking_task_model.hpp"

#include <Eigen/LU>

#include <cmath>
#include <limits>

namespace exodyn {

struct WFrictionLimit {
  Vec4 force = Vec4::Zero();
  double ratio_asked = 0.0, ratio = 0.0, normal = 0.0;
  int active = 0;
};

inline double friction_ratio_of(const Vec2 &lam) {
  return lam[1] > 0.0 ? std::abs(lam[0]) / lam[1] : std::numeric_limits<double>::infinity();
}

// friction_compatible_force in single support (tm.n == 4): the stance sole's rows are the
// constraint rows 0 (x, tangential) and 1 (y, normal); `interaction`: F (back x, y, swing
// ankle x, y), N
inline WFrictionLimit friction_compatible_force(const WTaskModel &tm, const Vec4 &force,
                                                const Vec4 &interaction, double mu,
                                                double normal_min) {
  const Mat4 M = tm.M;
  const Mat4 B = tm.B;
  const Mat4 Minv = Eigen::PartialPivLU<Mat4>(M).inverse();
  const Mat4 Binv = Eigen::PartialPivLU<Mat4>(B).inverse();
  const Eigen::Matrix<double, 2, 4> Lcx = tm.constraint_M_x.topRows(2);
  const Eigen::Matrix<double, 2, 4> Bc = tm.constraint_B.topRows(2);
  const Eigen::Matrix<double, 2, 4> LM = Lcx * Minv;
  const Eigen::Matrix<double, 2, 4> P = LM - Bc * Binv;
  const Vec4 rest = tm.rest;
  const Vec2 lam0 = tm.constraint_rest.head(2) + LM * (interaction - rest);
  Eigen::Matrix<double, 3, 2> C;
  C << 1.0, -mu, -1.0, -mu, 0.0, -1.0;
  const Eigen::Vector3d d(0.0, 0.0, -normal_min);
  const Eigen::Matrix<double, 3, 4> A_all = C * P;
  const Eigen::Vector3d b_all = d - C * lam0;
  WFrictionLimit out;
  out.ratio_asked = friction_ratio_of(lam0 + P * force);
  int active[3];
  int n_active = 0;
  Vec4 F = force;
  for (int it = 0; it < 3; ++it) {
    int worst = -1;
    double worst_v = 0.0;
    for (int i = 0; i < 3; ++i) {
      bool is_active = false;
      for (int k = 0; k < n_active; ++k) is_active = is_active || active[k] == i;
      if (is_active) continue;
      const double v = A_all.row(i).dot(F) - b_all[i];
      if (A_all.row(i).dot(F) > b_all[i] + 1e-9 && (worst < 0 || v > worst_v)) {
        worst = i;
        worst_v = v;
      }
    }
    if (worst < 0) break;
    active[n_active++] = worst;
    Eigen::Matrix<double, Eigen::Dynamic, 4, 0, 3, 4> A(n_active, 4);
    Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 3, 1> b(n_active);
    for (int k = 0; k < n_active; ++k) {
      A.row(k) = A_all.row(active[k]);
      b[k] = b_all[active[k]];
    }
    const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 3, 3> G = (A * Minv) * A.transpose();
    const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 3, 1> y =
        Eigen::PartialPivLU<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 3, 3>>(G)
            .solve(Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 3, 1>(A * force - b));
    F = force - (Minv * A.transpose()) * y;
  }
  const Vec2 lam = lam0 + P * F;
  out.force = F;
  out.ratio = friction_ratio_of(lam);
  out.normal = lam[1];
  out.active = n_active;
  return out;
}

}  // namespace exodyn
