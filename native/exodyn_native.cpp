// exodyn._native: the native (C++) backend of exodyn, linked against Pinocchio's C++ library
// from the `pin` wheel.
//
// Keep all Pinocchio-heavy code in THIS translation unit: one TU including Pinocchio's
// algorithms costs ~55 s and ~2.2 GB of memory to compile (see docs/native_build.md).
//
// Stage 1 exposes only a proof-of-build function (joint-space dynamics of a URDF model) and
// build information.

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/config.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <Eigen/Core>

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <stdexcept>
#include <string>
#include <tuple>

namespace nb = nanobind;
using namespace nb::literals;

namespace exodyn {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;

// Gravity convention of the exodyn leg models: the sagittal plane is x-y, y points up.
inline const Eigen::Vector3d kGravity(0.0, -9.81, 0.0);

pinocchio::Model load_urdf_model(const std::string &urdf_path) {
  pinocchio::Model model;
  try {
    pinocchio::urdf::buildModel(urdf_path, model);
  } catch (const std::exception &e) {
    throw std::invalid_argument("exodyn._native: cannot build a Pinocchio model from URDF '" +
                                urdf_path + "': " + e.what());
  }
  model.gravity.linear(kGravity);
  return model;
}

std::tuple<Matrix, Matrix, Vector> joint_space_dynamics(const std::string &urdf_path,
                                                        const Vector &q, const Vector &v) {
  const pinocchio::Model model = load_urdf_model(urdf_path);
  if (q.size() != model.nq) {
    throw std::invalid_argument("exodyn._native.joint_space_dynamics: q has size " +
                                std::to_string(q.size()) + ", the model has nq = " +
                                std::to_string(model.nq));
  }
  if (v.size() != model.nv) {
    throw std::invalid_argument("exodyn._native.joint_space_dynamics: v has size " +
                                std::to_string(v.size()) + ", the model has nv = " +
                                std::to_string(model.nv));
  }
  pinocchio::Data data(model);

  pinocchio::crba(model, data, q);
  // C++ crba fills only the upper triangle of data.M; the Python binding returns it symmetric.
  Matrix M = data.M;
  M.triangularView<Eigen::StrictlyLower>() = data.M.transpose();

  Matrix C = pinocchio::computeCoriolisMatrix(model, data, q, v);
  Vector G = pinocchio::computeGeneralizedGravity(model, data, q);
  return {std::move(M), std::move(C), std::move(G)};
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
  return info;
}

}  // namespace exodyn

NB_MODULE(_native, m) {
  m.doc() = "exodyn native backend (C++/Pinocchio, built with nanobind)";

  m.def("joint_space_dynamics", &exodyn::joint_space_dynamics, "urdf_path"_a, "q"_a, "v"_a,
        nb::call_guard<nb::gil_scoped_release>(),
        "Joint-space dynamics of the URDF model at (q, v), gravity (0, -9.81, 0).\n\n"
        "Returns (M, C, G): the symmetric mass matrix (crba), the Coriolis matrix\n"
        "(computeCoriolisMatrix) and the generalized gravity (computeGeneralizedGravity).");

  m.def("build_info", &exodyn::build_info,
        "Versions the extension was compiled against (pinocchio_version, ...).");
}
