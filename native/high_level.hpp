// exodyn native backend: the force-intent high level FARC/FSMC (arc/high_level.py).

#pragma once

#include "base.hpp"
#include "projection.hpp"

namespace exodyn {

// arc/high_level.py ForceIntentController
struct HighLevel {
  Vec2 K1 = Vec2::Zero(), kf0 = Vec2::Zero();
  double dt = 1e-3, delta_range = 0.2, cb_lo = 0.0, cb_hi = 0.0;
  Vec4 rate = Vec4::Zero();  // the projection's rates: Gamma1, or 0 for FSMC
  Vec4 gamma1 = Vec4::Zero();  // HighLevelGains.Gamma1 (the moving start reads it)
  bool adaptive = true;
  Projection proj;
  Vec4 theta = Vec4::Zero();
  Vec2 x1a = Vec2::Zero(), x_m = Vec2::Zero(), z1a = Vec2::Zero(), F_prev = Vec2::Zero();

  Vec2 law() const { return theta.segment<2>(2) + K1.cwiseProduct(z1a); }

  Vec2 initialise(const Vec2 &force_xy, const Vec2 &x_ea) {
    return initialise(force_xy, x_ea, nullptr);
  }

  // initialise(force, x_ea, velocity): with a velocity (m/s, FARC only: every rate of
  // Delta_1an_hat > 0) the law starts in its steady state for a point moving at it,
  // z_1a(0) = velocity / Gamma1, Delta_1an_hat(0) = x_e(0) - K1 z_1a(0), so x_m(0) = x_e(0)
  Vec2 initialise(const Vec2 &force_xy, const Vec2 &x_ea, const Vec2 *velocity) {
    theta = Vec4(kf0[0], kf0[1], x_ea[0], x_ea[1]);
    proj.lower = Vec4(cb_lo, cb_lo, x_ea[0] - delta_range, x_ea[1] - delta_range);
    proj.upper = Vec4(cb_hi, cb_hi, x_ea[0] + delta_range, x_ea[1] + delta_range);
    proj.rate = rate;
    check_within(theta.data(), proj.lower.data(), proj.upper.data(), 4, "theta_F");
    x1a.setZero();
    const Vec2 rates = gamma1.segment<2>(2);
    if (velocity && adaptive && (rates.array() > 0.0).all()) {
      x1a = velocity->cwiseQuotient(rates);
      theta.segment<2>(2) = x_ea - K1.cwiseProduct(x1a);
    }
    F_prev = force_xy;
    z1a = x1a;
    x_m = law();
    return x_m;
  }

  Vec2 step(const Vec2 &F) {
    const double c = 0.5 * dt;
    x1a = x1a + c * (F + F_prev);
    F_prev = F;
    z1a = x1a;
    x_m = law();
    const Vec4 tau(0.0, 0.0, z1a[0], z1a[1]);
    Vec4 out;  // Projection.step into a fixed-size vector (no allocation per step)
    projection_step(theta.data(), tau.data(), dt, proj.lower.data(), proj.upper.data(),
                    proj.rate.data(), 4, out.data());
    theta = out;
    return x_m;
  }
};

}  // namespace exodyn
