// exodyn native backend: the Pinocchio-free pieces (trajectories, hydraulics, projection,
// observer, failure reports). Header-only; included by exodyn_native.cpp only.
//
// Every function here mirrors one Python function of the reference backend operation by
// operation (same formula, same order of the floating-point operations where the Python code
// fixes it); the Python source is named in each comment. See docs/native_backend.md.

#pragma once

#include <Eigen/Core>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace exodyn {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Vec4 = Eigen::Vector4d;
using Mat2 = Eigen::Matrix2d;
using Mat3 = Eigen::Matrix3d;
using VecX = Eigen::VectorXd;
using MatX = Eigen::MatrixXd;
using MatXR = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec10 = Eigen::Matrix<double, 10, 1>;

constexpr double kPi = 3.141592653589793;  // math.pi

// ---------------------------------------------------------------------------------------------
// A failure inside the closed loop. The Python side turns it into the same exception the
// reference raises (it re-runs the reference check on the reported values to get the identical
// message; `message` is the C++ fallback).
//   kind "state":       Plant.check_state failed at time t for the state `values` (10)
//   kind "kinematics":  StanceLeg._ik failed for x_e = `values` (3) (inside an RK4 stage)
//   kind "measurement": check_measurement: `name` ("t", "force_xy", ..., "tau_ez") not finite
//   kind "observer":    DifferentialObserver.update: the sample `values` is not finite
//   kind "tau":         Projection.step: tau[index] = values[0] is not finite
//   kind "command":     ControllerSet.step: the valve command `values` is not finite
//   kind "parameter":   an initial estimate outside its bounds (Projection.check_estimate)
// ---------------------------------------------------------------------------------------------
struct StepFailure : std::exception {
  std::string kind;
  std::string name;
  std::string message;
  double t = 0.0;
  long index = -1;
  VecX values;

  StepFailure(std::string kind_, std::string message_) : kind(std::move(kind_)), message(std::move(message_)) {}
  const char *what() const noexcept override { return message.c_str(); }
};

inline std::string fmt(const char *format, double value) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, value);
  return buf;
}

inline std::string list_repr(const double *v, int n) {
  std::string s = "[";
  for (int i = 0; i < n; ++i) {
    if (i) s += ", ";
    s += fmt("%.17g", v[i]);
  }
  return s + "]";
}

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

// ---------------------------------------------------------------------------------------------
// Hydraulics (exodyn/hydraulics.py)
// ---------------------------------------------------------------------------------------------
struct HydParams {
  double ps = 0, pr = 0, be = 0, stroke = 0, vdead = 0, kq = 0, dp0 = 0, valve_limit = 0;
};

// _sroot
inline double sroot(double dp, double dp0) {
  if (dp >= dp0) return std::sqrt(dp);
  if (dp <= -dp0) return -std::sqrt(-dp);
  return dp / std::sqrt(dp0);
}

// orifice_flows
inline void orifice_flows(double u, double p1, double p2, const HydParams &p, double &q1,
                          double &q2) {
  if (u >= 0.0) {
    q1 = p.kq * u * sroot(p.ps - p1, p.dp0);
    q2 = -p.kq * u * sroot(p2 - p.pr, p.dp0);
  } else {
    q1 = p.kq * u * sroot(p1 - p.pr, p.dp0);
    q2 = -p.kq * u * sroot(p.ps - p2, p.dp0);
  }
}

// Cylinder; the derived constants (A1, A2, A1², A2², ab, a²+b², l_retracted) come from the
// Python object so that they are bit-identical.
struct Cylinder {
  std::string name;
  double A1 = 0, A2 = 0, A1sq = 0, A2sq = 0, ab = 0, a2b2 = 0, phi0 = 0, l_ret = 0;
  HydParams hp;

  double length(double q) const { return std::sqrt(a2b2 - 2.0 * ab * std::cos(q + phi0)); }
  double moment_arm(double q) const { return moment_arm(q, length(q)); }
  // with length(q) already at hand (the same value: bit-identical)
  double moment_arm(double q, double len) const { return ab * std::sin(q + phi0) / len; }
  double piston_position(double q) const { return length(q) - l_ret; }
  void volumes(double x_l, double &v1, double &v2) const {
    v1 = hp.vdead + A1 * x_l;
    v2 = hp.vdead + A2 * (hp.stroke - x_l);
  }
  void pressure_rates(double x_l, double dx_l, double p1, double p2, double u, double &dp1,
                      double &dp2) const {
    double v1, v2, q1, q2;
    volumes(x_l, v1, v2);
    orifice_flows(u, p1, p2, hp, q1, q2);
    const double be = hp.be;
    dp1 = be / v1 * (-A1 * dx_l + q1);
    dp2 = be / v2 * (A2 * dx_l + q2);
  }
  double load_flow_gain(double x_l, double p1, double p2, double sign) const {
    double v1, v2;
    volumes(x_l, v1, v2);
    const double dp0 = hp.dp0;
    double s1, s2;
    if (sign >= 0.0) {
      s1 = sroot(hp.ps - p1, dp0);
      s2 = sroot(p2 - hp.pr, dp0);
    } else {
      s1 = sroot(p1 - hp.pr, dp0);
      s2 = sroot(hp.ps - p2, dp0);
    }
    return hp.kq * (A1 / v1 * s1 + A2 / v2 * s2);
  }
  double velocity_coefficient(double x_l) const {
    double v1, v2;
    volumes(x_l, v1, v2);
    return A1sq / v1 + A2sq / v2;
  }
};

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

// ---------------------------------------------------------------------------------------------
// DifferentialObserver (arc/observer.py), hold = "foh", 2 channels; the exact discrete matrices
// (_transition, _input_gain, _slope_gain) come from the Python object.
// ---------------------------------------------------------------------------------------------
struct Observer {
  Mat3 transition = Mat3::Zero();
  Vec3 input_gain = Vec3::Zero(), slope_gain = Vec3::Zero();
  Eigen::Matrix<double, 3, 2> state = Eigen::Matrix<double, 3, 2>::Zero();
  Vec2 last_input = Vec2::Zero();

  void reset(const Vec2 &x0) {
    state.setZero();
    state.row(0) = x0.transpose();
    last_input = x0;
  }
  void update(const Vec2 &x, Vec2 &xh, Vec2 &dxh, Vec2 &ddxh) {
    if (!std::isfinite(x[0]) || !std::isfinite(x[1])) {
      StepFailure f("observer", "x must be finite (no NaN or inf), got " + list_repr(x.data(), 2));
      f.values = x;
      throw f;
    }
    Eigen::Matrix<double, 3, 2> ns;
    ns.noalias() = transition * state;
    ns += input_gain * last_input.transpose();
    ns += slope_gain * (x - last_input).transpose();
    state = ns;
    last_input = x;
    xh = ns.row(0).transpose();
    dxh = ns.row(1).transpose();
    ddxh = ns.row(2).transpose();
  }
};

}  // namespace exodyn
