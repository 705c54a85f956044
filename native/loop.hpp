// exodyn native backend: one scenario's closed loop, the Simulator (sim/loop/reference.py).

#pragma once

#include "config.hpp"
#include "controller_config.hpp"
#include "controller_set.hpp"
#include "step_failure.hpp"
#include "plant_run.hpp"

#include <chrono>
#include <memory>
#include <string>
#include <vector>

namespace exodyn {

// ---------------------------------------------------------------------------------------------
// The simulator: one scenario's closed loop (sim/loop/reference.py run_python): the plant run
// (plant_run.hpp) with the compiled controller set stepped on its measurements.
// ---------------------------------------------------------------------------------------------
class Simulator {
 public:
  explicit Simulator(const nb::dict &cfg) : run_(cfg, "Simulator") {
    nominal_ = std::make_unique<Leg>(parse_leg(get_d(cfg, "nominal_leg", ""), "nominal_leg"));
    parse_controller_set(get_d(cfg, "controller", ""), nominal_.get(), run_.dt(), ctrl_);
    reset();
    ctrl_.visit_signals([&](int s, const auto &v) {
      ctrl_logs_[static_cast<size_t>(s)].width = static_cast<size_t>(v.size());
    });
  }

  // --- single pieces, for the equivalence tests -------------------------------------------
  // the plant state from Python: 10 entries, 14 with the spool (Plant.state_size)
  State state_arg(const VecX &x, const char *what) const {
    if (x.size() != run_.plant.n_state())
      throw std::invalid_argument(std::string("exodyn._native.Simulator.") + what + ": state has " +
                                  std::to_string(x.size()) + " entries, expected " +
                                  std::to_string(run_.plant.n_state()));
    return State(x);
  }

  VecX derivatives(double t, const VecX &x, const Vec2 &u) {
    const State xs = state_arg(x, "derivatives");
    State d;
    call_guarded([&] { run_.plant.evaluate(t, xs, u, d, nullptr); });
    return VecX(d);
  }

  nb::dict outputs(double t, const VecX &x, const Vec2 &u) {
    const State xs = state_arg(x, "outputs");
    State d;
    PlantOutputs o;
    call_guarded([&] { run_.plant.evaluate(t, xs, u, d, &o); });
    nb::dict r;
    r["x_e"] = o.x_e;
    r["dx_e"] = o.dx_e;
    r["q"] = o.q;
    r["dq"] = o.dq;
    r["x_h"] = o.x_h;
    r["dx_h"] = o.dx_h;
    r["force_xy"] = o.force_xy;
    r["tau_ez"] = o.tau_ez;
    r["p1"] = o.p1;
    r["p2"] = o.p2;
    r["cylinder_force"] = o.cylinder_force;
    r["piston_position"] = o.piston_position;
    r["ddx_ez"] = o.ddx_ez;
    r["friction_force"] = o.friction_force;
    r["valve_position"] = o.valve_position;
    return r;
  }

  void check_state(double t, const VecX &x) {
    const State xs = state_arg(x, "check_state");
    call_guarded([&] { run_.plant.check_state(t, xs, run_.pressure_margin()); });
  }

  std::tuple<Vec2, Eigen::Matrix<double, 2, 4>, Eigen::Matrix<double, 2, 3>> regressor(
      const Vec3 &q, const Vec3 &dq, const Vec2 &dx_r, const Vec2 &ddx_r, bool reference) {
    if (!ctrl_.middle.regressor)
      throw std::invalid_argument("exodyn._native.Simulator.regressor: the controller set has no "
                                  "regressor (C1); build the simulator with c2 or c3");
    Vec2 f0;
    Eigen::Matrix<double, 2, 4> Y;
    Eigen::Matrix<double, 2, 3> Y_B;
    Mat3 J, dJ;
    ctrl_.leg->kin(q, dq, J, dJ);
    if (reference)
      ctrl_.middle.regressor->evaluate_reference(q, dq, dx_r, ddx_r, J, dJ, f0, Y, Y_B);
    else
      ctrl_.middle.regressor->evaluate(q, dq, dx_r, ddx_r, J, dJ, f0, Y, Y_B);
    return {f0, Y, Y_B};
  }

  Vec4 beta_nominal() const {
    return ctrl_.middle.regressor ? ctrl_.middle.regressor->beta_nominal : Vec4::Zero();
  }

  void controller_initialise(double t, const Vec2 &F, double tau_ez, const Vec3 &q,
                             const Vec3 &dq, const Vec2 &p1, const Vec2 &p2) {
    const Measurement m{t, F, tau_ez, q, dq, p1, p2};
    call_guarded([&] { ctrl_.initialise(m); });
  }

  Vec2 controller_step(double t, const Vec2 &F, double tau_ez, const Vec3 &q, const Vec3 &dq,
                       const Vec2 &p1, const Vec2 &p2) {
    const Measurement m{t, F, tau_ez, q, dq, p1, p2};
    Vec2 u;
    call_guarded([&] { u = ctrl_.step(m); });
    return u;
  }

