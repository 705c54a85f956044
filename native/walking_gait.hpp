// exodyn native backend: the wearer's parametric gait (exodyn/gait/parametric.py Gait.sample,
// GaitBase.on_ground and the lift-offs of GaitBase.events; docs/design.md §10.2), with the same
// floating-point operations in the same order as the Python reference.
//
// Schedule (T the stride period, d the duty factor, L the step length): t = 0 is the right
// foot's touch-down; the left foot lifts off at (d - 1/2) T and touches down at T/2, the right
// lifts off at d T and touches down at T. A swing sole moves 2 L forward on the minimum-jerk
// curve x = x_lo + 2 L (10 s^3 - 15 s^4 + 6 s^5), y = c 64 s^3 (1 - s)^3 (s the swing fraction).
// The hip moves at v = 2 L / T at the height y_H = h_a + h - a (1 - cos(4 pi (t - t_m) / T)),
// the back angle theta = theta_0 + a_theta cos(4 pi (t - t_m) / T), the back contact point
// B = H - l_b (cos theta, sin theta).

#pragma once

#include "types.hpp"

#include <cmath>

namespace exodyn {

// GaitParams (SI units, angles in rad)
struct WalkingGaitParams {
  double stride_period = 1.2, duty_factor = 0.6, step_length = 0.45, clearance = 0.05;
  double hip_height = 0.8, back_oscillation = 0.015, back_angle = -kPi / 2 - 0.1;
  double back_angle_amplitude = 0.0, back_length = 0.3, ankle_height = 0.08;
};

// GaitSample: rows (pose, rate, acceleration); back (x_B, y_B, theta), sole (x_S, y_S, angle),
// ankle (x_A, y_A); feet index 0 left, 1 right; mode 0 double, 1 left, 2 right support.
struct GaitSampleN {
  Mat3 back;
  Mat3 sole[2];
  Eigen::Matrix<double, 3, 2> ankle[2];
  bool on_ground[2];
  int mode;
};

// Python's float modulo x % y (the sign of y)
inline double py_mod(double x, double y) {
  double r = std::fmod(x, y);
  if (r != 0.0 && ((r < 0.0) != (y < 0.0))) r += y;
  return r;
}

class WalkingGait {
 public:
  WalkingGait() = default;
  explicit WalkingGait(const WalkingGaitParams &p)
      : p_(p), period_(p.stride_period), speed_(2.0 * p.step_length / p.stride_period) {}

  const WalkingGaitParams &params() const { return p_; }

  // minimum_jerk: m(s) = 10 s^3 - 15 s^4 + 6 s^5 and its first two derivatives in s
  static void minimum_jerk(double s, double m[3]) {
    m[0] = std::pow(s, 3.0) * (10.0 - 15.0 * s + 6.0 * s * s);
    m[1] = 30.0 * s * s * std::pow(1.0 - s, 2.0);
    m[2] = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s);
  }
  // bump: b(s) = 64 s^3 (1 - s)^3 and its first two derivatives in s
  static void bump(double s, double b[3]) {
    const double u = 1.0 - s;
    b[0] = 64.0 * std::pow(s, 3.0) * std::pow(u, 3.0);
    b[1] = 192.0 * s * s * u * u * (u - s);
    b[2] = 384.0 * s * u * (u * u - 3.0 * s * u + s * s);
  }

  // Gait._sole: the sole rows of foot (0 left, 1 right) at t; returns on the ground.
  bool sole(int foot, double t, Mat3 &out) const {
    const double T = period_, d = p_.duty_factor, L = p_.step_length;
    const double k = std::floor(t / T);
    const double tau = t - k * T;
    out.setZero();
    double lift, land, x0;
    if (foot == 1) {
      lift = d * T;
      land = T;
      x0 = 2.0 * L * k;
    } else {
      lift = (d - 0.5) * T;
      land = 0.5 * T;
      x0 = 2.0 * L * k - L;
      if (tau >= land) {
        out(0, 0) = x0 + 2.0 * L;
        return true;
      }
    }
    if (tau < lift) {
      out(0, 0) = x0;
      return true;
    }
    const double dur = land - lift;
    const double s = (tau - lift) / dur;
    double m[3], b[3];
    minimum_jerk(s, m);
    bump(s, b);
    const double dur2 = std::pow(dur, 2.0);
    out(0, 0) = x0 + 2.0 * L * m[0];
    out(1, 0) = 2.0 * L * m[1] / dur;
    out(2, 0) = 2.0 * L * m[2] / dur2;
    const double c = p_.clearance;
    out(0, 1) = c * b[0];
    out(1, 1) = c * b[1] / dur;
    out(2, 1) = c * b[2] / dur2;
    return false;
  }

