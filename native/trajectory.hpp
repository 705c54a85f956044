// exodyn native backend: trajectories (exodyn/trajectory.py).

#pragma once

#include "failure.hpp"
#include "types.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace exodyn {

// ---------------------------------------------------------------------------------------------
// Trajectories (exodyn/trajectory.py)
// ---------------------------------------------------------------------------------------------
struct Trajectory {
  int dim = 0;
  bool sampled = false;
  // SinusoidTrajectory: offset (dim), amplitude (n, dim), omega (n), phase (n)
  VecX offset;
  MatX amplitude;
  VecX omega, phase;
  // SampledTrajectory: the scipy PPoly of the spline and of its two derivatives; c* are the
  // coefficient arrays (k, m, dim) flattened to (k, m * dim); first/last the end samples.
  VecX breaks;
  MatXR c0, c1, c2;
  VecX first, last;
  // scratch (per-harmonic sin/cos) and the one-entry cache of evaluate_cached
  mutable VecX hs_, hwv_, hwa_, cache_;
  mutable double cache_t_ = 0.0;
  mutable bool cache_valid_ = false;

  // scipy.interpolate._ppoly.evaluate_poly1 with dx = 0 (the derivative PPolys carry their own
  // coefficients): res = sum_kp c[K-1-kp] * s^kp, s^kp by repeated multiplication.
  double poly(const MatXR &c, Eigen::Index interval, int d, double s) const {
    const Eigen::Index K = c.rows();
    const Eigen::Index col = interval * dim + d;
    double res = 0.0;
    double z = 1.0;
    for (Eigen::Index kp = 0; kp < K; ++kp) {
      res = res + c(K - kp - 1, col) * z * 1.0;
      if (kp < K - 1) z *= s;
    }
    return res;
  }

  // evaluate() at the last time asked for again returns the stored values (RK4 evaluates the
  // two midpoint stages at the same t): bit-identical, evaluate() is a pure function of t.
  void evaluate_cached(double t, double *pos, double *vel, double *acc) const {
    if (!(cache_valid_ && t == cache_t_)) {
      if (cache_.size() != 3 * dim) cache_.resize(3 * dim);
      evaluate(t, cache_.data(), cache_.data() + dim, cache_.data() + 2 * dim);
      cache_t_ = t;
      cache_valid_ = true;
    }
    for (int d = 0; d < dim; ++d) {
      pos[d] = cache_[d];
      vel[d] = cache_[dim + d];
      acc[d] = cache_[2 * dim + d];
    }
  }

  void evaluate(double t, double *pos, double *vel, double *acc) const {
    if (!sampled) {  // SinusoidTrajectory.evaluate
      const Eigen::Index n = omega.size();
      if (n == 0) {
        for (int d = 0; d < dim; ++d) {
          pos[d] = offset[d];
          vel[d] = 0.0;
          acc[d] = 0.0;
        }
        return;
      }
      // sin/cos of each harmonic once for all dimensions (the same values the reference's
      // per-dimension expression uses)
      if (hs_.size() != n) {
        hs_.resize(n);
        hwv_.resize(n);
        hwa_.resize(n);
      }
      double *hs = hs_.data(), *hwv = hwv_.data(), *hwa = hwa_.data();
      for (Eigen::Index k = 0; k < n; ++k) {
        const double arg = omega[k] * t + phase[k];
        const double s = std::sin(arg), c = std::cos(arg);
        hs[k] = s;
        hwv[k] = omega[k] * c;
        hwa[k] = -(omega[k] * omega[k] * s);
      }
      for (int d = 0; d < dim; ++d) {
        double sp = 0.0, sv = 0.0, sa = 0.0;
        for (Eigen::Index k = 0; k < n; ++k) {
          const double s = hs[k], wv = hwv[k], wa = hwa[k];
          if (k == 0) {
            sp = s * amplitude(k, d);
            sv = wv * amplitude(k, d);
            sa = wa * amplitude(k, d);
          } else {
            sp += s * amplitude(k, d);
            sv += wv * amplitude(k, d);
            sa += wa * amplitude(k, d);
          }
        }
        pos[d] = offset[d] + sp;
        vel[d] = sv;
        acc[d] = sa;
      }
      return;
    }
    // SampledTrajectory.evaluate: held at the end values with zero derivatives outside.
    const Eigen::Index nb = breaks.size();
    if (t <= breaks[0] || t >= breaks[nb - 1]) {
      const VecX &end = (t <= breaks[0]) ? first : last;
      for (int d = 0; d < dim; ++d) {
        pos[d] = end[d];
        vel[d] = 0.0;
        acc[d] = 0.0;
      }
      return;
    }
    // largest i with breaks[i] <= t (scipy find_interval_ascending)
    const double *b = breaks.data();
    Eigen::Index i = static_cast<Eigen::Index>(std::upper_bound(b, b + nb, t) - b) - 1;
    i = std::min<Eigen::Index>(std::max<Eigen::Index>(i, 0), nb - 2);
    const double s = t - breaks[i];
    for (int d = 0; d < dim; ++d) {
      pos[d] = poly(c0, i, d, s);
      vel[d] = poly(c1, i, d, s);
      acc[d] = poly(c2, i, d, s);
    }
  }
};

}  // namespace exodyn
