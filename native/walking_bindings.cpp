// exodyn._native.WalkingPlant: the walking plant family's compiled plant and hybrid stepper
// (walking_plant.hpp), a translation unit of its own (compiled in parallel with
// exodyn_native.cpp). Built from the config dict of exodyn.walking.native.native_config.

#include "walk_pd.hpp"
#include "walking_config.hpp"
#include "walking_log.hpp"
#include "walking_plant.hpp"

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>

#include <chrono>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

namespace exodyn {
namespace {

WalkingConfig parse_config(const nb::dict &cfg) {
  WalkingConfig c;
  const std::string w = "";
  c.urdf = nb::cast<std::string>(witem(cfg, "urdf", w));
  const nb::object pm = witem(cfg, "payload_mass", w);
  c.payload_mass = pm.is_none() ? -1.0 : nb::cast<double>(pm);
  c.gravity = wget_f(cfg, "gravity", w);
  c.damping = wget_v(cfg, "damping", w, 9);
  c.hp = parse_hydraulics(nb::cast<nb::dict>(witem(cfg, "hydraulics", w)));
  const nb::list cyls = nb::cast<nb::list>(witem(cfg, "cylinders", w));
  if (cyls.size() != 4)
    throw std::invalid_argument(kWho + "config['cylinders'] needs 4 cylinders (left knee, "
                                       "left hip, right knee, right hip)");
  for (size_t i = 0; i < 4; ++i)
    parse_cylinder(nb::cast<nb::dict>(cyls[i]), c.hp, "['cylinders'][" + std::to_string(i) + "]",
                   c.cyl[i]);
  c.Kb = wget_v(cfg, "back_stiffness", w, 2);
  c.Bb = wget_v(cfg, "back_damping", w, 2);
  c.Kf = wget_v(cfg, "foot_stiffness", w, 2);
  c.Bf = wget_v(cfg, "foot_damping", w, 2);
  const nb::dict g = nb::cast<nb::dict>(witem(cfg, "gait", w));
  const std::string wg = "['gait']";
  WalkingGaitParams &p = c.gait;
  p.stride_period = wget_f(g, "stride_period", wg);
  p.duty_factor = wget_f(g, "duty_factor", wg);
  p.step_length = wget_f(g, "step_length", wg);
  p.clearance = wget_f(g, "clearance", wg);
  p.hip_height = wget_f(g, "hip_height", wg);
  p.back_oscillation = wget_f(g, "back_oscillation", wg);
  p.back_angle = wget_f(g, "back_angle", wg);
  p.back_angle_amplitude = wget_f(g, "back_angle_amplitude", wg);
  p.back_length = wget_f(g, "back_length", wg);
  p.ankle_height = wget_f(g, "ankle_height", wg);
  if (!(p.stride_period > 0.0))
    throw std::invalid_argument(kWho + "gait stride_period must be > 0, got " +
                                fmt("%g", p.stride_period));
  c.baumgarte = wget_f(cfg, "baumgarte", w);
  c.mu = wget_f(cfg, "friction_limit", w);
  c.clearance = wget_f(cfg, "clearance", w);
  c.dt = wget_f(cfg, "dt", w);
  c.substeps = nb::cast<long>(witem(cfg, "substeps", w));
  if (!(c.dt > 0.0) || c.substeps < 1)
    throw std::invalid_argument(kWho + "need dt > 0 and substeps >= 1, got dt = " +
                                fmt("%g", c.dt) + " s, substeps = " +
                                std::to_string(c.substeps));
  return c;
}

}  // namespace
}  // namespace exodyn

#include "walking_controller_binding.hpp"

namespace exodyn {
namespace {

// The Python-facing plant: argument checks, numpy conversions, the GIL released while
// integrating.
class PyWalkingPlant {
 public:
  explicit PyWalkingPlant(const nb::dict &cfg) : plant_(parse_config(cfg)) {}

  VecX derivatives(double t, const VecX &x, const VecX &u) {
    return VecX(plant_.rate(t, state_arg(x, "derivatives"), command_arg(u, "derivatives")));
  }

  VecX period(double t, const VecX &x, const VecX &u) {
    const WState xs = state_arg(x, "period");
    const Vec4 uu = command_arg(u, "period");
    WState out;
    {
      nb::gil_scoped_release release;
      out = plant_.period(t, xs, uu);
    }
    return VecX(out);
  }