  // ankle_from_sole: A = S + R(phi) (0, h_a) with its rate and acceleration
  static void ankle_from_sole(const Mat3 &sole, double ha, Eigen::Matrix<double, 3, 2> &out) {
    const double phi = sole(0, 2), dphi = sole(1, 2), ddphi = sole(2, 2);
    const double ra0 = ha * -std::sin(phi), ra1 = ha * std::cos(phi);
    const double era0 = -ra1, era1 = ra0;
    out(0, 0) = sole(0, 0) + ra0;
    out(0, 1) = sole(0, 1) + ra1;
    out(1, 0) = sole(1, 0) + dphi * era0;
    out(1, 1) = sole(1, 1) + dphi * era1;
    out(2, 0) = sole(2, 0) + ddphi * era0 - dphi * dphi * ra0;
    out(2, 1) = sole(2, 1) + ddphi * era1 - dphi * dphi * ra1;
  }

  // Gait.sample(t)
  void sample(double t, GaitSampleN &g) const {
    const double T = period_, d = p_.duty_factor, L = p_.step_length;
    const double w = 4.0 * kPi / T;
    const double tm = 0.5 * d * T;
    const double t_ds = 0.5 * (d - 0.5) * T;
    const double ph = w * (t - tm);
    const double c = std::cos(ph), s_ = std::sin(ph);
    const double a = p_.back_oscillation;
    double hip[3][2];
    hip[0][0] = -0.5 * L + speed_ * (t - t_ds);
    hip[0][1] = p_.ankle_height + p_.hip_height - a * (1 - c);
    hip[1][0] = speed_;
    hip[1][1] = -a * w * s_;
    hip[2][0] = 0.0;
    hip[2][1] = -a * w * w * c;
    const double at = p_.back_angle_amplitude;
    const double th[3] = {p_.back_angle + at * c, -at * w * s_, -at * w * w * c};
    const double lb = p_.back_length;
    const double ct[2] = {std::cos(th[0]), std::sin(th[0])};
    const double et[2] = {-ct[1], ct[0]};
    const double th1sq = th[1] * th[1];
    for (int i = 0; i < 2; ++i) {
      g.back(0, i) = hip[0][i] - lb * ct[i];
      g.back(1, i) = hip[1][i] - lb * th[1] * et[i];
      g.back(2, i) = hip[2][i] - lb * (th[2] * et[i] - th1sq * ct[i]);
    }
    for (int r = 0; r < 3; ++r) g.back(r, 2) = th[r];
    for (int f = 0; f < 2; ++f) {
      g.on_ground[f] = sole(f, t, g.sole[f]);
      ankle_from_sole(g.sole[f], p_.ankle_height, g.ankle[f]);
    }
    g.mode = (g.on_ground[0] && g.on_ground[1]) ? 0 : (g.on_ground[0] ? 1 : 2);
  }

  // GaitBase._stance_windows: [touch-down, lift-off) of foot in stride time
  void stance_window(int foot, double &a, double &b) const {
    const double T = period_, d = p_.duty_factor;
    if (foot == 1) {
      a = 0.0;
      b = d * T;
    } else {
      a = 0.5 * T;
      b = 0.5 * T + d * T;
    }
  }

  // GaitBase.on_ground(t)[foot]
  bool on_ground(double t, int foot) const {
    double a, b;
    stance_window(foot, a, b);
    return py_mod(t - a, period_) < b - a;
  }

  // t less the human's nearest touch-down of foot among GaitBase.events(t + T) (the Python
  // events.py landing_delay: min over the touch-downs of |t - time|, the earliest on a tie).
  double landing_delay(int foot, double t) const {
    const double T = period_;
    const double t_end = t + T;
    double a, b;
    stance_window(foot, a, b);
    bool found = false;
    double best = 0.0;
    for (long k = -1; k * T <= t_end + 1e-12; ++k) {
      const double time = k * T + a;
      if (-1e-12 <= time && time <= t_end + 1e-12) {
        const double d = t - std::max(time, 0.0);
        if (!found || std::abs(d) < std::abs(best)) best = d;
        found = true;
      }
    }
    return best;
  }

  // Whether GaitBase.events(t_end) holds a lift-off of foot at a time in (since, until]
  // (times clipped at 0 as events() does).
  bool lift_off_between(int foot, double since, double until, double t_end) const {
    const double T = period_;
    double a, b;
    stance_window(foot, a, b);
    for (long k = -1; k * T <= t_end + 1e-12; ++k) {
      const double time = k * T + b;
      if (-1e-12 <= time && time <= t_end + 1e-12) {
        const double tt = std::max(time, 0.0);
        if (since < tt && tt <= until) return true;
      }
    }
    return false;
  }

 private:
  WalkingGaitParams p_;
  double period_ = 1.2, speed_ = 0.75;
};

}  // namespace exodyn
