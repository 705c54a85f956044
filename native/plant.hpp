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
  Vec2 friction_force = Vec2::Zero(), valve_position = Vec2::Zero();  // docs/design.md §7
};

static const char *kStateNames[14] = {"int_F_x",  "int_F_y", "x_ex",      "x_ey",    "dx_ex",
                                      "dx_ey",    "P1_knee", "P1_hip",    "P2_knee", "P2_hip",
                                      "x_v_knee", "x_v_hip", "dx_v_knee", "dx_v_hip"};

class Plant {
 public:
  Leg *leg = nullptr;
  HydParams hp;
  std::array<Cylinder, 2> cyl;
  Vec2 K = Vec2::Zero(), Bhm = Vec2::Zero();
  Trajectory human, posture;
  // benchmarks only (Simulator.time_pieces): the Eq. (7) solve in the reference's order
  bool reference_order = false;

  // Plant.state_size: 10, 14 with the spool modelled (docs/design.md §7)
  Eigen::Index n_state() const { return hp.has_spool() ? 14 : 10; }

  // Plant._evaluate
  void evaluate(double t, const State &x, const Vec2 &u, State &dstate, PlantOutputs *out) {
    const bool spool = hp.has_spool();
    const bool friction = hp.has_friction();
    dstate.resize(spool ? 14 : 10);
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
    Vec2 Ff = Vec2::Zero();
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
      // the orifice law sees the spool position x_v (docs/design.md §7), u without spool
      const double xv = spool ? x[10 + i] : u[i];
      c.pressure_rates(xl, dxl, p1, p2, xv, dp1, dp2);
      dstate[6 + i] = dp1;
      dstate[8 + i] = dp2;
      FL[i] = c.A1 * p1 - c.A2 * p2;
      if (friction) {
        // tau = (F_L - F_f) dl/dq (§7)
        Ff[i] = friction_force(dxl, hp);
        tau[i] = (FL[i] - Ff[i]) * arm;
      } else {
        tau[i] = FL[i] * arm;
      }
      xL[i] = xl;
    }
    if (spool) {
      // d²x_v/dt² = omega_v² (u - x_v) - 2 zeta_v omega_v dx_v/dt (docs/design.md §7)
      const double w = hp.wv;
      const double zw2 = 2.0 * hp.zv * w;
      const double w2 = w * w;
      for (int i = 0; i < 2; ++i) {
        dstate[10 + i] = x[12 + i];
        dstate[12 + i] = w2 * (u[i] - x[10 + i]) - zw2 * x[12 + i];
      }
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
      out->friction_force = Ff;
      out->valve_position = spool ? Vec2(x[10], x[11]) : u;
    }
  }

  // Plant.check_state: throws a "state" failure naming the time and the signal
  void check_state(double t, const State &x, double margin) const {
    auto fail = [&](const std::string &msg) {
      StepFailure f("state", "t = " + fmt("%.6f", t) + " s: " + msg);
      f.t = t;
      f.values = x;
      throw f;
    };
    std::string bad;
    for (Eigen::Index i = 0; i < x.size(); ++i) {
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