  // The plant's outputs at (t, x, u) (plant.WalkingPlant.evaluate): weld forces of the welded
  // feet, strap forces, wearer torques, cylinder quantities, drift.
  nb::dict outputs(double t, const VecX &x, const VecX &u) {
    WOutputs o;
    plant_.evaluate(t, state_arg(x, "outputs"), command_arg(u, "outputs"), o);
    nb::dict d, weld, strap;
    for (int f = 0; f < 2; ++f) {
      if (o.welded[f]) weld[kFeet[f]] = VecX(o.weld[f]);
      strap[kFeet[f]] = VecX(o.Ff[f]);
    }
    d["rate"] = VecX(o.rate);
    d["mode"] = o.mode;
    d["weld_force"] = weld;
    d["force_back"] = VecX(o.Fb);
    d["force_foot"] = strap;
    d["tau_wearer"] = VecX(o.tau_wearer);
    d["x_l"] = VecX(o.x_l);
    d["force"] = VecX(o.force);
    d["friction"] = VecX(o.friction);
    d["torque"] = VecX(o.torque);
    d["drift"] = o.drift;
    return d;
  }

  // One sample's logged plant signals (WalkingPlant.log_sample's names and order) and the
  // measurement's ground normal forces foot_force (left, right), from one evaluation.
  nb::dict sample(double t, const VecX &x, const VecX &u) {
    const WState xs = state_arg(x, "sample");
    const Vec4 uu = command_arg(u, "sample");
    WOutputs o;
    plant_.evaluate(t, xs, uu, o);
    std::vector<double> row(kPlantLogWidth);
    plant_row(t, xs, uu, o, spool(), plant_.i_spool, row.data());
    nb::dict d = log_dict(row, 1, kPlantLog, kPlantLogCount, kPlantLogWidth);
    nb::dict out;
    for (auto item : d) {
      const std::string name = nb::cast<std::string>(item.first);
      if (name == "t" || name == "mode" || name == "drift")
        out[item.first] = nb::cast<VecX>(item.second)[0];
      else
        out[item.first] = VecX(nb::cast<MatXR>(item.second).row(0).transpose());
    }
    out["foot_force"] = VecX(Vec2(o.welded[0] ? o.weld[0][1] : 0.0,
                                  o.welded[1] ? o.weld[1][1] : 0.0));
    return out;
  }

  // One control period of the loop with a compiled walking controller (walk-pd, a walking
  // set; sim.loop.run_loop's order): the
  // measurement at (t, x), the controller's step (initialised first when `first`), the
  // command saturated at +-u_max, the sample logged into the controller's log, then (with
  // `advance`) the plant's period. Returns the state at t + dt (x itself without `advance`).
  // The controller reads the measurement's terms when its model is the plant's (the same
  // numbers it would compute). The wall time of each part is summed (cycle_times).
  VecX cycle(double t, const VecX &x, PyWalkingController &ctrl, bool first, bool advance,
             double pressure_margin) {
    const WState xs = state_arg(x, "cycle");
    WState out;
    {
      nb::gil_scoped_release release;
      using clock = std::chrono::steady_clock;
      const auto t0 = clock::now();
      WOutputs &o = cycle_out_;
      plant_.evaluate(t, xs, Vec4::Zero(), o);
      WalkMeasurement m;
      m.t = t;
      m.q = xs.segment<9>(0);
      m.v = xs.segment<9>(9);
      m.p1 = xs.segment<4>(18);
      m.p2 = xs.segment<4>(22);
      m.foot_force = Vec2(o.welded[0] ? o.weld[0][1] : 0.0, o.welded[1] ? o.weld[1][1] : 0.0);
      m.force_back = o.Fb;
      m.force_foot[0] = o.Ff[0];
      m.force_foot[1] = o.Ff[1];
      if (plant_.model().same_as(ctrl.model())) m.terms = &plant_.last_terms();
      const auto t1 = clock::now();
      Vec4 cmd;
      try {
        if (first) ctrl.initialise(m, plant_.config().dt);
        cmd = ctrl.step(m);
      } catch (const StepFailure &e) {
        throw std::runtime_error("simulation:t = " + wfmt("%.6f", t) + " s: controller " +
                                 ctrl.name() + " raised: " + e.message);
      }
      if (!cmd.allFinite())
        throw std::runtime_error(
            "nonfinite:controller " + ctrl.name() + " produced a non-finite valve command [" +
            wfmt("%g", cmd[0]) + ", " + wfmt("%g", cmd[1]) + ", " + wfmt("%g", cmd[2]) + ", " +
            wfmt("%g", cmd[3]) + "] at t = " + wfmt("%g", t) + " s");
      const double lim = ctrl.valve_limit();
      Vec4 u;
      for (int i = 0; i < 4; ++i) {
        const double up = (cmd[i] >= -lim) ? cmd[i] : -lim;  // np.clip
        u[i] = (up <= lim) ? up : lim;
      }
      const auto t2 = clock::now();
      const size_t at = ctrl.plant_rows.size();
      ctrl.plant_rows.resize(at + kPlantLogWidth);
      plant_row(t, xs, u, o, spool(), plant_.i_spool, ctrl.plant_rows.data() + at);
      ctrl.record_controller();
      ++ctrl.rows;
      const auto t3 = clock::now();
      const long before = plant_.evaluations;
      if (advance) plant_.prime_step_start(t, xs, u, o);
      out = advance ? plant_.period(t, xs, u) : xs;
      const auto t4 = clock::now();
      state_ok_ = plant_.state_clearly_valid(out, pressure_margin);
      const auto t5 = clock::now();
      auto sec = [](auto a, auto b) { return std::chrono::duration<double>(b - a).count(); };
      times_.measurement += sec(t0, t1);
      times_.controller += sec(t1, t2);
      times_.log += sec(t2, t3);
      times_.period += sec(t3, t4);
      times_.check += sec(t4, t5);
      times_.period_evaluations += plant_.evaluations - before;
      ++times_.cycles;
    }
    return VecX(out);
  }

