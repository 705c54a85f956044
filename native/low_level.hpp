// exodyn native backend: the low level L1 (arc/low_level.py).

#pragma once

#include "base.hpp"
#include "hydraulics.hpp"
#include "projection.hpp"

namespace exodyn {

// arc/low_level.py ForceTrackingController
struct Low {
  std::array<Cylinder, 2> cyl;  // built on the nominal hydraulics
  HydParams hp;
  double dt = 1e-3, alpha = 0.0, beta_min = 0.0;
  Vec2 K4 = Vec2::Zero();
  Projection proj;
  Vec4 theta = Vec4::Zero();
  Vec2 F_Ld_prev = Vec2::Zero(), dF_Ld = Vec2::Zero(), F_Ld = Vec2::Zero(), F_L = Vec2::Zero(),
       z4 = Vec2::Zero(), u_cmd = Vec2::Zero(), u = Vec2::Zero();

  void initialise(const Vec2 &tau_actd, const Vec3 &q) {
    for (int i = 0; i < 2; ++i)
      F_Ld_prev[i] = tau_actd[i] / cyl[static_cast<size_t>(i)].moment_arm(q[i + 1]);
    dF_Ld.setZero();
    theta = Vec4(hp.be, hp.be, 0.0, 0.0);
  }

  Vec2 step(const Vec2 &tau_actd, const Vec3 &q, const Vec3 &dq, const Vec2 &p1, const Vec2 &p2) {
    Vec2 uc, phi_beta, FLd, FL, e4;
    for (int i = 0; i < 2; ++i) FLd[i] = tau_actd[i] / cyl[static_cast<size_t>(i)].moment_arm(q[i + 1]);
    const double one_minus_alpha = 1.0 - alpha;
    for (int i = 0; i < 2; ++i) {
      const double diff = (FLd[i] - F_Ld_prev[i]) / dt;
      dF_Ld[i] = alpha * dF_Ld[i] + one_minus_alpha * diff;
    }
    F_Ld_prev = FLd;
    for (int i = 0; i < 2; ++i) {
      const Cylinder &c = cyl[static_cast<size_t>(i)];
      const double qi = q[i + 1], dqi = dq[i + 1];
      const double arm = c.moment_arm(qi);
      const double x_l = c.length(qi) - c.l_ret;
      const double dl = arm * dqi;
      FL[i] = c.A1 * p1[i] - c.A2 * p2[i];
      e4[i] = FL[i] - FLd[i];
      const double qv = c.velocity_coefficient(x_l);
      const double Q_Lda = qv * dl + (dF_Ld[i] - theta[2 + i]) / theta[i];  // Eq. (23)
      const double Q_Lds = -K4[i] * e4[i] / beta_min;
      const double Q_Ld = Q_Lda + Q_Lds;
      phi_beta[i] = Q_Lda - qv * dl;
      const double g = c.load_flow_gain(x_l, p1[i], p2[i], Q_Ld >= 0 ? 1.0 : -1.0);  // Eq. (26)
      double v1, v2;
      c.volumes(x_l, v1, v2);
      const double g_min = hp.kq * (c.A1 / v1 + c.A2 / v2) * std::sqrt(hp.dp0);
      uc[i] = Q_Ld / ((g_min > g) ? g_min : g);  // Python max(g, g_min)
    }
    const Vec4 tau(phi_beta[0] * e4[0], phi_beta[1] * e4[1], e4[0], e4[1]);
    theta = proj.step(theta, tau, dt);
    const double lim = hp.valve_limit;
    u_cmd = uc;
    for (int i = 0; i < 2; ++i) {
      const double up = (uc[i] >= -lim) ? uc[i] : -lim;
      u[i] = (up <= lim) ? up : lim;
    }
    F_Ld = FLd;
    F_L = FL;
    z4 = e4;
    return u;
  }
};

}  // namespace exodyn
