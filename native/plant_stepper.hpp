// exodyn native backend: the plant of one scenario stepped one control period at a time with a
// command given from outside (sim/loop.py run_python with the controller taken out), so that a
// controller written in Python (arc.Controller) runs on the compiled plant.
//
// PlantStepper takes the config dict of the Simulator (sim.backends.native_config; its
// "nominal_leg" and "controller" entries are not read): the plant run of plant_run.hpp, one
// period per measure() / advance(u) pair.

#pragma once

#include "plant_run.hpp"

#include <string>

namespace exodyn {

class PlantStepper {
 public:
  explicit PlantStepper(const nb::dict &cfg) : run_(cfg, "PlantStepper") { reset(); }
  PlantStepper(const PlantStepper &) = delete;
  PlantStepper &operator=(const PlantStepper &) = delete;

  // Rewind to t = 0: state x0, payload changes undone, sensor delay lines emptied, logs
  // cleared.
  void reset() {
    run_.reset();
    measured_ = -1;
  }

  // The measurement of period k (sim/loop/reference.py measure): for k > 0 the payload changes
  // due at t_k are applied first (at k = 0 the reference measures the plant it starts with).
  // Returns (t, force_xy, tau_ez, q, dq, p1, p2), the fields of arc.Measurement. Throws
  // StepFailure.
  nb::tuple measure() {
    const long k = run_.period();
    if (k > run_.n_steps())
      throw std::invalid_argument("exodyn._native.PlantStepper.measure: the run is over (" +
                                  std::to_string(run_.n_steps()) + " periods advanced)");
    if (measured_ != k) {  // measured already: the same sample (the delay lines advance once)
      if (k > 0) run_.apply_changes(run_.time());
      run_.measure();
      measured_ = k;
    }
    const Measurement &m = run_.measurement();
    return nb::make_tuple(m.t, m.force_xy, m.tau_ez, m.q, m.dq, m.p1, m.p2);
  }

  // Period k with the command u (V) held: the payload changes due at t_k, the log of the
  // measured period's plant outputs and u, then (k < n_steps) the integration over
  // [t_k, t_k + t_s] and Plant.check_state at t_k + t_s. The last period (k = n_steps) only
  // logs. Returns True while periods remain. Throws StepFailure (the log of period k is kept).
  bool advance(const Vec2 &u) {
    const long k = run_.period();
    if (measured_ != k)
      throw std::invalid_argument("exodyn._native.PlantStepper.advance: call measure() for "
                                  "period " + std::to_string(k) + " first");
    run_.apply_changes(run_.time());
    run_.log(u);
    if (k == run_.n_steps()) {
      run_.end_period();
      return false;
    }
    try {
      nb::gil_scoped_release release;
      run_.integrate(u);
    } catch (...) {
      run_.end_period();
      throw;
    }
    run_.end_period();
    return true;
  }

  nb::dict logs() const {
    nb::dict d;
    run_.logs(d);
    return d;
  }
  nb::dict signal_layout() const {
    nb::dict d;
    run_.layout(d);
    return d;
  }

  double time() const { return run_.time(); }
  long period() const { return run_.period(); }
  long n_steps() const { return run_.n_steps(); }
  long changes_applied() const { return run_.changes_applied(); }
  VecX state() const { return VecX(run_.state()); }
  nb::dict integrator_stats() const {
    nb::dict d;
    run_.integrator_stats(d);
    return d;
  }

 private:
  PlantRun run_;
  long measured_ = -1;
};

}  // namespace exodyn
