// exodyn native backend: the plant (exodyn/plant.py Plant).

#pragma once

#include "hydraulics.hpp"
#include "leg.hpp"
#include "trajectory.hpp"

#include <vector>

namespace exodyn {

// ---------------------------------------------------------------------------------------------
// The plant (exodyn/plant.py Plant)
// ---------------------------------------------------------------------------------------------
struct PlantOutputs {
  Vec3 x_e = Vec3::Zero(), dx_e = Vec3::Zero(), q = Vec3::Zero(), dq = Vec3::Zero();
  Vec2 x_h = Vec2::Zero(), dx_h = Vec2::Zero(), force_xy = Vec2::Zero();
  double tau_ez = 0.0;
  Vec2 p1 = Vec2::Zero(), p2 = Vec2::Zero(), cylinder_force = Vec2::Zero(),
       piston_position = Vec2::Zero();
  double ddx_ez = 0.0;
};

static const char *kStateNames[10] = {"int_F_x", "int_F_y", "x_ex",    "x_ey",    "dx_ex",
                                      "dx_ey",   "P1_knee", "P1_hip",  "P2_knee", "P2_hip"};

class Plant {
 public:
  Leg *leg = nullptr;
  HydParams hp;
  std::array<Cylinder, 2> cyl;
  Vec2 K = Vec2::Zero(), Bhm = Vec2::Zero();
  Trajectory human, posture;
  // benchmarks only (Simulator.time_pieces): the Eq. (7) solve in the reference's order
  bool reference_order = false;

  // Plant._evaluate
  void evaluate(double t, const Vec10 &x, const Vec2 &u, Vec10 &dstate, PlantOutputs *out) {
    double xz, dxz, ddxz;
    posture.evaluate_cached(t, &xz, &dxz, &ddxz);
    double xh[2], dxh[2], ah[2];
    human.evaluate_cached(t, xh, dxh, ah);
    const Vec3 x_e(x[2], x[3], xz);
    const Vec3 dx_e(x[4], x[5], dxz);
    const Vec3 q = leg->ik(x_e);
    const Mat3 J = leg->jacobian(q);
    const Vec3 dq = lu_solve(J, dx_e);
    Vec2 F;
    for (int i = 0; i < 2; ++i) F[i] = K[i] * (xh[i] - x_e[i]) + Bhm[i] * (dxh[i] - dx_e[i]);
    Vec2 tau, FL, xL;
    for (int i = 0; i < 2; ++i) {
      const Cylinder &c = cyl[static_cast<size_t>(i)];
      const double qi = q[i + 1], dqi = dq[i + 1];
      // Cylinder.moment_arm and .length evaluate the same length(qi): computed once here
      const double len = c.length(qi);
      const double arm = c.moment_arm(qi, len);
      const double xl = len - c.l_ret;
      const double dxl = arm * dqi;
      const double p1 = x[6 + i], p2 = x[8 + i];
      double dp1, dp2;
      c.pressure_rates(xl, dxl, p1, p2, u[i], dp1, dp2);
      dstate[6 + i] = dp1;
      dstate[8 + i] = dp2;
      FL[i] = c.A1 * p1 - c.A2 * p2;
      tau[i] = FL[i] * arm;
      xL[i] = xl;
    }
    Vec2 ddx_ea;
    double tau_ez;
    if (reference_order)
      leg->constrained_acc_reference(q, dq, tau, F, ddxz, ddx_ea, tau_ez);
    else
      leg->constrained_acc(q, dq, inv3(J), tau, F, ddxz, ddx_ea, tau_ez);
    dstate[0] = F[0];
    dstate[1] = F[1];
    dstate[2] = x[4];
    dstate[3] = x[5];
    dstate[4] = ddx_ea[0];
    dstate[5] = ddx_ea[1];
    if (out) {
      out->x_e = x_e;
      out->dx_e = dx_e;
      out->q = q;
      out->dq = dq;
      out->x_h = Vec2(xh[0], xh[1]);
      out->dx_h = Vec2(dxh[0], dxh[1]);
      out->force_xy = F;
      out->tau_ez = tau_ez;
      out->p1 = Vec2(x[6], x[7]);
      out->p2 = Vec2(x[8], x[9]);
      out->cylinder_force = FL;
      out->piston_position = xL;
      out->ddx_ez = ddxz;
    }
  }

  // Plant.check_state: throws a "state" failure naming the time and the signal
  void check_state(double t, const Vec10 &x, double margin) const {
    auto fail = [&](const std::string &msg) {
      StepFailure f("state", "t = " + fmt("%.6f", t) + " s: " + msg);
      f.t = t;
      f.values = x;
      throw f;
    };
    std::string bad;
    for (int i = 0; i < 10; ++i) {
      if (!std::isfinite(x[i])) bad += std::string(bad.empty() ? "" : ", ") + "'" + kStateNames[i] + "'";
    }
    if (!bad.empty()) fail("non-finite state [" + bad + "]");
    const double hi = hp.ps + margin;
    for (int k = 6; k < 10; ++k) {
      if (!(0.0 <= x[k] && x[k] <= hi))
        fail(std::string("pressure ") + kStateNames[k] + " = " + fmt("%.6g", x[k]) +
             " Pa outside [0, " + fmt("%.6g", hi) + "] Pa");
    }
    double xz, dxz, ddxz;
    posture.evaluate(t, &xz, &dxz, &ddxz);
    Vec3 q = Vec3::Zero();
    try {
      q = leg->ik(Vec3(x[2], x[3], xz));
    } catch (const StepFailure &e) {
      fail("back pose left the workspace: " + e.message);
    }
    for (int i = 0; i < 2; ++i) {
      const Cylinder &c = cyl[static_cast<size_t>(i)];
      const double xl = c.piston_position(q[i + 1]);
      if (!(0.0 <= xl && xl <= hp.stroke))
        fail(c.name + " piston at x_L = " + fmt("%.6g", xl) + " m is past its end stop (stroke [0, " +
             fmt("%g", hp.stroke) + "] m)");
    }
  }
};

}  // namespace exodyn
