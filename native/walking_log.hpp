// exodyn native backend: the compiled walking controllers' common binding base
// (exodyn._native.WalkingController: WalkPD and WalkingARC derive from it) and the log of a
// run stepped by WalkingPlant.cycle: per sample the plant's signals
// (exodyn.walking.plant.WalkingPlant.log_sample's names and order), then the controller's
// (its own table, in the order of the Python controller's signals()). Shared by the
// translation units walking_bindings.cpp and walking_arc_bindings.cpp.

#pragma once

#include "walking_measurement.hpp"
#include "walking_model.hpp"

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/string.h>

#include <stdexcept>
#include <string>
#include <vector>

namespace exodyn {

namespace nb = nanobind;

// One logged signal: name, entries (0: a scalar, logged (n,); k: logged (n, k)).
struct LogField {
  const char *name;
  int width;
};
inline constexpr LogField kPlantLog[] = {
    {"t", 0},           {"q", 9},           {"v", 9},          {"P1", 4},
    {"P2", 4},          {"u", 4},           {"F_back", 2},     {"F_foot_left", 2},
    {"F_foot_right", 2}, {"grf_left", 2},   {"grf_right", 2},  {"mode", 0},
    {"tau_wearer", 2},  {"drift", 0},       {"x_h_back", 2},   {"x_h_foot_left", 2},
    {"x_h_foot_right", 2}, {"F_L", 4},      {"x_L", 4},        {"F_f", 4},
    {"x_v", 4}};
constexpr int log_width(const LogField *f, int n) {
  int w = 0;
  for (int i = 0; i < n; ++i) w += f[i].width ? f[i].width : 1;
  return w;
}
inline constexpr int kPlantLogCount = 21;
inline constexpr int kPlantLogWidth = log_width(kPlantLog, kPlantLogCount);
static_assert(kPlantLogWidth == 67, "the plant log's layout");

// One sample's plant signals (log_sample's order) from the outputs at (t, x) (the forces do
// not depend on u: the valves move the pressures' rates only) and the command u
inline void plant_row(double t, const WState &x, const Vec4 &u, const WOutputs &o, bool spool,
                      int i_spool, double *r) {
  int k = 0;
  auto put = [&](const auto &v, int n) {
    for (int i = 0; i < n; ++i) r[k++] = v[i];
  };
  r[k++] = t;
  put(x.segment<9>(0), 9);
  put(x.segment<9>(9), 9);
  put(x.segment<4>(18), 4);
  put(x.segment<4>(22), 4);
  put(u, 4);
  put(o.Fb, 2);
  put(o.Ff[0], 2);
  put(o.Ff[1], 2);
  for (int f = 0; f < 2; ++f) {
    r[k++] = o.welded[f] ? o.weld[f][1] : 0.0;
    r[k++] = o.welded[f] ? o.weld[f][0] : 0.0;
  }
  r[k++] = static_cast<double>(o.mode);
  put(o.tau_wearer, 2);
  r[k++] = o.drift;
  put(o.hb, 2);
  put(o.ha[0], 2);
  put(o.ha[1], 2);
  put(o.force, 4);
  put(o.x_l, 4);
  put(o.friction, 4);
  if (spool)
    put(x.segment<4>(i_spool), 4);
  else
    put(u, 4);
}

inline nb::dict log_dict(const std::vector<double> &rows, long n, const LogField *fields,
                         int count, int width) {
  nb::dict d;
  int offset = 0;
  for (int f = 0; f < count; ++f) {
    const int w = fields[f].width;
    if (w == 0) {
      VecX a(n);
      for (long i = 0; i < n; ++i) a[i] = rows[static_cast<size_t>(i * width + offset)];
      d[fields[f].name] = a;
      offset += 1;
    } else {
      MatXR a(n, w);
      for (long i = 0; i < n; ++i)
        for (int j = 0; j < w; ++j) a(i, j) = rows[static_cast<size_t>(i * width + offset + j)];
      d[fields[f].name] = a;
      offset += w;
    }
  }
  return d;
}

// A compiled walking controller as WalkingPlant.cycle steps it, with its run's log
class PyWalkingController {
 public:
  virtual ~PyWalkingController() = default;

  std::vector<double> plant_rows, controller_rows;
  long rows = 0;

  // the controller: initialise (first period), step (valve commands u, V), its model (the
  // measurement's terms are handed over when it is the plant's), u_max (V), its name
  virtual void initialise(const WalkMeasurement &m, double dt) = 0;
  virtual Vec4 step(const WalkMeasurement &m) = 0;
  virtual const WalkingModelN &model() const = 0;
  virtual double valve_limit() const = 0;
  virtual std::string name() const = 0;
  // its logged signals' table and one sample of them appended to controller_rows
  virtual const LogField *log_fields(int &count) const = 0;
  virtual void record_controller() = 0;

  int log_count() const {
    int count = 0;
    log_fields(count);
    return count;
  }
  int controller_width() const {
    int count = 0;
    const LogField *f = log_fields(count);
    return log_width(f, count);
  }
  // the names of the controller's own signals, in the log's order
  nb::list signal_names() const {
    int count = 0;
    const LogField *f = log_fields(count);
    nb::list out;
    for (int i = 0; i < count; ++i) out.append(f[i].name);
    return out;
  }
  nb::dict logs() const {
    int count = 0;
    const LogField *f = log_fields(count);
    nb::dict d = log_dict(plant_rows, rows, kPlantLog, kPlantLogCount, kPlantLogWidth);
    nb::dict c = log_dict(controller_rows, rows, f, count, log_width(f, count));
    for (auto item : c) d[item.first] = item.second;
    return d;
  }
  void clear() {
    plant_rows.clear();
    controller_rows.clear();
    rows = 0;
  }
  // room for n samples in the log (a run's length is known: no reallocation while it runs)
  void reserve(long n) {
    if (n < 0) throw std::invalid_argument("exodyn._native." + name() + ".reserve: n < 0");
    plant_rows.reserve(static_cast<size_t>(n) * kPlantLogWidth);
    controller_rows.reserve(static_cast<size_t>(n) * static_cast<size_t>(controller_width()));
  }
};

// the binding of the base class (walking_bindings.cpp): logs, clear, reserve, rows,
// signal_names
void bind_walking_controller(nb::module_ &m);

}  // namespace exodyn
