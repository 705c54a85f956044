// exodyn native backend: the middle level C1/C2/C3 (arc/middle_level.py).

#pragma once

#include "base.hpp"
#include "leg.hpp"
#include "projection.hpp"
#include "regressor.hpp"

namespace exodyn {

// arc/middle_level.py ARCMotionController (C2 adaptive, C3 not) and PIDMotionController (C1)
struct Middle {
  enum Kind { C1 = 1, C2 = 2, C3 = 3 };
  int kind = C2;
  Leg *leg = nullptr;
  std::unique_ptr<Regressor> regressor;
  double dt = 1e-3;
  // ARC
  Vec2 K2 = Vec2::Zero(), K3 = Vec2::Zero();
  Projection proj;
  VecX theta0, theta;  // (9,) for C2/C3, (0,) for C1
  // PID
  Vec2 Kp = Vec2::Zero(), Ki = Vec2::Zero(), Kd = Vec2::Zero(), Vf = Vec2::Zero();
  Vec2 integral_force = Vec2::Zero();
  Vec2 z2 = Vec2::Zero(), z3 = Vec2::Zero();

  void initialise(const Vec3 &q, const Vec3 & /*dq*/) {
    if (kind == C1) {
      integral_force = leg->gravity_ea(q);
    } else {
      theta = theta0;
    }
  }

  static Mat2 b_ea(const Mat3 &J) {
    const Mat3 JiT = inv3(J).transpose();
    return JiT.block<2, 2>(0, 1);
  }

  Vec2 step(const Vec3 &q, const Vec3 &dq, const Vec2 &x_m, const Vec2 &dx_m, const Vec2 &ddx_m,
            bool commit) {
    if (kind == C1) {
      const Mat3 J = leg->jacobian(q);
      const Vec2 x2a = leg->back_pose(q).head<2>();
      const Vec3 Jdq = J * dq;
      const Vec2 x3a = Jdq.head<2>();
      const Vec2 e2 = x2a - x_m;
      const Vec2 de2 = x3a - dx_m;
      Vec2 F_c;
      for (int i = 0; i < 2; ++i)
        F_c[i] = -Kp[i] * e2[i] + integral_force[i] - Kd[i] * de2[i] + Vf[i] * dx_m[i];
      const Vec2 tau = lu_solve(b_ea(J), F_c);
      if (commit) {
        for (int i = 0; i < 2; ++i) integral_force[i] = integral_force[i] - Ki[i] * e2[i] * dt;
        z2 = e2;
        z3 = de2;  // C1 has no z3; the velocity error is logged in its place
      }
      return tau;
    }
    Mat3 J, dJ;
    leg->kin(q, dq, J, dJ);
    const Vec3 pose = leg->back_pose(q);
    const Vec2 x2a = pose.head<2>();
    const Vec3 Jdq = J * dq;
    const Vec2 x3a = Jdq.head<2>();
    const Vec2 e2 = x2a - x_m;  // Eq. (17)
    const Vec2 de2 = x3a - dx_m;
    const Vec2 dx_r = dx_m - K2.cwiseProduct(e2);
    const Vec2 ddx_r = ddx_m - K2.cwiseProduct(de2);
    const Vec2 e3 = x3a - dx_r;
    Vec2 f0;
    Eigen::Matrix<double, 2, 4> Y;
    Eigen::Matrix<double, 2, 3> Y_B;
    regressor->evaluate(q, dq, dx_r, ddx_r, J, dJ, f0, Y, Y_B);
    const Mat2 B_ea = b_ea(J);
    const Vec4 beta = theta.segment<4>(0);
    const Vec3 Bth = theta.segment<3>(4);
    const Vec2 d3 = theta.segment<2>(7);
    const Vec2 Ybeta = Y * beta;
    const Vec2 YBB = Y_B * Bth;
    const Vec2 F_c = f0 + Ybeta + YBB - d3 - K3.cwiseProduct(e3);  // Eq. (19)
    const Vec2 tau = lu_solve(B_ea, F_c);
    if (commit) {
      Eigen::Matrix<double, 9, 2> phi3;
      phi3.topRows<4>() = -Y.transpose();
      phi3.middleRows<3>(4) = -Y_B.transpose();
      phi3.bottomRows<2>() = Mat2::Identity();
      const VecX tau_a = phi3 * e3;
      theta = proj.step(theta, tau_a, dt);
      z2 = e2;
      z3 = e3;
    }
    return tau;
  }
};

}  // namespace exodyn