  // Up to n advancing cycles from the period k0 (t = k dt, k = k0, k0 + 1, ...; the loop's
  // own arithmetic), the first initialising the controller when `first`; stops after a cycle
  // whose state is not clearly within check_state's ranges (state_ok false) or that recorded
  // a contact event or a flag, so that the caller checks and collects them. Returns (state,
  // cycles done); last_cycle_time is the t of the last cycle begun (an error's time).
  nb::tuple cycles(long k0, double dt, const VecX &x, PyWalkingController &ctrl, bool first,
                   long n, double pressure_margin) {
    if (n < 1) throw std::invalid_argument(kWho + "cycles: need n >= 1");
    VecX xs = x;
    long done = 0;
    const size_t events0 = plant_.events.size();
    const bool flag0 = static_cast<bool>(plant_.flag);
    while (done < n) {
      last_cycle_time_ = static_cast<double>(k0 + done) * dt;
      xs = cycle(last_cycle_time_, xs, ctrl, first && done == 0, true, pressure_margin);
      ++done;
      if (!state_ok_ || plant_.events.size() != events0 || static_cast<bool>(plant_.flag) != flag0)
        break;
    }
    return nb::make_tuple(xs, done);
  }
  double last_cycle_time() const { return last_cycle_time_; }

  // The summed wall time (s) of each part of the cycles so far: the measurement (one
  // evaluation), the controller (walk-pd's step and the saturation), the log, the period
  // (its RK4 steps and events) and the compiled state check; the cycles and the evaluations
  // made inside the periods.
  nb::dict cycle_times() const {
    nb::dict d;
    d["measurement"] = times_.measurement;
    d["controller"] = times_.controller;
    d["log"] = times_.log;
    d["period"] = times_.period;
    d["check"] = times_.check;
    d["cycles"] = times_.cycles;
    d["period_evaluations"] = times_.period_evaluations;
    return d;
  }

  nb::dict weld_forces(double t, const VecX &x, const VecX &u) {
    return nb::cast<nb::dict>(outputs(t, x, u)["weld_force"]);
  }

  bool lift_allowed(double t, const VecX &x, const std::string &foot) {
    return plant_.lift_allowed(t, state_arg(x, "lift_allowed"), foot_arg(foot));
  }

  nb::list events() const {
    static const char *kinds[3] = {"lift-off", "lift-off", "touch-down"};
    nb::list out;
    for (const WEvent &e : plant_.events) {
      nb::dict d;
      d["time"] = e.time;
      d["kind"] = kinds[e.kind];
      d["foot"] = kFeet[e.foot];
      d["impact_loss"] = e.impact_loss;
      if (e.has_landing) d["landing_error"] = e.landing_error;
      if (e.has_landing) d["landing_delay"] = e.landing_delay;
      if (e.kind == 1) d["flag"] = "pull";
      out.append(d);
    }
    return out;
  }

  nb::object flag() const {
    if (!plant_.flag) return nb::none();
    return nb::make_tuple(plant_.flag->first, plant_.flag->second);
  }

  void reset() {
    plant_.events.clear();
    plant_.flag.reset();
  }

