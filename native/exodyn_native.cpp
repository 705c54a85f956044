// exodyn._native: the native (C++) backend of exodyn, linked against Pinocchio's C++ library
// from the `pin` wheel.
//
// Keep Pinocchio-heavy code in as few translation units as sensible (this one and
// walking_bindings.cpp, the walking plant): one TU including Pinocchio's
// algorithms costs ~1 min and ~2 GB of memory to compile (see docs/native_build.md). The code
// lives in one header per mirrored Python module (types, failure, trajectory, hydraulics,
// projection, observer, linalg, leg, plant, base, high_level, regressor, middle_level,
// low_level, controller_set, config, loop), all included here; the timing API of benchmarks/
// is in timing.hpp.
//
// The closed loop of one scenario runs here in one call (Simulator.run): plant derivatives
// (rigid body through Pinocchio, constraint projection, hydraulics, interface), the RK4
// substeps, and the controllers of arc/ (FARC/FSMC, observer, C1, C2/C3 with the regressor,
// L1, projection). Every function mirrors its Python reference (named in the comments) operation
// by operation; docs/native_backend.md lists what cannot be bit-identical and why. One
// deliberate exception, for speed: the plant's Eq. (7) solve (Leg::constrained_acc) uses the
// same equations with fewer Pinocchio passes (RNEA and the contact frame's drift instead of the
// Coriolis matrix, gravity and dJ/dt); docs/benchmarks.md. The timing API of benchmarks/:
// Simulator.time_pieces / time_controller and time_rigid_body (timing.hpp).
//
// For a controller or a plant of the user's own (docs/extending.md): PlantStepper, the plant of
// one scenario advanced one control period at a time with a given command
// (plant_stepper.hpp; Simulator and PlantStepper share the plant-run core of plant_run.hpp),
// and ControllerSet, one compiled controller set stepped on given measurements
// (controller_binding.hpp); their failures raise StepFailure (step_failure.hpp). The second
// plant family, cylinder_mass: CylinderMassPlant (cylinder_mass.hpp).

#include <pinocchio/config.hpp>

#include "controller_binding.hpp"
#include "cylinder_mass.hpp"
#include "loop.hpp"
#include "plant_stepper.hpp"
#include "step_failure.hpp"
#include "timing.hpp"

using namespace nb::literals;

namespace exodyn {

// The walking family's WalkingPlant (native/walking_bindings.cpp, its own translation unit).
void bind_walking(nb::module_ &m);
// The walking controller sets' WalkingARC (native/walking_arc_bindings.cpp, its own
// translation unit; registered after bind_walking: it derives from WalkingController).
void bind_walking_arc(nb::module_ &m);

// Projection.step as a free function (arc/projection.py), for the equivalence tests.
VecX projection_step_py(const VecX &theta, const VecX &tau, double dt, const VecX &lower,
                        const VecX &upper, const VecX &rate) {
  const Eigen::Index n = theta.size();
  if (tau.size() != n || lower.size() != n || upper.size() != n || rate.size() != n)
    throw std::invalid_argument("exodyn._native.projection_step: theta, tau, lower, upper, rate "
                                "must have one common size");
  if (!(dt > 0.0)) throw std::invalid_argument("exodyn._native.projection_step: dt must be > 0");
  VecX out(n);
  try {
    projection_step(theta.data(), tau.data(), dt, lower.data(), upper.data(), rate.data(),
                    static_cast<int>(n), out.data());
  } catch (const StepFailure &e) {
    throw std::invalid_argument(e.message);
  }
  return out;
}


// The signal names and per-sample shapes of the C++ loop's logs (plant_run.hpp kPlantSignals,
// controller_set.hpp kCtrlSigNames), held to sim/model/signals.py by tests/test_native.py.
nb::dict signal_layout() {
  nb::dict plant, optional;
  for (int s = 0; s < P_COUNT; ++s) {
    const SignalSpec &sp = kPlantSignals[s];
    nb::tuple shape = sp.width == 0 ? nb::make_tuple() : nb::make_tuple(static_cast<long>(sp.width));
    (s < kFirstOptionalSignal ? plant : optional)[sp.name] = shape;
  }
  nb::list controller;
  for (int s = 0; s < C_COUNT; ++s) controller.append(kCtrlSigNames[s]);
  nb::dict d;
  d["plant"] = plant;
  d["optional"] = optional;
  d["controller"] = nb::tuple(controller);
  return d;
}

nb::dict build_info() {
  nb::dict info;
  info["pinocchio_version"] = PINOCCHIO_VERSION;  // headers compiled against
#ifdef EXODYN_PINOCCHIO_CMAKE_VERSION
  info["pinocchio_cmake_version"] = EXODYN_PINOCCHIO_CMAKE_VERSION;
#endif
  info["eigen_version"] = std::to_string(EIGEN_WORLD_VERSION) + "." +
                          std::to_string(EIGEN_MAJOR_VERSION) + "." +
                          std::to_string(EIGEN_MINOR_VERSION);
  info["nanobind_version"] = std::to_string(NB_VERSION_MAJOR) + "." +
                             std::to_string(NB_VERSION_MINOR) + "." +
                             std::to_string(NB_VERSION_PATCH);
#if defined(__clang__)
  info["compiler"] = std::string("clang ") + __clang_version__;
#elif defined(__GNUC__)
  info["compiler"] = std::string("gcc ") + __VERSION__;
#else
  info["compiler"] = "unknown";
#endif
  info["cplusplus"] = static_cast<long>(__cplusplus);
#ifdef NDEBUG
  info["ndebug"] = true;
#else
  info["ndebug"] = false;
#endif
#ifdef __FMA__
  info["fma"] = true;
#else
  info["fma"] = false;
#endif
  info["simulator_api"] = 4;  // 2: time_pieces, time_controller, time_rigid_body;
                              // 3: PlantStepper, ControllerSet, StepFailure;
                              // 4: signal_layout, CylinderMassPlant
  return info;
}

}  // namespace exodyn

