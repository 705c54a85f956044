// exodyn native backend: the sensors of one run, bias, noise, quantisation and delay (sim/model/sensors.py).

#pragma once

#include "types.hpp"

#include <array>
#include <cmath>
#include <deque>

namespace exodyn {

// One measured quantity (sim/model/sensors.py SensorSpec and SensorChain._one, docs/design.md §8):
//   y_k = Q_r(v_k + b + sigma w_k),  Q_r(x) = r nearbyint(x / r) (r = 0: x),  m_k = y_max(k-d, 0)
// nearbyint rounds ties to even in the default rounding mode, as numpy.rint.
struct SensorChannel {
  double noise = 0.0, bias = 0.0, resolution = 0.0;
  long delay = 0;
  int first = 0;  // first column of the quantity in a sample's noise draw (NOISE_LAYOUT)
  std::deque<VecX> line;  // the last delay + 1 processed samples

  bool exact() const { return noise == 0.0 && bias == 0.0 && resolution == 0.0 && delay == 0; }

  void reset() { line.clear(); }

  // The measured value of sample k from the true value v; w = the sample's noise draw or null.
  VecX apply(const VecX &v, const double *w) {
    if (exact()) return v;
    VecX y = v;
    if (bias != 0.0)
      for (Eigen::Index i = 0; i < y.size(); ++i) y[i] = y[i] + bias;
    if (w != nullptr && noise > 0.0)
      for (Eigen::Index i = 0; i < y.size(); ++i) y[i] = y[i] + noise * w[first + i];
    if (resolution != 0.0)
      for (Eigen::Index i = 0; i < y.size(); ++i) y[i] = resolution * std::nearbyint(y[i] / resolution);
    if (delay == 0) return y;
    line.push_back(y);
    if (static_cast<long>(line.size()) > delay + 1) line.pop_front();
    return line.front();
  }
};

// The five quantities (sim/model/sensors.py SENSOR_QUANTITIES order: force, position, velocity,
// pressure, torque) and the run's noise draws, one row per sample (noise_width columns).
struct Sensors {
  enum { FORCE, POSITION, VELOCITY, PRESSURE, TORQUE, COUNT };
  std::array<SensorChannel, COUNT> ch;
  bool noise_active = false;
  MatXR samples;  // (n_steps + 1, 12 or 13) when noise_active

  void reset() {
    for (auto &c : ch) c.reset();
  }

  // sim/model/sensors.py SensorChain.apply for sample k (in place on the measured quantities).
  void apply(long k, Vec2 &force, double &tau, Vec3 &q, Vec3 &dq, Vec2 &p1, Vec2 &p2) {
    const double *w = noise_active ? samples.row(k).data() : nullptr;
    if (!ch[FORCE].exact()) force = ch[FORCE].apply(force, w);
    if (!ch[TORQUE].exact()) {
      VecX t(1);
      t[0] = tau;
      tau = ch[TORQUE].apply(t, w)[0];
    }
    if (!ch[POSITION].exact()) q = ch[POSITION].apply(q, w);
    if (!ch[VELOCITY].exact()) dq = ch[VELOCITY].apply(dq, w);
    if (!ch[PRESSURE].exact()) {
      VecX p(4);
      p << p1[0], p1[1], p2[0], p2[1];
      const VecX m = ch[PRESSURE].apply(p, w);
      p1 = m.head<2>();
      p2 = m.tail<2>();
    }
  }
};

}  // namespace exodyn