  // Seconds per call (std::chrono, n calls at (t, x, u)) of: floor (pinocchio::computeAllTerms
  // + updateFramePlacements, the Pinocchio calls of the Python reference), terms (the
  // derivative's own pass, computeAllTerms' recursion less what the plant does not read, with
  // the five frames' Jacobians and classical accelerations: WalkingModelN::terms) and
  // derivative
  // (the whole state rate). For benchmarks/.
  nb::dict time_pieces(double t, const VecX &x, const VecX &u, long n) {
    if (n < 1) throw std::invalid_argument(kWho + "time_pieces: need n >= 1");
    const WState xs = state_arg(x, "time_pieces");
    const Vec4 uu = command_arg(u, "time_pieces");
    Eigen::Matrix<double, 10, 1> q;
    Vec9 v;
    WalkingModelN::pinocchio_state(xs, q, v);
    const WalkingModelN &m = plant_.model();
    WTerms terms;
    WOutputs o;
    double sink = 0.0;
    auto timed = [&](auto &&fn) {
      const auto t0 = std::chrono::steady_clock::now();
      for (long i = 0; i < n; ++i) fn();
      const auto t1 = std::chrono::steady_clock::now();
      return std::chrono::duration<double>(t1 - t0).count() / static_cast<double>(n);
    };
    double floor = 0.0, tterms = 0.0, deriv = 0.0;
    {
      nb::gil_scoped_release release;
      const long before = plant_.evaluations;
      floor = timed([&] {
        pinocchio::computeAllTerms(m.model, m.data, q, v);
        pinocchio::updateFramePlacements(m.model, m.data);
        sink += m.data.M(0, 0);
      });
      tterms = timed([&] {
        m.terms(q, v, terms);
        sink += terms.M(0, 0);
      });
      deriv = timed([&] {
        plant_.evaluate(t, xs, uu, o);
        sink += o.rate[9];
      });
      plant_.evaluations = before;
    }
    nb::dict d;
    d["floor"] = floor;
    d["terms"] = tterms;
    d["derivative"] = deriv;
    d["checksum"] = sink;
    return d;
  }

  long evaluations() const { return plant_.evaluations; }
  bool state_ok() const { return state_ok_; }
  int state_size() const { return plant_.state_size; }
  double total_mass() const { return plant_.model().total_mass(); }

 private:
  WalkingPlantN plant_;

  bool spool() const { return plant_.state_size == 45; }
  bool state_ok_ = false;
  WOutputs cycle_out_;  // the measurement's outputs (cycle)
  double last_cycle_time_ = 0.0;  // the t of the last cycle begun by cycles()
  struct CycleTimes {
    double measurement = 0.0, controller = 0.0, log = 0.0, period = 0.0, check = 0.0;
    long cycles = 0, period_evaluations = 0;
  } times_;

