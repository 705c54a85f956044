// exodyn native backend: the output differential observer (arc/observer.py).

#pragma once

#include "failure.hpp"
#include "types.hpp"

namespace exodyn {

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
  // set_rate: the rate estimate xi2 (m/s) set, xi3 zeroed (a loop started on a moving point)
  void set_rate(const Vec2 &rate) {
    state.row(1) = rate.transpose();
    state.row(2).setZero();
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
