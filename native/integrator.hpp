// exodyn native backend: the plant integrators of one control period (docs/design.md §6): the
// error-controlled Dormand-Prince 5(4) (sim/loop/integrator.py Rk45) and fixed-step RK4
// (exodyn/plant.py Plant.rk4_step, the scenario's substeps). Generic over the state vector type
// and the plant (f(t, x, dx) writes the derivative with the period's command held).

#pragma once

#include "types.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace exodyn {

// sim/loop/integrator.py AdaptiveTolerances
struct AdaptiveTolerances {
  double rtol = 1.0e-10;
  double atol = 1.0e-12;
  int max_level = 10;
};

// sim/loop/integrator.py IntegratorStats
struct IntegratorStats {
  long evaluations = 0, accepted = 0, rejected = 0, forced = 0;
};

// sim/loop/integrator.py: the Dormand-Prince tableau, the same doubles (each a correctly rounded
// quotient of two exact integers)
namespace dp {
constexpr double C2 = 1.0 / 5.0, C3 = 3.0 / 10.0, C4 = 4.0 / 5.0, C5 = 8.0 / 9.0;
constexpr double A21 = 1.0 / 5.0;
constexpr double A31 = 3.0 / 40.0, A32 = 9.0 / 40.0;
constexpr double A41 = 44.0 / 45.0, A42 = -56.0 / 15.0, A43 = 32.0 / 9.0;
constexpr double A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0, A53 = 64448.0 / 6561.0,
                 A54 = -212.0 / 729.0;
constexpr double A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0, A63 = 46732.0 / 5247.0,
                 A64 = 49.0 / 176.0, A65 = -5103.0 / 18656.0;
constexpr double B1 = 35.0 / 384.0, B3 = 500.0 / 1113.0, B4 = 125.0 / 192.0,
                 B5 = -2187.0 / 6784.0, B6 = 11.0 / 84.0;
constexpr double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0,
                 E5 = -17253.0 / 339200.0, E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;
constexpr double kCoarsenBelow = 1.0 / 64.0;
}  // namespace dp

// sim/loop/integrator.py Rk45: State is any Eigen column vector (Vec10, State); f(t, x, dx) writes
// the derivative with the period's command held.
template <typename StateT>
class Rk45 {
 public:
  AdaptiveTolerances tol;
  IntegratorStats stats;
  int level = 0;
  // Rk45.scale_floor: the full scale f_i of each entry in the error norm (empty: none)
  StateT scale_floor;

  void reset() {
    level = 0;
    stats = IntegratorStats();
  }

  // Rk45.period: x at t0 -> x at t0 + dt
  template <typename F>
  void period(F &&f, double t0, StateT &x, double dt) {
    using namespace dp;
    const long n_grid = 1L << tol.max_level;
    const double h_min = dt / static_cast<double>(n_grid);
    const double rtol = tol.rtol, atol = tol.atol;
    if (k1_.size() != x.size()) {
      for (StateT *v : {&k1_, &k2_, &k3_, &k4_, &k5_, &k6_, &k7_, &xs_, &x5_, &e_})
        v->resize(x.size());
    }
    long pos = 0;
    double t = t0;
    f(t, x, k1_);
    stats.evaluations += 1;
    while (pos < n_grid) {
      const int lv = level;
      const long span = 1L << (tol.max_level - lv);
      const double h = dt / static_cast<double>(1L << lv);
      const double t_next = t0 + static_cast<double>(pos + span) * h_min;
      xs_ = x + h * (A21 * k1_);
      f(t + C2 * h, xs_, k2_);
      xs_ = x + h * (A31 * k1_ + A32 * k2_);
      f(t + C3 * h, xs_, k3_);
      xs_ = x + h * (A41 * k1_ + A42 * k2_ + A43 * k3_);
      f(t + C4 * h, xs_, k4_);
      xs_ = x + h * (A51 * k1_ + A52 * k2_ + A53 * k3_ + A54 * k4_);
      f(t + C5 * h, xs_, k5_);
      xs_ = x + h * (A61 * k1_ + A62 * k2_ + A63 * k3_ + A64 * k4_ + A65 * k5_);
      f(t + h, xs_, k6_);
      x5_ = x + h * (B1 * k1_ + B3 * k3_ + B4 * k4_ + B5 * k5_ + B6 * k6_);
      f(t_next, x5_, k7_);
      stats.evaluations += 6;
      e_ = h * (E1 * k1_ + E3 * k3_ + E4 * k4_ + E5 * k5_ + E6 * k6_ + E7 * k7_);
      double err = 0.0;
      bool nan = false;
      const bool floored = scale_floor.size() != 0;
      for (Eigen::Index i = 0; i < x.size(); ++i) {
        const double m = std::max(std::abs(x[i]), std::abs(x5_[i]));
        const double scale = atol + rtol * (floored ? std::max(m, scale_floor[i]) : m);
        const double r = std::abs(e_[i]) / scale;
        if (r != r) nan = true;
        if (r > err) err = r;  // np.max propagates NaN: flagged above
      }
      if (nan) err = std::numeric_limits<double>::quiet_NaN();
      if (!(err <= 1.0)) {
        if (lv < tol.max_level && err == err) {
          level = lv + 1;
          stats.rejected += 1;
          continue;
        }
        stats.forced += 1;
      }
      stats.accepted += 1;
      x = x5_;
      k1_ = k7_;
      pos += span;
      t = t_next;
      if (err <= kCoarsenBelow && lv > 0 && pos % (2 * span) == 0) level = lv - 1;
    }
  }

 private:
  StateT k1_, k2_, k3_, k4_, k5_, k6_, k7_, xs_, x5_, e_;
};

// Fixed-step RK4 over one control period [t, t + dt] in `substeps` steps (sim/loop/reference.py,
// exodyn/plant.py Plant.rk4_step: k1..k4, x + h/6 (k1 + 2 k2 + 2 k3 + k4), in that order of
// operations); returns the derivative evaluations made (4 per step).
template <typename StateT, typename F>
long rk4_period(F &&f, double t, StateT &x, double dt, long substeps) {
  const double h = dt / static_cast<double>(substeps);
  const double hh = 0.5 * h;
  const double h6 = h / 6.0;
  StateT k1, k2, k3, k4, xs;
  for (long j = 0; j < substeps; ++j) {
    const double tj = t + static_cast<double>(j) * h;
    f(tj, x, k1);
    xs = x + hh * k1;
    f(tj + 0.5 * h, xs, k2);
    xs = x + hh * k2;
    f(tj + 0.5 * h, xs, k3);
    xs = x + h * k3;
    f(tj + h, xs, k4);
    StateT sum = k1 + 2.0 * k2;
    sum = sum + 2.0 * k3;
    sum = sum + k4;
    x = x + h6 * sum;
  }
  return 4 * substeps;
}

}  // namespace exodyn
