// exodyn native backend: a StepFailure raised to Python as exodyn._native.StepFailure (a
// RuntimeError whose args[0] is the report dict: kind, name, message, t, index, values), for the
// objects Python steps itself (PlantStepper, ControllerSet); the Python side turns the report
// into the exception the reference raises (sim.backends.native.failure_exception,
// arc.native_controller).

#pragma once

#include "config.hpp"
#include "failure.hpp"

#include <Python.h>

namespace exodyn {

inline nb::dict failure_report(const StepFailure &e) {
  nb::dict r;
  r["kind"] = e.kind;
  r["name"] = e.name;
  r["message"] = e.message;
  r["t"] = e.t;
  r["index"] = e.index;
  r["values"] = e.values;
  return r;
}

inline PyObject *&step_failure_type() {
  static PyObject *type = nullptr;
  return type;
}

// exodyn._native.StepFailure and the translation of a C++ StepFailure into it.
inline void register_step_failure(nb::module_ &m) {
  PyObject *type = PyErr_NewExceptionWithDoc(
      "exodyn._native.StepFailure",
      "A failure inside a step of the native plant or controller; args[0] is the report dict\n"
      "(kind, name, message, t, index, values), see native/failure.hpp.",
      PyExc_RuntimeError, nullptr);
  if (type == nullptr) throw nb::python_error();
  step_failure_type() = type;
  m.attr("StepFailure") = nb::handle(type);
  nb::register_exception_translator([](const std::exception_ptr &p, void *) {
    try {
      std::rethrow_exception(p);
    } catch (const StepFailure &e) {
      nb::dict r = failure_report(e);
      PyErr_SetObject(step_failure_type(), r.ptr());
    }
  });
}

}  // namespace exodyn