NB_MODULE(_native, m) {
  using exodyn::NativeControllerSet;
  using exodyn::PlantStepper;
  using exodyn::Simulator;
  m.doc() = "exodyn native backend (C++/Pinocchio, built with nanobind)";
  exodyn::register_step_failure(m);
  exodyn::bind_walking(m);
  exodyn::bind_walking_arc(m);

  m.def("joint_space_dynamics", &exodyn::joint_space_dynamics, "urdf_path"_a, "q"_a, "v"_a,
        nb::call_guard<nb::gil_scoped_release>(),
        "Joint-space dynamics of the URDF model at (q, v), gravity (0, -9.81, 0).\n\n"
        "Returns (M, C, G): the symmetric mass matrix (crba), the Coriolis matrix\n"
        "(computeCoriolisMatrix) and the generalized gravity (computeGeneralizedGravity).");

  m.def("time_rigid_body", &exodyn::time_rigid_body, "urdf_path"_a, "q"_a, "v"_a, "tau"_a,
        "frame"_a, "n"_a,
        "Seconds per call (measured in C++, std::chrono, n calls) of crba, nonLinearEffects,\n"
        "computeGeneralizedGravity, computeCoriolisMatrix, aba and computeFrameJacobian(frame,\n"
        "LOCAL_WORLD_ALIGNED) on the URDF's model (no free-flyer), with nq, nv, njoints,\n"
        "nframes. For benchmarks/ (scaling with the degrees of freedom).");

  m.def("signal_layout", &exodyn::signal_layout,
        "The C++ loop's logged signals: {'plant': {name: per-sample shape}, 'optional': {...}\n"
        "(F_f with friction, x_v with the spool), 'controller': (names of\n"
        "ControllerSet.signals())}; () marks a scalar (logged with shape (n,)).");

  m.def("build_info", &exodyn::build_info,
        "Versions the extension was compiled against (pinocchio_version, ...).");

  m.def("projection_step", &exodyn::projection_step_py, "theta"_a, "tau"_a, "dt"_a, "lower"_a,
        "upper"_a, "rate"_a,
        "arc.projection.Projection(lower, upper, rate).step(theta, tau, dt): one forward-Euler\n"
        "step of d theta/dt = Proj(rate * tau), clamped to [lower, upper].");

  nb::class_<Simulator>(m, "Simulator",
                        "The closed loop of one scenario (sim.loop.run_python in C++). Built from\n"
                        "the config dict of sim.backends.native_config(setup).")
      .def(nb::init<const nb::dict &>(), "config"_a)
      .def("derivatives", &Simulator::derivatives, "t"_a, "state"_a, "u"_a,
           "Plant.derivatives(t, state, u) with the current plant leg.")
      .def("outputs", &Simulator::outputs, "t"_a, "state"_a, "u"_a,
           "Plant._evaluate(t, state, u)[1] as a dict (PlantOutputs field names).")
      .def("check_state", &Simulator::check_state, "t"_a, "state"_a,
           "Plant.check_state(t, state, pressure_margin); raises RuntimeError on failure.")
      .def("regressor", &Simulator::regressor, "q"_a, "dq"_a, "dx_r"_a, "ddx_r"_a,
           "reference"_a = false,
           "ConstrainedRegressor(nominal leg).evaluate(q, dq, dx_r, ddx_r) -> (f0, Y, Y_B);\n"
           "reference=True: the former five-model path (for the equivalence test).")
      .def("beta_nominal", &Simulator::beta_nominal)
      .def("controller_initialise", &Simulator::controller_initialise, "t"_a, "force_xy"_a,
           "tau_ez"_a, "q"_a, "dq"_a, "p1"_a, "p2"_a, "ControllerSet.initialise(Measurement(...)).")
      .def("controller_step", &Simulator::controller_step, "t"_a, "force_xy"_a, "tau_ez"_a, "q"_a,
           "dq"_a, "p1"_a, "p2"_a, "ControllerSet.step(Measurement(...)) -> u (V).")
      .def("controller_signals", &Simulator::controller_signals, "ControllerSet.signals().")
      .def("sensor_sequence", &Simulator::sensor_sequence, "truth"_a,
           "The run's sensors (sim.model.sensors.SensorChain) over rows of true values [F (2), tau_ez, "
           "q (3), dq (3), P1 (2), P2 (2)], noise row k for row k, a fresh chain.")
      .def("reset", &Simulator::reset,
           "Rewind to t = 0: state x0, first measurement, controller initialised, logs cleared.")
      .def("run", &Simulator::run, "n"_a,
           "Advance by up to n loop iterations (n_steps + 1 in a whole run); returns a dict with\n"
           "status (running, complete, diverged, error, interrupted), iterations, n_logged,\n"
           "periods, changes_applied (payload changes done) and, after a failure, kind, name,\n"
           "message, t, index, values.")
      .def("time_pieces", &Simulator::time_pieces, "t"_a, "states"_a, "u"_a, "n"_a,
           "Seconds per call (measured in C++, std::chrono, n calls cycling through the K\n"
           "given t (K,), states (K, 10 or 14), u (K, 2)) of the pieces of one plant derivative:\n"
           "ik, crba, coriolis, gravity, nle, jacobian, jacobian_dot, floor (just the Pinocchio\n"
           "calls one derivative makes), floor_reference (those of the Python reference's\n"
           "derivative), projection (Eq. 3 from M, C, G, J, dJ/dt),\n"
           "constrained_acc, constrained_acc_reference, derivative, derivative_reference (the\n"
           "Eq. 7 solve in the Python reference's order), regressor (C2/C3, one pass) and\n"
           "regressor_reference (the five-model path). For benchmarks/.")
      .def("time_controller", &Simulator::time_controller, "measurements"_a, "passes"_a,
           "Seconds per ControllerSet.step (C++ timing) over recorded measurements (K, 14):\n"
           "t, force_xy, tau_ez, q, dq, p1, p2; each pass re-initialises on row 0. Rewinds\n"
           "the simulator afterwards. For benchmarks/.")
      .def("logs", &Simulator::logs, "The logged signals so far (sim.loop.SIGNAL_NAMES).")
      .def("signal_layout", &Simulator::signal_layout,
           "{name: per-sample shape} of every signal this run logs (() for a scalar).")
      .def("state", &Simulator::state, "The current plant state (10,), or (14,) with the spool modelled.")
      .def_prop_ro("n_steps", &Simulator::n_steps);

  nb::class_<PlantStepper>(
      m, "PlantStepper",
      "The plant of one scenario, advanced one control period at a time with a given command\n"
      "(sim.loop.run_python without its controller). Built from the config dict of\n"
      "sim.backends.native_config(setup) (nominal_leg and controller are not read). Per period:\n"
      "measure() then advance(u). Failures raise StepFailure.")
      .def(nb::init<const nb::dict &>(), "config"_a)
      .def("reset", &PlantStepper::reset, "Rewind to t = 0 (state x0, payload changes, logs).")
      .def("measure", &PlantStepper::measure,
           "The measurement of the current period k, (t, force_xy, tau_ez, q, dq, p1, p2) as in\n"
           "arc.Measurement (sensor noise row k; for k > 0 the payload changes due at t_k first).")
      .def("advance", &PlantStepper::advance, "u"_a,
           "Log period k's plant outputs with the command u (V), then (k < n_steps) integrate\n"
           "over one period with u held (rk45 or RK4 substeps) and check the state at\n"
           "t_k + t_s; returns True while periods remain.")
      .def("logs", &PlantStepper::logs,
           "The logged plant signals so far: t, x_h, x_e, F_hm, tau_ez, q, dq, P1, P2, F_L, u, x_L\n"
      "(and F_f with friction, x_v with the spool).")
      .def("signal_layout", &PlantStepper::signal_layout,
           "{name: per-sample shape} of every plant signal this run logs (() for a scalar).")
      .def("state", &PlantStepper::state,
           "The current plant state (10,), or (14,) with the spool modelled.")
      .def("integrator_stats", &PlantStepper::integrator_stats,
           "The integrator's counters: evaluations, accepted, rejected, forced.")
      .def_prop_ro("time", &PlantStepper::time, "t_k = k t_s (s) of the current period.")
      .def_prop_ro("period", &PlantStepper::period, "The current period k (periods advanced).")
      .def_prop_ro("n_steps", &PlantStepper::n_steps)
      .def_prop_ro("changes_applied", &PlantStepper::changes_applied,
                   "How many payload changes have been applied.");

  nb::class_<NativeControllerSet>(
      m, "ControllerSet",
      "One compiled controller set (arc.ControllerSet in C++) used alone. Built from\n"
      "{'nominal_leg': ..., 'dt': ..., 'controller': ...} (arc.native_controller builds it).\n"
      "Failures raise StepFailure.")
      .def(nb::init<const nb::dict &>(), "config"_a)
      .def("initialise", &NativeControllerSet::initialise, "t"_a, "force_xy"_a, "tau_ez"_a, "q"_a,
           "dq"_a, "p1"_a, "p2"_a, "ControllerSet.initialise(Measurement(...)).")
      .def("step", &NativeControllerSet::step, "t"_a, "force_xy"_a, "tau_ez"_a, "q"_a, "dq"_a,
           "p1"_a, "p2"_a, "ControllerSet.step(Measurement(...)) -> u = [u_knee, u_hip] (V).")
      .def("signals", &NativeControllerSet::signals, "ControllerSet.signals().")
      .def_prop_ro("name", &NativeControllerSet::name)
      .def_prop_ro("dt", &NativeControllerSet::dt);

  using exodyn::CylinderMassPlant;
  nb::class_<CylinderMassPlant>(
      m, "CylinderMassPlant",
      "The cylinder_mass plant family (exodyn/cylinder_mass.py): one valve-controlled cylinder\n"
      "pushing a mass against a spring and a damper. State [x_p, v, P1, P2], command u (1,) V.\n"
      "Built from {'mass', 'spring_stiffness', 'damping', 'hydraulics' (hydraulics_config),\n"
      "'integrator' ('rk45' or 'rk4'), 'substeps', 'dt'} (optional 'tolerances', 'scale_floor').")
      .def(nb::init<const nb::dict &>(), "config"_a)
      .def("derivatives", &CylinderMassPlant::derivatives, "t"_a, "state"_a, "u"_a,
           "d(state)/dt at (t, state, u), shape (4,).")
      .def("period", &CylinderMassPlant::period, "t"_a, "state"_a, "u"_a, "dt"_a,
           "The state after one control period [t, t + dt] with u held (the configured\n"
           "integrator: rk45 error-controlled as sim.loop.integrator.Rk45, or rk4 with substeps).")
      .def("reset", &CylinderMassPlant::reset, "Integrator level and counters back to zero.")
      .def("integrator_stats", &CylinderMassPlant::integrator_stats,
           "The integrator's counters: evaluations, accepted, rejected, forced (and\n"
           "derivative_calls, the direct derivatives() calls).")
      .def_prop_ro("evaluations", &CylinderMassPlant::evaluations,
                   "Derivative evaluations made by period() so far.")
      .def_prop_ro("integrator", &CylinderMassPlant::integrator)
      .def_prop_ro("substeps", &CylinderMassPlant::substeps)
      .def_prop_ro("dt", &CylinderMassPlant::dt);
}
