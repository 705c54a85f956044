// exodyn native backend: the parameter projection (arc/projection.py).

#pragma once

#include "failure.hpp"
#include "types.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace exodyn {

// ---------------------------------------------------------------------------------------------
// Projection.step (arc/projection.py):
//   theta_dot = Proj(nan_to_num(rate * tau)), candidate = theta + dt * theta_dot,
//   theta_new = clip(candidate, lower, upper)
// ---------------------------------------------------------------------------------------------
inline double nan_to_num(double v) {
  if (std::isnan(v)) return 0.0;
  if (std::isinf(v)) return v > 0 ? std::numeric_limits<double>::max()
                                   : -std::numeric_limits<double>::max();
  return v;
}

inline void check_within(const double *theta, const double *lo, const double *hi, int n,
                         const std::string &name) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(theta[i])) {
      StepFailure f("parameter", name + "[" + std::to_string(i) + "] is not finite");
      f.name = name;
      f.index = i;
      throw f;
    }
    if (theta[i] < lo[i] || theta[i] > hi[i]) {
      StepFailure f("parameter", name + "[" + std::to_string(i) + "] = " +
                                     fmt("%.17g", theta[i]) + " lies outside its bounds [" +
                                     fmt("%.17g", lo[i]) + ", " + fmt("%.17g", hi[i]) +
                                     "]; start every estimate inside [lower, upper]");
      f.name = name;
      f.index = i;
      throw f;
    }
  }
}

inline void projection_step(const double *theta, const double *tau, double dt, const double *lo,
                            const double *hi, const double *rate, int n, double *out) {
  // Projection.derivative: check_estimate(theta_hat) first, then the finiteness of tau.
  check_within(theta, lo, hi, n, "theta_hat");
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(tau[i])) {
      StepFailure f("tau", "tau[" + std::to_string(i) + "] = " + fmt("%g", tau[i]) +
                               " must be finite (no NaN or inf)");
      f.index = i;
      f.values = VecX::Constant(1, tau[i]);
      throw f;
    }
  }
  for (int i = 0; i < n; ++i) {
    const double scaled = nan_to_num(rate[i] * tau[i]);
    const bool blocked = (theta[i] >= hi[i] && scaled > 0.0) || (theta[i] <= lo[i] && scaled < 0.0);
    const double theta_dot = blocked ? 0.0 : scaled;
    const double candidate = theta[i] + dt * theta_dot;
    // np.clip(x, lo, hi) = minimum(maximum(x, lo), hi) for non-NaN x
    const double up = (candidate >= lo[i]) ? candidate : lo[i];
    out[i] = (up <= hi[i]) ? up : hi[i];
  }
}

struct Projection {
  VecX lower, upper, rate;
  int size() const { return static_cast<int>(lower.size()); }
  VecX step(const VecX &theta, const VecX &tau, double dt) const {
    VecX out(theta.size());
    projection_step(theta.data(), tau.data(), dt, lower.data(), upper.data(), rate.data(),
                    size(), out.data());
    return out;
  }
};

}  // namespace exodyn