  nb::dict controller_signals() const { return controller_signals_dict(ctrl_); }
  // sim/model/sensors.py SensorChain.apply over a sequence of true values, with a fresh copy of the
  // run's sensors (noise row k for row k): rows [F (2), tau_ez, q (3), dq (3), P1 (2), P2 (2)].
  MatXR sensor_sequence(const MatXR &truth) const {
    if (truth.cols() != 13)
      throw std::invalid_argument("exodyn._native.Simulator.sensor_sequence: need 13 columns");
    const Sensors &sensors = run_.sensors();
    if (sensors.noise_active && truth.rows() > sensors.samples.rows())
      throw std::invalid_argument("exodyn._native.Simulator.sensor_sequence: more rows than noise samples");
    Sensors s = sensors;
    s.reset();
    MatXR out(truth.rows(), 13);
    for (Eigen::Index k = 0; k < truth.rows(); ++k) {
      const auto r = truth.row(k);
      Vec2 F(r[0], r[1]), p1(r[9], r[10]), p2(r[11], r[12]);
      double tau = r[2];
      Vec3 q(r[3], r[4], r[5]), dq(r[6], r[7], r[8]);
      s.apply(static_cast<long>(k), F, tau, q, dq, p1, p2);
      out.row(k) << F[0], F[1], tau, q[0], q[1], q[2], dq[0], dq[1], dq[2], p1[0], p1[1], p2[0], p2[1];
    }
    return out;
  }

  // --- timing, for benchmarks/ (defined in timing.hpp) ----------------------------------
  nb::dict time_pieces(const VecX &times, const MatXR &states, const MatXR &inputs, long n);
  double time_controller(const MatXR &meas, long passes);


  // --- the closed loop -------------------------------------------------------------------
  // Start a run: the plant run rewound (plant_run.hpp), first measurement (noise row 0),
  // controller initialised, logs cleared.
  void reset() {
    run_.reset();
    status_ = "running";
    failure_.reset();
    for (auto &v : ctrl_logs_) {
      v.data.clear();
      v.data.reserve(static_cast<size_t>(run_.n_steps() + 1) * 4);
    }
    call_guarded([&] { ctrl_.initialise(run_.measure()); });
  }

  // Advance by up to n iterations of the loop of run_python (measure, control, log, integrate,
  // check); iteration k = n_steps only logs. Checks for Ctrl-C every 64 iterations.
  nb::dict run(long n) {
    {
      nb::gil_scoped_release release;
      run_impl(n);
    }
    const long k = run_.period();
    nb::dict r;
    r["status"] = status_;
    r["iterations"] = k;
    r["n_logged"] = static_cast<long>(run_.n_logged());
    r["changes_applied"] = run_.changes_applied();
    r["periods"] = std::min(k, run_.n_steps()) -
                   ((status_ == "diverged" || status_ == "error") ? 1 : 0);
    run_.integrator_stats(r);
    if (failure_) {
      const nb::dict f = failure_report(*failure_);
      for (auto [key, value] : f) r[key] = value;
    }
    return r;
  }

  nb::dict logs() const {
    nb::dict d;
    run_.logs(d);
    for (int s = 0; s < C_COUNT; ++s)
      d[kCtrlSigNames[s]] = ctrl_logs_[static_cast<size_t>(s)].array(run_.n_logged());
    return d;
  }

  // The per-sample shape of each logged signal: the plant's, then the controller set's.
  nb::dict signal_layout() const {
    nb::dict d;
    run_.layout(d);
    controller_signal_layout(ctrl_, d);
    return d;
  }

  VecX state() const { return VecX(run_.state()); }
  long n_steps() const { return run_.n_steps(); }

 private:
  PlantRun run_;
  std::unique_ptr<Leg> nominal_;  // the controllers' leg
  ControllerSet ctrl_;
  std::string status_ = "running";
  std::unique_ptr<StepFailure> failure_;
  std::array<SignalLog, C_COUNT> ctrl_logs_;

  template <typename F>
  static void call_guarded(F &&f) {
    try {
      f();
    } catch (const StepFailure &e) {
      if (e.kind == "parameter")  // an initial estimate outside its bounds: ValueError
        throw std::invalid_argument("exodyn._native: " + e.kind + ": " + e.message);
      throw std::runtime_error("exodyn._native: " + e.kind + ": " + e.message);
    }
  }

  void run_impl(long n) {
    long done = 0;
    while (status_ == "running" && done < n) {
      const long k = run_.period();
      const double t = run_.time();
      run_.apply_changes(t);
      try {
        if (k > 0) run_.measure();
        const Vec2 u = ctrl_.step(run_.measurement());
        run_.log(u);
        ctrl_.visit_signals(
            [&](int s, const auto &v) { ctrl_logs_[static_cast<size_t>(s)].push(v); });
        if (k == run_.n_steps()) {
          status_ = "complete";
          run_.end_period();
          break;
        }
        run_.integrate(u);
      } catch (const StepFailure &e) {
        failure_ = std::make_unique<StepFailure>(e);
        // run_python reports a failure inside the period from t (t = k dt, its message's
        // time): a kinematics, observer or projection failure carries no time of its own
        if (e.kind != "state") failure_->t = t;
        status_ = (e.kind == "state") ? "diverged" : "error";
        run_.end_period();
        break;
      }
      run_.end_period();
      ++done;
      if ((run_.period() & 63) == 0) {
        nb::gil_scoped_acquire acquire;
        if (PyErr_CheckSignals() != 0) {
          PyErr_Clear();
          status_ = "interrupted";
        }
      }
    }
  }
};

}  // namespace exodyn