  WState state_arg(const VecX &x, const char *what) const {
    if (x.size() != plant_.state_size)
      throw std::invalid_argument(kWho + what + ": state has " + std::to_string(x.size()) +
                                  " entries, expected " + std::to_string(plant_.state_size));
    return WState(x);
  }
  static Vec4 command_arg(const VecX &u, const char *what) {
    if (u.size() != 4)
      throw std::invalid_argument(kWho + what + ": u has " + std::to_string(u.size()) +
                                  " entries, expected 4 (V)");
    return Vec4(u);
  }
  static int foot_arg(const std::string &foot) {
    if (foot == "left") return 0;
    if (foot == "right") return 1;
    throw std::invalid_argument(kWho + "foot = '" + foot + "'; allowed: left, right");
  }
};

}  // namespace

void bind_walking_controller(nb::module_ &m) {
  nb::class_<PyWalkingController>(
      m, "WalkingController",
      "A compiled walking controller (WalkPD, WalkingARC) with the log of a run stepped by\n"
      "WalkingPlant.cycle.")
      .def("logs", &PyWalkingController::logs,
           "The logged samples so far: the plant's signals (log_sample's order), then the\n"
           "controller's (signal_names()); arrays (n,) or (n, k).")
      .def("clear", &PyWalkingController::clear, "Forget the logged samples.")
      .def("reserve", &PyWalkingController::reserve, "n"_a, "Room for n logged samples.")
      .def("signal_names", &PyWalkingController::signal_names,
           "The controller's own logged signals, in the log's order.")
      .def_prop_ro("name", &PyWalkingController::name, "The controller set's name.")
      .def_prop_ro("rows", [](const PyWalkingController &p) { return p.rows; },
                   "Samples logged.");
}

void bind_walking(nb::module_ &m) {
  bind_walking_controller(m);
  nb::class_<PyWalkPD, PyWalkingController>(
      m, "WalkPD",
      "walk-pd (arc.walk_pd.WalkPD) in C++, with the log of a run stepped by\n"
      "WalkingPlant.cycle (logs: the plant's signals, then tau_g, mode_estimate, tau_d, F_Ld,\n"
      "u_cmd). Built from arc.walk_pd.WalkPD.native_config().")
      .def(nb::init<const nb::dict &>(), "config"_a)
      .def("support", &PyWalkPD::support, "t"_a, "q"_a, "v"_a, "feet"_a, "dynamic"_a,
           "(A, b) of WalkPD.support at (t, q, v) for feet 'both', 'left' or 'right'.");
  nb::class_<PyWalkingPlant>(
      m, "WalkingPlant",
      "The walking plant family (exodyn.walking.plant.WalkingPlant) and its hybrid stepper\n"
      "(exodyn.walking.events.HybridStepper) in C++. Built from the dict of\n"
      "exodyn.walking.native.native_config. Contact failures raise RuntimeError('contact:<status>:"
      "<message>').")
      .def(nb::init<const nb::dict &>(), "config"_a)
      .def("derivatives", &PyWalkingPlant::derivatives, "t"_a, "state"_a, "u"_a,
           "d(state)/dt at (t, state, u) within the state's contact mode.")
      .def("period", &PyWalkingPlant::period, "t"_a, "state"_a, "u"_a,
           "The state one control period after (t, state) with u held: substeps RK4 steps,\n"
           "the contact events located inside them.")
      .def("outputs", &PyWalkingPlant::outputs, "t"_a, "state"_a, "u"_a,
           "The plant's outputs at (t, state, u) (WalkingPlant.evaluate).")
      .def("sample", &PyWalkingPlant::sample, "t"_a, "state"_a, "u"_a,
           "One sample's logged plant signals (WalkingPlant.log_sample) and foot_force (the\n"
           "ground normal force per foot, N), from one evaluation.")
      .def("cycle", &PyWalkingPlant::cycle, "t"_a, "state"_a, "controller"_a, "first"_a,
           "advance"_a, "pressure_margin"_a,
           "One control period with a compiled walking controller (WalkPD, WalkingARC):\n"
           "measure, step (initialise first),\n"
           "saturate, log into the controller's log, then (advance) the plant's period;\n"
           "state_ok tells whether the state returned clearly passes check_state.")
      .def("cycles", &PyWalkingPlant::cycles, "k0"_a, "dt"_a, "state"_a, "controller"_a,
           "first"_a, "n"_a, "pressure_margin"_a,
           "Up to n advancing cycles from period k0 (t = k dt), stopping after one whose state\n"
           "is not clearly valid (state_ok) or that recorded an event or a flag: (state, done).")
      .def_prop_ro("last_cycle_time", &PyWalkingPlant::last_cycle_time,
                   "The t (s) of the last cycle begun by cycles().")
      .def("cycle_times", &PyWalkingPlant::cycle_times,
           "The summed wall time (s) of the cycles' parts: measurement, controller, log,\n"
           "period, check; cycles, period_evaluations.")
      .def_prop_ro("state_ok", &PyWalkingPlant::state_ok,
                   "Whether the last cycle's state is within check_state's ranges with room "
                   "(False: run the Python check).")
      .def("weld_forces", &PyWalkingPlant::weld_forces, "t"_a, "state"_a, "u"_a,
           "{foot: (tangential, normal, moment)} of the welded feet (N, N, N m).")
      .def("lift_allowed", &PyWalkingPlant::lift_allowed, "t"_a, "state"_a, "foot"_a,
           "WalkingPlant.lift_allowed.")
      .def("events", &PyWalkingPlant::events,
           "The contact events so far: dicts time, kind, foot, impact_loss, landing_error?, "
           "flag?.")
      .def("flag", &PyWalkingPlant::flag, "(status, message) of the first flagged event, or None.")
      .def("reset", &PyWalkingPlant::reset, "Clear the events and the flag.")
      .def("time_pieces", &PyWalkingPlant::time_pieces, "t"_a, "state"_a, "u"_a, "n"_a,
           "Seconds per call (C++ timing) of floor (computeAllTerms + updateFramePlacements),\n"
           "terms (with the frames' Jacobians and accelerations) and derivative. For "
           "benchmarks/.")
      .def_prop_ro("evaluations", &PyWalkingPlant::evaluations,
                   "Derivative evaluations made so far.")
      .def_prop_ro("state_size", &PyWalkingPlant::state_size)
      .def_prop_ro("total_mass", &PyWalkingPlant::total_mass, "Sum of every body's mass (kg).");
}

}  // namespace exodyn
