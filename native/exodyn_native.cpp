// exodyn._native: the native (C++) backend of exodyn, linked against Pinocchio's C++ library
// from the `pin` wheel.
//
// Keep all Pinocchio-heavy code in THIS translation unit: one TU including Pinocchio's
// algorithms costs ~1 min and ~2 GB of memory to compile (see docs/native_build.md). The
// Pinocchio-free pieces are in exodyn_core.hpp (header-only, included here).
//
// The closed loop of one scenario runs here in one call (Simulator.run): plant derivatives
// (rigid body through Pinocchio, constraint projection, hydraulics, interface), the RK4
// substeps, and the controllers of arc/ (FARC/FSMC, observer, C1, C2/C3 with the regressor,
// L1, projection). Every function mirrors its Python reference (named in the comments) operation
// by operation; docs/native_backend.md lists what cannot be bit-identical and why. One
// deliberate exception, for speed: the plant's Eq. (7) solve (Leg::constrained_acc) uses the
// same equations with fewer Pinocchio passes (RNEA and the contact frame's drift instead of the
// Coriolis matrix, gravity and dJ/dt); docs/benchmarks.md. The timing API of benchmarks/:
// Simulator.time_pieces / time_controller ("timing" section of Simulator) and time_rigid_body.

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/config.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <Eigen/Core>
#include <Eigen/LU>

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "exodyn_core.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace exodyn {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using Matrix6x = Data::Matrix6x;

// Gravity convention of the exodyn leg models: the sagittal plane is x-y, y points up.
inline const Eigen::Vector3d kGravity(0.0, -9.81, 0.0);

// crba through libpinocchio_default's explicit instantiation, crba<Eigen::Ref<const VectorXd>>:
// the generic crba<VectorXd> would instantiate impl::crbaLocalConvention here, in this TU.
using CRef = Eigen::Ref<const Vector>;
inline const Eigen::MatrixXd &crba_local(const Model &model, Data &data, const CRef &q) {
  return pinocchio::crba<double, 0, pinocchio::JointCollectionDefaultTpl, CRef>(
      model, data, q, pinocchio::Convention::LOCAL);
}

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

  crba_local(model, data, q);
  // C++ crba fills only the upper triangle of data.M; the Python binding returns it symmetric.
  Matrix M = data.M;
  M.triangularView<Eigen::StrictlyLower>() = data.M.transpose();

  Matrix C = pinocchio::computeCoriolisMatrix(model, data, q, v);
  Vector G = pinocchio::computeGeneralizedGravity(model, data, q);
  return {std::move(M), std::move(C), std::move(G)};
}

// ---------------------------------------------------------------------------------------------
// Small linear algebra in the shape of the NumPy calls (np.linalg.solve / inv: LU with partial
// pivoting, as LAPACK's dgesv).
// ---------------------------------------------------------------------------------------------
// Written out for the fixed 2x2 and 3x3 sizes (Eigen's PartialPivLU is generic code, about
// twice as slow here): row pivoting on the first entry of largest magnitude (LAPACK's idamax),
// L unit lower, the trailing update a_ij -= l_ik u_kj, substitutions in dgetrs's column order.
// Like dgesv and Eigen, no singularity check (the inverse kinematics rejects a singular J
// before any solve).
template <int N>
struct SmallLU {
  Eigen::Matrix<double, N, N> a;
  std::array<int, N> perm{};  // row i of P A is row perm[i] of A

  explicit SmallLU(const Eigen::Matrix<double, N, N> &A) : a(A) {
    for (int i = 0; i < N; ++i) perm[static_cast<size_t>(i)] = i;
    for (int k = 0; k < N; ++k) {
      int p = k;
      double best = std::fabs(a(k, k));
      for (int i = k + 1; i < N; ++i) {
        const double v = std::fabs(a(i, k));
        if (v > best) {
          best = v;
          p = i;
        }
      }
      if (p != k) {
        a.row(k).swap(a.row(p));
        std::swap(perm[static_cast<size_t>(k)], perm[static_cast<size_t>(p)]);
      }
      const double pivot = a(k, k);
      for (int i = k + 1; i < N; ++i) {
        a(i, k) /= pivot;
        for (int j = k + 1; j < N; ++j) a(i, j) -= a(i, k) * a(k, j);
      }
    }
  }

  Eigen::Matrix<double, N, 1> solve(const Eigen::Matrix<double, N, 1> &b) const {
    Eigen::Matrix<double, N, 1> x;
    for (int i = 0; i < N; ++i) x[i] = b[perm[static_cast<size_t>(i)]];
    for (int j = 0; j < N; ++j)
      for (int i = j + 1; i < N; ++i) x[i] -= a(i, j) * x[j];
    for (int j = N - 1; j >= 0; --j) {
      x[j] /= a(j, j);
      for (int i = 0; i < j; ++i) x[i] -= a(i, j) * x[j];
    }
    return x;
  }
};

template <int N>
Eigen::Matrix<double, N, 1> lu_solve(const Eigen::Matrix<double, N, N> &A,
                                     const Eigen::Matrix<double, N, 1> &b) {
  return SmallLU<N>(A).solve(b);
}
// np.linalg.inv of a 3x3: Eigen's fixed-size inverse (cofactors over the determinant), an
// order of magnitude cheaper than an LU inverse; it differs from LAPACK's by ulps (cond(J) is
// small on the leg's workspace).
inline Mat3 inv3(const Mat3 &A) { return A.inverse(); }

// Pinocchio's algorithms are explicitly instantiated for Eigen::Ref<const VectorXd>, so q and
// v are handed over as VectorXd; these per-object buffers avoid a heap allocation per call.
struct PinArgs {
  Vector q = Vector::Zero(3), v = Vector::Zero(3);
  void set(const Vec3 &q3) { q = q3; }
  void set(const Vec3 &q3, const Vec3 &v3) {
    q = q3;
    v = v3;
  }
};

// M with its lower triangle filled from the upper one (np.triu(M) + np.triu(M, 1).T)
inline Mat3 symmetric_upper(const Eigen::MatrixXd &Mu) {
  Mat3 M;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) M(i, j) = (j >= i) ? Mu(i, j) : Mu(j, i);
  return M;
}

// joint dynamics on any model/data: StanceLeg._joint_dynamics, ConstrainedRegressor._expr
void joint_dynamics(const Model &model, Data &data, PinArgs &args, const Vec3 &q, const Vec3 &dq,
                    Mat3 &M, Mat3 &C, Vec3 &G) {
  args.set(q, dq);
  const Vector &qx = args.q, &vx = args.v;
  crba_local(model, data, qx);
  M = symmetric_upper(data.M);
  C = pinocchio::computeCoriolisMatrix(model, data, qx, vx);
  G = pinocchio::computeGeneralizedGravity(model, data, qx);
}

// ---------------------------------------------------------------------------------------------
// The stance leg (exodyn/leg.py StanceLeg), built from the same URDF and parameters.
// ---------------------------------------------------------------------------------------------
struct LegSpec {
  std::string urdf;
  double gravity = 9.81;
  Vec3 damping = Vec3::Zero();
  double added_payload_mass = 0.0;
  Vec3 link_lengths = Vec3::Zero();
};

class Leg {
 public:
  Model model;
  Data data;
  pinocchio::FrameIndex frame_id = 0;
  pinocchio::JointIndex hip = 0;
  double l1 = 0, l2 = 0, l3 = 0, angle_offset = 0;
  Vec3 damping = Vec3::Zero();
  Mat3 B = Mat3::Zero();

  explicit Leg(const LegSpec &spec) {
    try {
      pinocchio::urdf::buildModel(spec.urdf, model);
    } catch (const std::exception &e) {
      throw std::invalid_argument("exodyn._native: cannot build a Pinocchio model from URDF '" +
                                  spec.urdf + "': " + e.what());
    }
    static const char *kJoints[3] = {"ankle", "knee", "hip"};
    bool ok = model.nq == 3 && model.njoints == 4;
    for (int i = 0; ok && i < 3; ++i) ok = model.names[static_cast<size_t>(i + 1)] == kJoints[i];
    if (!ok)
      throw std::invalid_argument("exodyn._native: " + spec.urdf +
                                  ": expected joints ('ankle', 'knee', 'hip') in a chain");
    model.gravity.linear(Eigen::Vector3d(0.0, -spec.gravity, 0.0));
    model.damping = spec.damping;
    hip = model.getJointId("hip");
    if (spec.added_payload_mass > 0.0) {
      const pinocchio::Inertia extra(spec.added_payload_mass,
                                     Eigen::Vector3d(spec.link_lengths[2], 0.0, 0.0),
                                     pinocchio::Symmetric3::Zero());
      model.inertias[hip] = model.inertias[hip] + extra;
    }
    if (!model.existFrame("back_contact"))
      throw std::invalid_argument("exodyn._native: " + spec.urdf + ": no frame 'back_contact'");
    frame_id = model.getFrameId("back_contact");
    data = Data(model);
    l1 = spec.link_lengths[0];
    l2 = spec.link_lengths[1];
    l3 = spec.link_lengths[2];
    damping = spec.damping;
    B = damping.asDiagonal();
    const Vector q0 = Vector::Zero(3);
    pinocchio::framesForwardKinematics(model, data, q0);
    const Eigen::Matrix3d R = data.oMf[frame_id].rotation();
    angle_offset = std::atan2(R(1, 0), R(0, 0));
  }

  // StanceLeg._ik (analytic, knee branch q2 > 0); throws a "kinematics" failure
  Vec3 ik(const Vec3 &x_e) const {
    const double th3 = x_e[2] + kPi - angle_offset;
    // cos/sin of the back angle: it is the posture's, the same for every RK4 stage of a
    // constant posture and for the two midpoint stages otherwise (same input, same values)
    if (!(th3 == ik_th3_)) {
      ik_cos3_ = std::cos(th3);
      ik_sin3_ = std::sin(th3);
      ik_th3_ = th3;
    }
    const double hx = x_e[0] - l3 * ik_cos3_;
    const double hy = x_e[1] - l3 * ik_sin3_;
    const double r2 = hx * hx + hy * hy;
    const double r = std::sqrt(r2);
    const double reach_max = l1 + l2, reach_min = std::fabs(l1 - l2);
    if (r > reach_max || r < reach_min) {
      StepFailure f("kinematics", "back pose x_e = " + list_repr(x_e.data(), 3) +
                                      " is unreachable: the hip would be " + fmt("%.6f", r) +
                                      " m from the ankle, reach is [" + fmt("%.6f", reach_min) +
                                      ", " + fmt("%.6f", reach_max) + "] m");
      f.values = x_e;
      throw f;
    }
    double c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
    // min(1.0, max(-1.0, c2)) with Python's builtins (the first argument wins ties)
    c2 = (c2 > -1.0) ? c2 : -1.0;
    c2 = (c2 < 1.0) ? c2 : 1.0;
    const double q2 = std::acos(c2);
    const double s2 = std::sin(q2);
    if (s2 < 1e-6) {
      StepFailure f("kinematics", "back pose x_e = " + list_repr(x_e.data(), 3) +
                                      " needs a straight (or fully folded) knee, q2 = " +
                                      fmt("%.3e", q2) +
                                      " rad: the Jacobian is singular (det J = l1 l2 sin q2)");
      f.values = x_e;
      throw f;
    }
    const double q1 = std::atan2(hy, hx) - std::atan2(l2 * s2, l1 + l2 * c2);
    const double q3 = th3 - q1 - q2;
    return Vec3(q1, q2, q3);
  }

  static Mat3 rows015(const Matrix6x &J6) {
    Mat3 J;
    J.row(0) = J6.row(0);
    J.row(1) = J6.row(1);
    J.row(2) = J6.row(5);
    return J;
  }

  // StanceLeg.jacobian: computeJointJacobians + getFrameJacobian. (Python also calls
  // updateFramePlacements; getFrameJacobian recomputes the frame's placement itself, with the
  // same product oMi * placement, so skipping it changes no bit.) Leaves data.oMi and data.J
  // at q, which constrained_acc relies on.
  Mat3 jacobian(const Vec3 &q) {
    args_.set(q);
    pinocchio::computeJointJacobians(model, data, args_.q);
    pinocchio::getFrameJacobian(model, data, frame_id, pinocchio::LOCAL_WORLD_ALIGNED, J6_);
    return rows015(J6_);
  }

  // StanceLeg._kin: computeJointJacobiansTimeVariation + J, dJ (updateFramePlacements skipped as
  // above: bit-identical)
  void kin(const Vec3 &q, const Vec3 &dq, Mat3 &J, Mat3 &dJ) {
    args_.set(q, dq);
    pinocchio::computeJointJacobiansTimeVariation(model, data, args_.q, args_.v);
    pinocchio::getFrameJacobian(model, data, frame_id, pinocchio::LOCAL_WORLD_ALIGNED, J6_);
    pinocchio::getFrameJacobianTimeVariation(model, data, frame_id,
                                             pinocchio::LOCAL_WORLD_ALIGNED, dJ6_);
    J = rows015(J6_);
    dJ = rows015(dJ6_);
  }

  // StanceLeg.back_pose: framesForwardKinematics = forwardKinematics + updateFramePlacements;
  // only the contact frame is needed (updateFramePlacement: the same product, bit-identical)
  Vec3 back_pose(const Vec3 &q) {
    args_.set(q);
    pinocchio::forwardKinematics(model, data, args_.q);
    const Eigen::Vector3d p = pinocchio::updateFramePlacement(model, data, frame_id).translation();
    const double qsum = q[0] + q[1] + q[2];
    return Vec3(p[0], p[1], qsum + angle_offset - kPi);
  }

  struct Cartesian {
    Mat3 M_x, C_x, B_x, J, J_inv;
    Vec3 G_x;
  };

  // StanceLeg._cartesian (the Eq. 3 projection with the full Coriolis matrix and dJ/dt)
  Cartesian cartesian(const Vec3 &q, const Vec3 &dq) {
    Mat3 M, C;
    Vec3 G;
    joint_dynamics(model, data, args_, q, dq, M, C, G);
    Cartesian cd;
    Mat3 dJ;
    kin(q, dq, cd.J, dJ);
    const Mat3 Ji = inv3(cd.J);
    const Mat3 JiT = Ji.transpose();
    const Mat3 JiT_M = JiT * M;
    cd.M_x = JiT_M * Ji;
    const Mat3 M_Ji = M * Ji;
    const Mat3 M_Ji_dJ = M_Ji * dJ;
    const Mat3 inner = C - M_Ji_dJ;
    const Mat3 JiT_inner = JiT * inner;
    cd.C_x = JiT_inner * Ji;
    cd.G_x = JiT * G;
    const Mat3 JiT_B = JiT * B;
    cd.B_x = JiT_B * Ji;
    cd.J_inv = Ji;
    return cd;
  }

  // The Pinocchio calls of one plant derivative after jacobian(q) (the "floor"): the mass
  // matrix (crba), the nonlinear effects nle = C(q, dq) dq + G(q) (nonLinearEffects: one RNEA
  // pass with ddq = 0) and the drift dJ/dt dq of the contact frame (its classical
  // acceleration at ddq = 0). The RNEA pass leaves the joint velocities data.v and the
  // accelerations with gravity, data.a_gf = a - iXo g (a_gf[0] = -g); the drift acceleration
  // of the hip joint is a = a_gf + oMi^-1 g, with data.oMi from jacobian(q) (crba and
  // nonLinearEffects leave it alone). Requires jacobian(q) with the same q just before.
  void dynamics_terms(const Vec3 &q, const Vec3 &dq, Mat3 &M, Vec3 &nle, Vec3 &drift) {
    args_.set(q, dq);
    crba_local(model, data, args_.q);
    M = symmetric_upper(data.M);
    nle = pinocchio::nonLinearEffects(model, data, args_.q, args_.v);
    data.a[hip] = data.a_gf[hip] + data.oMi[hip].actInv(model.gravity);
    const pinocchio::Motion acc = pinocchio::getFrameClassicalAcceleration(
        model, data, frame_id, pinocchio::LOCAL_WORLD_ALIGNED);
    drift = Vec3(acc.linear()[0], acc.linear()[1], acc.angular()[2]);
  }

  // StanceLeg._constrained_acc (Eq. 7), after jacobian(q) = J at the same q, Ji = J^-1. The same
  // equations in a cheaper order than the reference: with dx_e = J dq,
  //   (C_x + B_x) dx_e + G_x = J^-T (C dq + B dq + G - M J^-1 dJ/dt dq) = J^-T (nle + B dq
  //   - M J^-1 drift),
  // so one RNEA pass and the frame's drift replace the Coriolis matrix, the gravity pass and
  // the Jacobian time-variation pass. Mathematically identical; it differs from the
  // reference's rounding by ulps (tests/test_native.py bounds, docs/benchmarks.md).
  void constrained_acc(const Vec3 &q, const Vec3 &dq, const Mat3 &Ji, const Vec2 &tau_act,
                       const Vec2 &force_xy, double ddx_ez, Vec2 &ddx_ea, double &tau_ez) {
    Mat3 M;
    Vec3 nle, drift;
    dynamics_terms(q, dq, M, nle, drift);
    const Mat3 JiT = Ji.transpose();
    const Mat3 JiT_M = JiT * M;
    const Mat3 M_x = JiT_M * Ji;
    const Vec3 Ji_drift = Ji * drift;
    const Vec3 M_Ji_drift = M * Ji_drift;
    const Vec3 w = nle + damping.cwiseProduct(dq) - M_Ji_drift;
    const Vec3 h = JiT * w;
    const Vec3 gen = JiT.rightCols<2>() * tau_act;
    Vec2 rhs;
    for (int i = 0; i < 2; ++i) rhs[i] = gen[i] + force_xy[i] - h[i] - M_x(i, 2) * ddx_ez;
    const Mat2 Ma = M_x.topLeftCorner<2, 2>();
    ddx_ea = lu_solve(Ma, rhs);
    const double dot = M_x(2, 0) * ddx_ea[0] + M_x(2, 1) * ddx_ea[1];
    tau_ez = dot + M_x(2, 2) * ddx_ez + h[2] - gen[2];
  }

  // The reference's own order (StanceLeg._constrained_acc through _cartesian: Coriolis matrix,
  // gravity, Jacobian time variation); kept for the benchmarks' side-by-side timing.
  void constrained_acc_reference(const Vec3 &q, const Vec3 &dq, const Vec2 &tau_act,
                                 const Vec2 &force_xy, double ddx_ez, Vec2 &ddx_ea,
                                 double &tau_ez) {
    const Cartesian cd = cartesian(q, dq);
    const Vec3 dx_e = cd.J * dq;
    const Mat3 JiT = cd.J_inv.transpose();
    const Vec3 gen = JiT.rightCols<2>() * tau_act;
    const Mat3 CB = cd.C_x + cd.B_x;
    const Vec3 h = CB * dx_e + cd.G_x;
    const Mat3 &M = cd.M_x;
    Vec2 rhs;
    for (int i = 0; i < 2; ++i) rhs[i] = gen[i] + force_xy[i] - h[i] - M(i, 2) * ddx_ez;
    const Mat2 Ma = M.topLeftCorner<2, 2>();
    ddx_ea = lu_solve(Ma, rhs);
    const double dot = M(2, 0) * ddx_ea[0] + M(2, 1) * ddx_ea[1];
    tau_ez = dot + M(2, 2) * ddx_ez + h[2] - gen[2];
  }

  // Just the Pinocchio calls of one plant derivative, in its order (the benchmarks' floor):
  // jacobian(q)'s two calls, then dynamics_terms' four (crba, nonLinearEffects, the drift
  // fix-up, the frame's classical acceleration), without the 3x3 algebra around them.
  double floor_calls(const Vec3 &q, const Vec3 &dq) {
    args_.set(q, dq);
    pinocchio::computeJointJacobians(model, data, args_.q);
    pinocchio::getFrameJacobian(model, data, frame_id, pinocchio::LOCAL_WORLD_ALIGNED, J6_);
    crba_local(model, data, args_.q);
    pinocchio::nonLinearEffects(model, data, args_.q, args_.v);
    data.a[hip] = data.a_gf[hip] + data.oMi[hip].actInv(model.gravity);
    const pinocchio::Motion acc = pinocchio::getFrameClassicalAcceleration(
        model, data, frame_id, pinocchio::LOCAL_WORLD_ALIGNED);
    return J6_(0, 0) + data.M(0, 0) + data.nle[0] + acc.linear()[0];
  }

  // The Pinocchio calls one derivative of the Python reference makes (Plant._evaluate:
  // StanceLeg.jacobian, then _constrained_acc -> _cartesian -> _joint_dynamics and _kin),
  // updateFramePlacements included: for the benchmarks' side-by-side floors.
  double floor_calls_reference(const Vec3 &q, const Vec3 &dq) {
    args_.set(q, dq);
    pinocchio::computeJointJacobians(model, data, args_.q);
    pinocchio::updateFramePlacements(model, data);
    pinocchio::getFrameJacobian(model, data, frame_id, pinocchio::LOCAL_WORLD_ALIGNED, J6_);
    crba_local(model, data, args_.q);
    pinocchio::computeCoriolisMatrix(model, data, args_.q, args_.v);
    pinocchio::computeGeneralizedGravity(model, data, args_.q);
    pinocchio::computeJointJacobiansTimeVariation(model, data, args_.q, args_.v);
    pinocchio::updateFramePlacements(model, data);
    pinocchio::getFrameJacobian(model, data, frame_id, pinocchio::LOCAL_WORLD_ALIGNED, J6_);
    pinocchio::getFrameJacobianTimeVariation(model, data, frame_id,
                                             pinocchio::LOCAL_WORLD_ALIGNED, dJ6_);
    return J6_(0, 0) + dJ6_(0, 0) + data.M(0, 0) + data.C(0, 0) + data.g[0];
  }

  // StanceLeg._constrained(q, 0).G_ea
  Vec2 gravity_ea(const Vec3 &q) {
    const Cartesian cd = cartesian(q, Vec3::Zero());
    return cd.G_x.head<2>();
  }

 private:
  PinArgs args_;
  Matrix6x J6_ = Matrix6x::Zero(6, 3), dJ6_ = Matrix6x::Zero(6, 3);
  mutable double ik_th3_ = std::numeric_limits<double>::quiet_NaN(), ik_cos3_ = 0.0,
                 ik_sin3_ = 0.0;
};

// ---------------------------------------------------------------------------------------------
// The plant (exodyn/plant.py Plant)
// ---------------------------------------------------------------------------------------------
struct PlantOutputs {
  Vec3 x_e = Vec3::Zero(), dx_e = Vec3::Zero(), q = Vec3::Zero(), dq = Vec3::Zero();
  Vec2 x_h = Vec2::Zero(), dx_h = Vec2::Zero(), force_xy = Vec2::Zero();
  double tau_ez = 0.0;
  Vec2 p1 = Vec2::Zero(), p2 = Vec2::Zero(), cylinder_force = Vec2::Zero(),
       piston_position = Vec2::Zero();
  double ddx_ez = 0.0;
};

static const char *kStateNames[10] = {"int_F_x", "int_F_y", "x_ex",    "x_ey",    "dx_ex",
                                      "dx_ey",   "P1_knee", "P1_hip",  "P2_knee", "P2_hip"};

class Plant {
 public:
  Leg *leg = nullptr;
  HydParams hp;
  std::array<Cylinder, 2> cyl;
  Vec2 K = Vec2::Zero(), Bhm = Vec2::Zero();
  Trajectory human, posture;
  // benchmarks only (Simulator.time_pieces): the Eq. (7) solve in the reference's order
  bool reference_order = false;

  // Plant._evaluate
  void evaluate(double t, const Vec10 &x, const Vec2 &u, Vec10 &dstate, PlantOutputs *out) {
    double xz, dxz, ddxz;
    posture.evaluate_cached(t, &xz, &dxz, &ddxz);
    double xh[2], dxh[2], ah[2];
    human.evaluate_cached(t, xh, dxh, ah);
    const Vec3 x_e(x[2], x[3], xz);
    const Vec3 dx_e(x[4], x[5], dxz);
    const Vec3 q = leg->ik(x_e);
    const Mat3 J = leg->jacobian(q);
    const Vec3 dq = lu_solve(J, dx_e);
    Vec2 F;
    for (int i = 0; i < 2; ++i) F[i] = K[i] * (xh[i] - x_e[i]) + Bhm[i] * (dxh[i] - dx_e[i]);
    Vec2 tau, FL, xL;
    for (int i = 0; i < 2; ++i) {
      const Cylinder &c = cyl[static_cast<size_t>(i)];
      const double qi = q[i + 1], dqi = dq[i + 1];
      // Cylinder.moment_arm and .length evaluate the same length(qi): computed once here
      const double len = c.length(qi);
      const double arm = c.moment_arm(qi, len);
      const double xl = len - c.l_ret;
      const double dxl = arm * dqi;
      const double p1 = x[6 + i], p2 = x[8 + i];
      double dp1, dp2;
      c.pressure_rates(xl, dxl, p1, p2, u[i], dp1, dp2);
      dstate[6 + i] = dp1;
      dstate[8 + i] = dp2;
      FL[i] = c.A1 * p1 - c.A2 * p2;
      tau[i] = FL[i] * arm;
      xL[i] = xl;
    }
    Vec2 ddx_ea;
    double tau_ez;
    if (reference_order)
      leg->constrained_acc_reference(q, dq, tau, F, ddxz, ddx_ea, tau_ez);
    else
      leg->constrained_acc(q, dq, inv3(J), tau, F, ddxz, ddx_ea, tau_ez);
    dstate[0] = F[0];
    dstate[1] = F[1];
    dstate[2] = x[4];
    dstate[3] = x[5];
    dstate[4] = ddx_ea[0];
    dstate[5] = ddx_ea[1];
    if (out) {
      out->x_e = x_e;
      out->dx_e = dx_e;
      out->q = q;
      out->dq = dq;
      out->x_h = Vec2(xh[0], xh[1]);
      out->dx_h = Vec2(dxh[0], dxh[1]);
      out->force_xy = F;
      out->tau_ez = tau_ez;
      out->p1 = Vec2(x[6], x[7]);
      out->p2 = Vec2(x[8], x[9]);
      out->cylinder_force = FL;
      out->piston_position = xL;
      out->ddx_ez = ddxz;
    }
  }

  // Plant.check_state: throws a "state" failure naming the time and the signal
  void check_state(double t, const Vec10 &x, double margin) const {
    auto fail = [&](const std::string &msg) {
      StepFailure f("state", "t = " + fmt("%.6f", t) + " s: " + msg);
      f.t = t;
      f.values = x;
      throw f;
    };
    std::string bad;
    for (int i = 0; i < 10; ++i) {
      if (!std::isfinite(x[i])) bad += std::string(bad.empty() ? "" : ", ") + "'" + kStateNames[i] + "'";
    }
    if (!bad.empty()) fail("non-finite state [" + bad + "]");
    const double hi = hp.ps + margin;
    for (int k = 6; k < 10; ++k) {
      if (!(0.0 <= x[k] && x[k] <= hi))
        fail(std::string("pressure ") + kStateNames[k] + " = " + fmt("%.6g", x[k]) +
             " Pa outside [0, " + fmt("%.6g", hi) + "] Pa");
    }
    double xz, dxz, ddxz;
    posture.evaluate(t, &xz, &dxz, &ddxz);
    Vec3 q = Vec3::Zero();
    try {
      q = leg->ik(Vec3(x[2], x[3], xz));
    } catch (const StepFailure &e) {
      fail("back pose left the workspace: " + e.message);
    }
    for (int i = 0; i < 2; ++i) {
      const Cylinder &c = cyl[static_cast<size_t>(i)];
      const double xl = c.piston_position(q[i + 1]);
      if (!(0.0 <= xl && xl <= hp.stroke))
        fail(c.name + " piston at x_L = " + fmt("%.6g", xl) + " m is past its end stop (stroke [0, " +
             fmt("%g", hp.stroke) + "] m)");
    }
  }
};

// ---------------------------------------------------------------------------------------------
// Controllers (arc/)
// ---------------------------------------------------------------------------------------------
struct Measurement {  // arc/base.py Measurement
  double t = 0.0;
  Vec2 force_xy = Vec2::Zero();
  double tau_ez = 0.0;
  Vec3 q = Vec3::Zero(), dq = Vec3::Zero();
  Vec2 p1 = Vec2::Zero(), p2 = Vec2::Zero();
};

// arc/base.py check_measurement
void check_measurement(const Measurement &m) {
  auto fail = [&](const std::string &name, const double *v, int n) {
    StepFailure f("measurement", "measurement " + name + " = " + list_repr(v, n) + " at t = " +
                                     fmt("%.17g", m.t) + " s is not finite");
    f.name = name;
    f.t = m.t;
    f.values = Eigen::Map<const VecX>(v, n);
    throw f;
  };
  if (!std::isfinite(m.t)) {
    StepFailure f("measurement", "measurement t = " + fmt("%g", m.t) + " s is not finite");
    f.name = "t";
    f.t = m.t;
    throw f;
  }
  if (!m.force_xy.allFinite()) fail("force_xy", m.force_xy.data(), 2);
  if (!m.q.allFinite()) fail("q", m.q.data(), 3);
  if (!m.dq.allFinite()) fail("dq", m.dq.data(), 3);
  if (!m.p1.allFinite()) fail("p1", m.p1.data(), 2);
  if (!m.p2.allFinite()) fail("p2", m.p2.data(), 2);
  if (!std::isfinite(m.tau_ez)) fail("tau_ez", &m.tau_ez, 1);
}

// arc/high_level.py ForceIntentController
struct HighLevel {
  Vec2 K1 = Vec2::Zero(), kf0 = Vec2::Zero();
  double dt = 1e-3, delta_range = 0.2, cb_lo = 0.0, cb_hi = 0.0;
  Vec4 rate = Vec4::Zero();
  Projection proj;
  Vec4 theta = Vec4::Zero();
  Vec2 x1a = Vec2::Zero(), x_m = Vec2::Zero(), z1a = Vec2::Zero(), F_prev = Vec2::Zero();

  Vec2 law() const { return theta.segment<2>(2) + K1.cwiseProduct(z1a); }

  Vec2 initialise(const Vec2 &force_xy, const Vec2 &x_ea) {
    theta = Vec4(kf0[0], kf0[1], x_ea[0], x_ea[1]);
    proj.lower = Vec4(cb_lo, cb_lo, x_ea[0] - delta_range, x_ea[1] - delta_range);
    proj.upper = Vec4(cb_hi, cb_hi, x_ea[0] + delta_range, x_ea[1] + delta_range);
    proj.rate = rate;
    check_within(theta.data(), proj.lower.data(), proj.upper.data(), 4, "theta_F");
    x1a.setZero();
    F_prev = force_xy;
    z1a = x1a;
    x_m = law();
    return x_m;
  }

  Vec2 step(const Vec2 &F) {
    const double c = 0.5 * dt;
    x1a = x1a + c * (F + F_prev);
    F_prev = F;
    z1a = x1a;
    x_m = law();
    const Vec4 tau(0.0, 0.0, z1a[0], z1a[1]);
    theta = proj.step(theta, tau, dt);
    return x_m;
  }
};

// arc/regressor.py ConstrainedRegressor
class Regressor {
 public:
  static constexpr int kBeta[4] = {0, 1, 2, 9};
  Leg *leg = nullptr;
  Eigen::Matrix<double, 10, 1> pi0;
  Vec4 beta_nominal = Vec4::Zero();
  std::vector<Model> models;
  std::vector<Data> datas;
  Data data0;
  PinArgs args_;

  explicit Regressor(Leg *leg_) : leg(leg_) {
    const Model &model = leg->model;
    pi0 = model.inertias[leg->hip].toDynamicParameters();
    for (int k = 0; k < 4; ++k) beta_nominal[k] = pi0[kBeta[k]];
    for (int k = 0; k < 4; ++k) {
      Model m = model;
      Eigen::Matrix<double, 10, 1> pi = pi0;
      pi[kBeta[k]] += 1.0;
      m.inertias[leg->hip] = pinocchio::Inertia::FromDynamicParameters(pi);
      models.push_back(m);
    }
    for (const Model &m : models) datas.emplace_back(m);
    data0 = Data(model);
  }

  // ConstrainedRegressor._expr with dx_ez = ddx_ez = 0
  Vec2 expr(const Model &model, Data &data, const Vec3 &q, const Vec3 &dq, const Mat3 &Ji,
            const Mat3 &dJ, const Vec2 &dx_r, const Vec2 &ddx_r) {
    Mat3 M, C;
    Vec3 G;
    joint_dynamics(model, data, args_, q, dq, M, C, G);
    const Mat3 JiT = Ji.transpose();
    const Mat3 JiT_M = JiT * M;
    const Mat3 M_x = JiT_M * Ji;
    const Mat3 M_Ji = M * Ji;
    const Mat3 M_Ji_dJ = M_Ji * dJ;
    const Mat3 inner = C - M_Ji_dJ;
    const Mat3 JiT_inner = JiT * inner;
    const Mat3 C_x = JiT_inner * Ji;
    const Vec3 G_x = JiT * G;
    const Mat2 Ma = M_x.topLeftCorner<2, 2>();
    const Mat2 Ca = C_x.topLeftCorner<2, 2>();
    const Vec2 a = Ma * ddx_r;
    const Vec2 b = Ca * dx_r;
    return a + b + G_x.head<2>();
  }

  // ConstrainedRegressor.evaluate with the caller's J, dJ
  void evaluate(const Vec3 &q, const Vec3 &dq, const Vec2 &dx_r, const Vec2 &ddx_r, const Mat3 &J,
                const Mat3 &dJ, Vec2 &f0, Eigen::Matrix<double, 2, 4> &Y,
                Eigen::Matrix<double, 2, 3> &Y_B) {
    const Mat3 Ji = inv3(J);
    const Vec2 base = expr(leg->model, data0, q, dq, Ji, dJ, dx_r, ddx_r);
    for (size_t k = 0; k < 4; ++k)
      Y.col(static_cast<Eigen::Index>(k)) =
          expr(models[k], datas[k], q, dq, Ji, dJ, dx_r, ddx_r) - base;
    const Vec2 Yb = Y * beta_nominal;
    f0 = base - Yb;
    const Vec3 dx_e = J * dq;
    const Mat3 JiT = Ji.transpose();
    for (int k = 0; k < 3; ++k) {
      const double s = Ji.row(k).dot(dx_e);
      for (int i = 0; i < 2; ++i) Y_B(i, k) = JiT(i, k) * s;
    }
  }
};

// arc/middle_level.py ARCMotionController (C2 adaptive, C3 not) and PIDMotionController (C1)
struct Middle {
  enum Kind { C1 = 1, C2 = 2, C3 = 3 };
  int kind = C2;
  Leg *leg = nullptr;
  std::unique_ptr<Regressor> regressor;
  double dt = 1e-3;
  // ARC
  Vec2 K2 = Vec2::Zero(), K3 = Vec2::Zero();
  Projection proj;
  VecX theta0, theta;  // (9,) for C2/C3, (0,) for C1
  // PID
  Vec2 Kp = Vec2::Zero(), Ki = Vec2::Zero(), Kd = Vec2::Zero(), Vf = Vec2::Zero();
  Vec2 integral_force = Vec2::Zero();
  Vec2 z2 = Vec2::Zero(), z3 = Vec2::Zero();

  void initialise(const Vec3 &q, const Vec3 & /*dq*/) {
    if (kind == C1) {
      integral_force = leg->gravity_ea(q);
    } else {
      theta = theta0;
    }
  }

  static Mat2 b_ea(const Mat3 &J) {
    const Mat3 JiT = inv3(J).transpose();
    return JiT.block<2, 2>(0, 1);
  }

  Vec2 step(const Vec3 &q, const Vec3 &dq, const Vec2 &x_m, const Vec2 &dx_m, const Vec2 &ddx_m,
            bool commit) {
    if (kind == C1) {
      const Mat3 J = leg->jacobian(q);
      const Vec2 x2a = leg->back_pose(q).head<2>();
      const Vec3 Jdq = J * dq;
      const Vec2 x3a = Jdq.head<2>();
      const Vec2 e2 = x2a - x_m;
      const Vec2 de2 = x3a - dx_m;
      Vec2 F_c;
      for (int i = 0; i < 2; ++i)
        F_c[i] = -Kp[i] * e2[i] + integral_force[i] - Kd[i] * de2[i] + Vf[i] * dx_m[i];
      const Vec2 tau = lu_solve(b_ea(J), F_c);
      if (commit) {
        for (int i = 0; i < 2; ++i) integral_force[i] = integral_force[i] - Ki[i] * e2[i] * dt;
        z2 = e2;
        z3 = de2;  // C1 has no z3; the velocity error is logged in its place
      }
      return tau;
    }
    Mat3 J, dJ;
    leg->kin(q, dq, J, dJ);
    const Vec3 pose = leg->back_pose(q);
    const Vec2 x2a = pose.head<2>();
    const Vec3 Jdq = J * dq;
    const Vec2 x3a = Jdq.head<2>();
    const Vec2 e2 = x2a - x_m;  // Eq. (17)
    const Vec2 de2 = x3a - dx_m;
    const Vec2 dx_r = dx_m - K2.cwiseProduct(e2);
    const Vec2 ddx_r = ddx_m - K2.cwiseProduct(de2);
    const Vec2 e3 = x3a - dx_r;
    Vec2 f0;
    Eigen::Matrix<double, 2, 4> Y;
    Eigen::Matrix<double, 2, 3> Y_B;
    regressor->evaluate(q, dq, dx_r, ddx_r, J, dJ, f0, Y, Y_B);
    const Mat2 B_ea = b_ea(J);
    const Vec4 beta = theta.segment<4>(0);
    const Vec3 Bth = theta.segment<3>(4);
    const Vec2 d3 = theta.segment<2>(7);
    const Vec2 Ybeta = Y * beta;
    const Vec2 YBB = Y_B * Bth;
    const Vec2 F_c = f0 + Ybeta + YBB - d3 - K3.cwiseProduct(e3);  // Eq. (19)
    const Vec2 tau = lu_solve(B_ea, F_c);
    if (commit) {
      Eigen::Matrix<double, 9, 2> phi3;
      phi3.topRows<4>() = -Y.transpose();
      phi3.middleRows<3>(4) = -Y_B.transpose();
      phi3.bottomRows<2>() = Mat2::Identity();
      const VecX tau_a = phi3 * e3;
      theta = proj.step(theta, tau_a, dt);
      z2 = e2;
      z3 = e3;
    }
    return tau;
  }
};

// arc/low_level.py ForceTrackingController
struct Low {
  std::array<Cylinder, 2> cyl;  // built on the nominal hydraulics
  HydParams hp;
  double dt = 1e-3, alpha = 0.0, beta_min = 0.0;
  Vec2 K4 = Vec2::Zero();
  Projection proj;
  Vec4 theta = Vec4::Zero();
  Vec2 F_Ld_prev = Vec2::Zero(), dF_Ld = Vec2::Zero(), F_Ld = Vec2::Zero(), F_L = Vec2::Zero(),
       z4 = Vec2::Zero(), u_cmd = Vec2::Zero(), u = Vec2::Zero();

  void initialise(const Vec2 &tau_actd, const Vec3 &q) {
    for (int i = 0; i < 2; ++i)
      F_Ld_prev[i] = tau_actd[i] / cyl[static_cast<size_t>(i)].moment_arm(q[i + 1]);
    dF_Ld.setZero();
    theta = Vec4(hp.be, hp.be, 0.0, 0.0);
  }

  Vec2 step(const Vec2 &tau_actd, const Vec3 &q, const Vec3 &dq, const Vec2 &p1, const Vec2 &p2) {
    Vec2 uc, phi_beta, FLd, FL, e4;
    for (int i = 0; i < 2; ++i) FLd[i] = tau_actd[i] / cyl[static_cast<size_t>(i)].moment_arm(q[i + 1]);
    const double one_minus_alpha = 1.0 - alpha;
    for (int i = 0; i < 2; ++i) {
      const double diff = (FLd[i] - F_Ld_prev[i]) / dt;
      dF_Ld[i] = alpha * dF_Ld[i] + one_minus_alpha * diff;
    }
    F_Ld_prev = FLd;
    for (int i = 0; i < 2; ++i) {
      const Cylinder &c = cyl[static_cast<size_t>(i)];
      const double qi = q[i + 1], dqi = dq[i + 1];
      const double arm = c.moment_arm(qi);
      const double x_l = c.length(qi) - c.l_ret;
      const double dl = arm * dqi;
      FL[i] = c.A1 * p1[i] - c.A2 * p2[i];
      e4[i] = FL[i] - FLd[i];
      const double qv = c.velocity_coefficient(x_l);
      const double Q_Lda = qv * dl + (dF_Ld[i] - theta[2 + i]) / theta[i];  // Eq. (23)
      const double Q_Lds = -K4[i] * e4[i] / beta_min;
      const double Q_Ld = Q_Lda + Q_Lds;
      phi_beta[i] = Q_Lda - qv * dl;
      const double g = c.load_flow_gain(x_l, p1[i], p2[i], Q_Ld >= 0 ? 1.0 : -1.0);  // Eq. (26)
      double v1, v2;
      c.volumes(x_l, v1, v2);
      const double g_min = hp.kq * (c.A1 / v1 + c.A2 / v2) * std::sqrt(hp.dp0);
      uc[i] = Q_Ld / ((g_min > g) ? g_min : g);  // Python max(g, g_min)
    }
    const Vec4 tau(phi_beta[0] * e4[0], phi_beta[1] * e4[1], e4[0], e4[1]);
    theta = proj.step(theta, tau, dt);
    const double lim = hp.valve_limit;
    u_cmd = uc;
    for (int i = 0; i < 2; ++i) {
      const double up = (uc[i] >= -lim) ? uc[i] : -lim;
      u[i] = (up <= lim) ? up : lim;
    }
    F_Ld = FLd;
    F_L = FL;
    z4 = e4;
    return u;
  }
};

// arc/controller_set.py ControllerSet
struct ControllerSet {
  std::string name;
  Leg *leg = nullptr;
  HighLevel high;
  Observer observer;
  Middle middle;
  Low low;
  Vec2 x_m = Vec2::Zero(), xm_hat = Vec2::Zero(), dxm_hat = Vec2::Zero(), ddxm_hat = Vec2::Zero();
  Vec2 tau_actd = Vec2::Zero();

  void initialise(const Measurement &m) {
    check_measurement(m);
    const Vec3 x_e = leg->back_pose(m.q);
    x_m = high.initialise(m.force_xy, x_e.head<2>());
    observer.reset(x_m);
    xm_hat = x_m;
    dxm_hat.setZero();
    ddxm_hat.setZero();
    middle.initialise(m.q, m.dq);
    const Vec2 tau0 = middle.step(m.q, m.dq, xm_hat, dxm_hat, ddxm_hat, false);
    low.initialise(tau0, m.q);
    tau_actd = tau0;
  }

  Vec2 step(const Measurement &m) {
    check_measurement(m);
    x_m = high.step(m.force_xy);
    observer.update(x_m, xm_hat, dxm_hat, ddxm_hat);
    tau_actd = middle.step(m.q, m.dq, xm_hat, dxm_hat, ddxm_hat, true);
    const Vec2 u = low.step(tau_actd, m.q, m.dq, m.p1, m.p2);
    if (!u.allFinite()) {
      StepFailure f("command", "controller " + name + " produced a non-finite valve command " +
                                   list_repr(u.data(), 2) + " at t = " + fmt("%.17g", m.t) + " s");
      f.t = m.t;
      f.values = u;
      throw f;
    }
    return u;
  }
};

// ---------------------------------------------------------------------------------------------
// Logged signals (sim/loop.py SIGNAL_NAMES and _log)
// ---------------------------------------------------------------------------------------------
enum Sig {
  S_t, S_x_h, S_x_e, S_F_hm, S_tau_ez, S_q, S_dq, S_P1, S_P2, S_F_L, S_u, S_u_cmd, S_theta_F,
  S_theta_q, S_theta_u, S_z1a, S_z2, S_z3, S_z4, S_x_m, S_dx_m, S_tau_actd, S_F_Ld, S_x_L, S_COUNT
};
static const char *kSigNames[S_COUNT] = {
    "t",  "x_h",     "x_e",     "F_hm",     "tau_ez",  "q",   "dq",   "P1",
    "P2", "F_L",     "u",       "u_cmd",    "theta_F", "theta_q", "theta_u", "z1a",
    "z2", "z3",      "z4",      "x_m",      "dx_m",    "tau_actd", "F_Ld", "x_L"};

nb::object to_numpy(const std::vector<double> &v, std::initializer_list<size_t> shape) {
  auto *heap = new std::vector<double>(v);
  if (heap->empty()) heap->push_back(0.0);  // a valid data pointer for a 0-element array
  nb::capsule owner(heap, [](void *p) noexcept { delete static_cast<std::vector<double> *>(p); });
  nb::ndarray<nb::numpy, double> arr(heap->data(), shape, owner);
  return arr.cast();
}

// ---------------------------------------------------------------------------------------------
// Config access
// ---------------------------------------------------------------------------------------------
nb::object item(const nb::dict &d, const char *key, const std::string &where) {
  if (!d.contains(key))
    throw std::invalid_argument("exodyn._native.Simulator: config " + where + " has no key '" +
                                key + "'");
  return d[key];
}
double get_f(const nb::dict &d, const char *key, const std::string &where) {
  return nb::cast<double>(item(d, key, where));
}
VecX get_v(const nb::dict &d, const char *key, const std::string &where, long n = -1) {
  VecX v = nb::cast<VecX>(item(d, key, where));
  if (n >= 0 && v.size() != n)
    throw std::invalid_argument("exodyn._native.Simulator: config " + where + "['" + key +
                                "'] has size " + std::to_string(v.size()) + ", expected " +
                                std::to_string(n));
  return v;
}
MatXR get_m(const nb::dict &d, const char *key, const std::string &where) {
  return nb::cast<MatXR>(item(d, key, where));
}
nb::dict get_d(const nb::dict &d, const char *key, const std::string &where) {
  return nb::cast<nb::dict>(item(d, key, where));
}

LegSpec parse_leg(const nb::dict &d, const std::string &where) {
  LegSpec s;
  s.urdf = nb::cast<std::string>(item(d, "urdf", where));
  s.gravity = get_f(d, "gravity", where);
  s.damping = get_v(d, "damping", where, 3);
  s.added_payload_mass = get_f(d, "added_payload_mass", where);
  s.link_lengths = get_v(d, "link_lengths", where, 3);
  return s;
}

HydParams parse_hyd(const nb::dict &d, const std::string &w) {
  HydParams p;
  p.ps = get_f(d, "supply_pressure", w);
  p.pr = get_f(d, "tank_pressure", w);
  p.be = get_f(d, "bulk_modulus", w);
  p.stroke = get_f(d, "stroke", w);
  p.vdead = get_f(d, "dead_volume", w);
  p.kq = get_f(d, "flow_gain", w);
  p.dp0 = get_f(d, "laminar_pressure_drop", w);
  p.valve_limit = get_f(d, "valve_limit", w);
  return p;
}

std::array<Cylinder, 2> parse_cylinders(const nb::list &l, const HydParams &hp,
                                        const std::string &w) {
  if (l.size() != 2) throw std::invalid_argument("exodyn._native.Simulator: " + w + " needs 2 cylinders");
  std::array<Cylinder, 2> out;
  for (size_t i = 0; i < 2; ++i) {
    const nb::dict d = nb::cast<nb::dict>(l[i]);
    const std::string wi = w + "[" + std::to_string(i) + "]";
    Cylinder &c = out[i];
    c.name = nb::cast<std::string>(item(d, "name", wi));
    c.A1 = get_f(d, "A1", wi);
    c.A2 = get_f(d, "A2", wi);
    c.A1sq = get_f(d, "A1sq", wi);
    c.A2sq = get_f(d, "A2sq", wi);
    c.ab = get_f(d, "ab", wi);
    c.a2b2 = get_f(d, "a2b2", wi);
    c.phi0 = get_f(d, "phi0", wi);
    c.l_ret = get_f(d, "l_retracted", wi);
    c.hp = hp;
  }
  return out;
}

Trajectory parse_traj(const nb::dict &d, int dim, const std::string &w) {
  Trajectory tr;
  tr.dim = dim;
  const std::string kind = nb::cast<std::string>(item(d, "kind", w));
  if (kind == "sinusoids") {
    tr.offset = get_v(d, "offset", w, dim);
    tr.omega = get_v(d, "omega", w);
    tr.phase = get_v(d, "phase", w, tr.omega.size());
    MatXR amp = get_m(d, "amplitude", w);
    if (amp.rows() != tr.omega.size() || (amp.rows() > 0 && amp.cols() != dim))
      throw std::invalid_argument("exodyn._native.Simulator: " + w + " amplitude has a wrong shape");
    tr.amplitude = amp;
  } else if (kind == "ppoly") {
    tr.sampled = true;
    tr.breaks = get_v(d, "breaks", w);
    tr.c0 = get_m(d, "c0", w);
    tr.c1 = get_m(d, "c1", w);
    tr.c2 = get_m(d, "c2", w);
    tr.first = get_v(d, "first", w, dim);
    tr.last = get_v(d, "last", w, dim);
    const Eigen::Index m = tr.breaks.size() - 1;
    if (m < 1 || tr.c0.cols() != m * dim || tr.c1.cols() != m * dim || tr.c2.cols() != m * dim)
      throw std::invalid_argument("exodyn._native.Simulator: " + w + " PPoly coefficients have a wrong shape");
  } else {
    throw std::invalid_argument("exodyn._native.Simulator: " + w + " has unknown kind '" + kind +
                                "' (sinusoids or ppoly)");
  }
  return tr;
}

Projection parse_proj(const nb::dict &d, const std::string &w, long n) {
  Projection p;
  p.lower = get_v(d, "lower", w, n);
  p.upper = get_v(d, "upper", w, n);
  p.rate = get_v(d, "rate", w, n);
  return p;
}

// ---------------------------------------------------------------------------------------------
// The simulator: one scenario's closed loop (sim/loop.py run_python)
// ---------------------------------------------------------------------------------------------
class Simulator {
 public:
  explicit Simulator(const nb::dict &cfg) {
    const std::string w = "";
    legs_.push_back(std::make_unique<Leg>(parse_leg(get_d(cfg, "nominal_leg", w), "nominal_leg")));
    legs_.push_back(std::make_unique<Leg>(parse_leg(get_d(cfg, "plant_leg", w), "plant_leg")));
    const nb::list changes = nb::cast<nb::list>(item(cfg, "payload_changes", w));
    for (size_t i = 0; i < changes.size(); ++i) {
      const nb::dict ch = nb::cast<nb::dict>(changes[i]);
      const std::string wi = "payload_changes[" + std::to_string(i) + "]";
      const double time = get_f(ch, "time", wi);
      legs_.push_back(std::make_unique<Leg>(parse_leg(get_d(ch, "leg", wi), wi + ".leg")));
      changes_.emplace_back(time, legs_.back().get());
    }
    plant_.leg = legs_[1].get();
    plant_.hp = parse_hyd(get_d(cfg, "plant_hydraulics", w), "plant_hydraulics");
    plant_.cyl = parse_cylinders(nb::cast<nb::list>(item(cfg, "plant_cylinders", w)), plant_.hp,
                                 "plant_cylinders");
    const nb::dict itf = get_d(cfg, "interface", w);
    plant_.K = get_v(itf, "stiffness", "interface", 2);
    plant_.Bhm = get_v(itf, "damping", "interface", 2);
    plant_.human = parse_traj(get_d(cfg, "human", w), 2, "human");
    plant_.posture = parse_traj(get_d(cfg, "posture", w), 1, "posture");

    dt_ = get_f(cfg, "dt", w);
    substeps_ = nb::cast<long>(item(cfg, "substeps", w));
    n_steps_ = nb::cast<long>(item(cfg, "n_steps", w));
    margin_ = get_f(cfg, "pressure_margin", w);
    if (!(dt_ > 0.0) || substeps_ < 1 || n_steps_ < 0)
      throw std::invalid_argument("exodyn._native.Simulator: need dt > 0, substeps >= 1, n_steps >= 0");
    x0_ = get_v(cfg, "x0", w, 10);

    const nb::dict nz = get_d(cfg, "noise", w);
    noise_active_ = nb::cast<bool>(item(nz, "active", "noise"));
    if (noise_active_) {
      const VecX sig = get_v(nz, "sigma", "noise", 4);
      for (int i = 0; i < 4; ++i) sigma_[static_cast<size_t>(i)] = sig[i];
      noise_ = get_m(nz, "samples", "noise");
      if (noise_.rows() != n_steps_ + 1 || noise_.cols() != 12)
        throw std::invalid_argument("exodyn._native.Simulator: noise samples must have shape (n_steps + 1, 12)");
    }

    parse_controller(get_d(cfg, "controller", w));
    reset();
  }

  // --- single pieces, for the equivalence tests -------------------------------------------
  Vec10 derivatives(double t, const Vec10 &x, const Vec2 &u) {
    Vec10 d;
    call_guarded([&] { plant_.evaluate(t, x, u, d, nullptr); });
    return d;
  }

  nb::dict outputs(double t, const Vec10 &x, const Vec2 &u) {
    Vec10 d;
    PlantOutputs o;
    call_guarded([&] { plant_.evaluate(t, x, u, d, &o); });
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
    return r;
  }

  void check_state(double t, const Vec10 &x) {
    call_guarded([&] { plant_.check_state(t, x, margin_); });
  }

  std::tuple<Vec2, Eigen::Matrix<double, 2, 4>, Eigen::Matrix<double, 2, 3>> regressor(
      const Vec3 &q, const Vec3 &dq, const Vec2 &dx_r, const Vec2 &ddx_r) {
    if (!ctrl_.middle.regressor)
      throw std::invalid_argument("exodyn._native.Simulator.regressor: the controller set has no "
                                  "regressor (C1); build the simulator with c2 or c3");
    Vec2 f0;
    Eigen::Matrix<double, 2, 4> Y;
    Eigen::Matrix<double, 2, 3> Y_B;
    Mat3 J, dJ;
    ctrl_.leg->kin(q, dq, J, dJ);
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

  nb::dict controller_signals() const {
    nb::dict s;
    s["x_m"] = ctrl_.x_m;
    s["dx_m"] = ctrl_.dxm_hat;
    s["z1a"] = ctrl_.high.z1a;
    s["z2"] = ctrl_.middle.z2;
    s["z3"] = ctrl_.middle.z3;
    s["z4"] = ctrl_.low.z4;
    s["tau_actd"] = ctrl_.tau_actd;
    s["F_Ld"] = ctrl_.low.F_Ld;
    s["u_cmd"] = ctrl_.low.u_cmd;
    s["theta_F"] = ctrl_.high.theta;
    s["theta_q"] = VecX(ctrl_.middle.theta);
    s["theta_u"] = ctrl_.low.theta;
    return s;
  }

  // --- timing, for benchmarks/ -------------------------------------------------------------
  // Seconds per call of each piece of one plant derivative, measured here with
  // std::chrono::steady_clock over n calls that cycle through the K given (t, state, u)
  // (benchmarks/__main__.py calls it several times and keeps the minimum). The pieces run on
  // the current plant leg; q and dq come from the state as in Plant._evaluate.
  nb::dict time_pieces(const VecX &times, const MatXR &states, const MatXR &inputs, long n) {
    const Eigen::Index K = times.size();
    if (K < 1 || states.rows() != K || states.cols() != 10 || inputs.rows() != K ||
        inputs.cols() != 2 || n < 1)
      throw std::invalid_argument("exodyn._native.Simulator.time_pieces: need times (K,), states "
                                  "(K, 10), u (K, 2) with K >= 1 and n >= 1");
    Leg &leg = *plant_.leg;
    std::vector<Vec3> qs, dqs, xes;
    std::vector<Mat3> Js;
    std::vector<Vec10> xs;
    std::vector<Vec2> us;
    call_guarded([&] {
      for (Eigen::Index k = 0; k < K; ++k) {
        double xz, dxz, ddxz;
        plant_.posture.evaluate(times[k], &xz, &dxz, &ddxz);
        const Vec10 x = states.row(k).transpose();
        const Vec3 x_e(x[2], x[3], xz), dx_e(x[4], x[5], dxz);
        const Vec3 q = leg.ik(x_e);
        const Mat3 J = leg.jacobian(q);
        xes.push_back(x_e);
        qs.push_back(q);
        Js.push_back(J);
        dqs.push_back(lu_solve(J, dx_e));
        xs.push_back(x);
        us.push_back(inputs.row(k).transpose());
      }
    });
    const Vec2 tau_act(60.0, -40.0), force(1.0, -1.0);
    double sink = 0.0;
    std::vector<std::pair<const char *, double>> times_s;  // filled without the GIL
    auto timeit = [&](const char *name, auto &&f) {
      const auto t0 = std::chrono::steady_clock::now();
      for (long i = 0; i < n; ++i) f(static_cast<size_t>(i % K));
      const auto t1 = std::chrono::steady_clock::now();
      times_s.emplace_back(name, std::chrono::duration<double>(t1 - t0).count() /
                                     static_cast<double>(n));
    };
    const Model &model = leg.model;
    Data &data = leg.data;
    PinArgs a;
    {
      nb::gil_scoped_release release;
      try {
        timeit("ik", [&](size_t k) { sink += leg.ik(xes[k])[0]; });
        timeit("crba", [&](size_t k) {
          a.set(qs[k]);
          sink += crba_local(model, data, a.q)(0, 0);
        });
        timeit("coriolis", [&](size_t k) {
          a.set(qs[k], dqs[k]);
          sink += pinocchio::computeCoriolisMatrix(model, data, a.q, a.v)(0, 0);
        });
        timeit("gravity", [&](size_t k) {
          a.set(qs[k]);
          sink += pinocchio::computeGeneralizedGravity(model, data, a.q)[0];
        });
        timeit("nle", [&](size_t k) {
          a.set(qs[k], dqs[k]);
          sink += pinocchio::nonLinearEffects(model, data, a.q, a.v)[0];
        });
        timeit("jacobian", [&](size_t k) { sink += leg.jacobian(qs[k])(0, 0); });
        timeit("jacobian_dot", [&](size_t k) {
          Mat3 J, dJ;
          leg.kin(qs[k], dqs[k], J, dJ);
          sink += dJ(0, 0);
        });
        timeit("floor", [&](size_t k) { sink += leg.floor_calls(qs[k], dqs[k]); });
        timeit("floor_reference",
               [&](size_t k) { sink += leg.floor_calls_reference(qs[k], dqs[k]); });
        timeit("projection", [&](size_t k) { sink += leg.cartesian(qs[k], dqs[k]).M_x(0, 0); });
        timeit("constrained_acc", [&](size_t k) {
          Vec2 dd;
          double tz;
          leg.constrained_acc(qs[k], dqs[k], inv3(leg.jacobian(qs[k])), tau_act, force, 0.0, dd,
                              tz);
          sink += tz;
        });
        timeit("constrained_acc_reference", [&](size_t k) {
          Vec2 dd;
          double tz;
          leg.constrained_acc_reference(qs[k], dqs[k], tau_act, force, 0.0, dd, tz);
          sink += tz;
        });
        timeit("derivative", [&](size_t k) {
          Vec10 d;
          plant_.evaluate(times[static_cast<Eigen::Index>(k)], xs[k], us[k], d, nullptr);
          sink += d[4];
        });
        plant_.reference_order = true;
        timeit("derivative_reference", [&](size_t k) {
          Vec10 d;
          plant_.evaluate(times[static_cast<Eigen::Index>(k)], xs[k], us[k], d, nullptr);
          sink += d[4];
        });
        plant_.reference_order = false;
        if (ctrl_.middle.regressor) {
          Regressor &reg = *ctrl_.middle.regressor;
          timeit("regressor", [&](size_t k) {
            Mat3 J, dJ;
            ctrl_.leg->kin(qs[k], dqs[k], J, dJ);
            Vec2 f0;
            Eigen::Matrix<double, 2, 4> Y;
            Eigen::Matrix<double, 2, 3> Y_B;
            const Vec3 dx_e = J * dqs[k];
            reg.evaluate(qs[k], dqs[k], dx_e.head<2>(), Vec2(0.1, -0.1), J, dJ, f0, Y, Y_B);
            sink += f0[0];
          });
        }
      } catch (const StepFailure &e) {
        plant_.reference_order = false;
        throw std::runtime_error("exodyn._native: " + e.kind + ": " + e.message);
      }
    }
    nb::dict r;
    for (const auto &[name, sec] : times_s) r[name] = sec;
    r["n"] = n;
    r["sink"] = sink;
    return r;
  }

  // Seconds per ControllerSet.step over recorded measurements: each of `passes` passes
  // re-initialises the controller on row 0 (not timed) and steps through rows 1..K-1 (timed).
  // Row layout: t, force_xy (2), tau_ez, q (3), dq (3), p1 (2), p2 (2). Rewinds (reset())
  // afterwards.
  double time_controller(const MatXR &meas, long passes) {
    if (meas.rows() < 2 || meas.cols() != 14 || passes < 1)
      throw std::invalid_argument("exodyn._native.Simulator.time_controller: need measurements "
                                  "(K >= 2, 14) and passes >= 1");
    auto row = [&](Eigen::Index k) {
      const auto m = meas.row(k);
      return Measurement{m[0], Vec2(m[1], m[2]), m[3], Vec3(m[4], m[5], m[6]),
                         Vec3(m[7], m[8], m[9]), Vec2(m[10], m[11]), Vec2(m[12], m[13])};
    };
    std::vector<Measurement> ms;
    for (Eigen::Index k = 0; k < meas.rows(); ++k) ms.push_back(row(k));
    double total = 0.0;
    long steps = 0;
    {
      nb::gil_scoped_release release;
      call_guarded([&] {
        for (long p = 0; p < passes; ++p) {
          ctrl_.initialise(ms[0]);
          const auto t0 = std::chrono::steady_clock::now();
          for (size_t k = 1; k < ms.size(); ++k) ctrl_.step(ms[k]);
          const auto t1 = std::chrono::steady_clock::now();
          total += std::chrono::duration<double>(t1 - t0).count();
          steps += static_cast<long>(ms.size()) - 1;
        }
      });
    }
    reset();
    return total / static_cast<double>(steps);
  }

  // --- the closed loop -------------------------------------------------------------------
  // Start a run: state x0, payload changes rewound, first measurement (noise row 0),
  // controller initialised, logs cleared.
  void reset() {
    x_ = x0_;
    k_ = 0;
    change_idx_ = 0;
    plant_.leg = legs_[1].get();
    status_ = "running";
    failure_.reset();
    for (auto &v : logs_) v.clear();
    for (auto &v : logs_) v.reserve(static_cast<size_t>(n_steps_ + 1) * 4);
    n_logged_ = 0;
    call_guarded([&] {
      measure(0.0);
      ctrl_.initialise(meas_);
    });
  }

  // Advance by up to n iterations of the loop of run_python (measure, control, log, RK4
  // substeps, check); iteration k = n_steps only logs. Checks for Ctrl-C every 64 iterations.
  nb::dict run(long n) {
    {
      nb::gil_scoped_release release;
      run_impl(n);
    }
    nb::dict r;
    r["status"] = status_;
    r["iterations"] = k_;
    r["n_logged"] = n_logged_;
    r["changes_applied"] = static_cast<long>(change_idx_);
    r["periods"] = std::min(k_, n_steps_) - ((status_ == "diverged" || status_ == "error") ? 1 : 0);
    if (failure_) {
      r["kind"] = failure_->kind;
      r["name"] = failure_->name;
      r["message"] = failure_->message;
      r["t"] = failure_->t;
      r["index"] = failure_->index;
      r["values"] = failure_->values;
    }
    return r;
  }

  nb::dict logs() const {
    nb::dict d;
    const size_t n = static_cast<size_t>(n_logged_);
    for (int s = 0; s < S_COUNT; ++s) {
      const size_t cols = static_cast<size_t>(cols_[static_cast<size_t>(s)]);
      if (s == S_t || s == S_tau_ez)
        d[kSigNames[s]] = to_numpy(logs_[static_cast<size_t>(s)], {n});
      else
        d[kSigNames[s]] = to_numpy(logs_[static_cast<size_t>(s)], {n, cols});
    }
    return d;
  }

  Vec10 state() const { return x_; }
  long n_steps() const { return n_steps_; }

 private:
  std::vector<std::unique_ptr<Leg>> legs_;  // 0: nominal (controllers), 1: plant, 2..: payload
  std::vector<std::pair<double, Leg *>> changes_;
  Plant plant_;
  ControllerSet ctrl_;
  double dt_ = 1e-3, margin_ = 1e6;
  long substeps_ = 20, n_steps_ = 0;
  Vec10 x0_ = Vec10::Zero(), x_ = Vec10::Zero();
  bool noise_active_ = false;
  std::array<double, 4> sigma_{};  // force, position, velocity, pressure
  MatXR noise_;
  long k_ = 0, n_logged_ = 0;
  size_t change_idx_ = 0;
  std::string status_ = "running";
  std::unique_ptr<StepFailure> failure_;
  Measurement meas_;
  PlantOutputs out_;
  std::array<std::vector<double>, S_COUNT> logs_;
  std::array<int, S_COUNT> cols_{};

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

  void parse_controller(const nb::dict &c) {
    const std::string w = "controller";
    ControllerSet &cs = ctrl_;
    cs.name = nb::cast<std::string>(item(c, "name", w));
    const std::string middle = nb::cast<std::string>(item(c, "middle", w));
    cs.leg = legs_[0].get();
    const double dt = dt_;
    // high level
    const nb::dict h = get_d(c, "high", w);
    cs.high.K1 = get_v(h, "K1", "high", 2);
    cs.high.kf0 = get_v(h, "kf0", "high", 2);
    cs.high.delta_range = get_f(h, "delta_range", "high");
    const VecX cb = get_v(h, "compliance_bounds", "high", 2);
    cs.high.cb_lo = cb[0];
    cs.high.cb_hi = cb[1];
    cs.high.rate = get_v(h, "rate", "high", 4);
    cs.high.dt = dt;
    // observer
    const nb::dict o = get_d(c, "observer", w);
    const MatXR T = get_m(o, "transition", "observer");
    if (T.rows() != 3 || T.cols() != 3)
      throw std::invalid_argument("exodyn._native.Simulator: observer transition must be 3x3");
    cs.observer.transition = T;
    cs.observer.input_gain = get_v(o, "input_gain", "observer", 3);
    cs.observer.slope_gain = get_v(o, "slope_gain", "observer", 3);
    // middle level
    Middle &m = cs.middle;
    m.leg = cs.leg;
    m.dt = dt;
    if (middle == "c1") {
      m.kind = Middle::C1;
      const nb::dict p = get_d(c, "pid", w);
      m.Kp = get_v(p, "Kp", "pid", 2);
      m.Ki = get_v(p, "Ki", "pid", 2);
      m.Kd = get_v(p, "Kd", "pid", 2);
      m.Vf = get_v(p, "Vf", "pid", 2);
      m.theta0 = VecX(0);
      m.theta = VecX(0);
    } else if (middle == "c2" || middle == "c3") {
      m.kind = middle == "c2" ? Middle::C2 : Middle::C3;
      const nb::dict a = get_d(c, "arc", w);
      m.K2 = get_v(a, "K2", "arc", 2);
      m.K3 = get_v(a, "K3", "arc", 2);
      m.proj = parse_proj(a, "arc", 9);
      m.theta0 = get_v(a, "theta0", "arc", 9);
      m.theta = m.theta0;
      m.regressor = std::make_unique<Regressor>(cs.leg);
    } else {
      throw std::invalid_argument("exodyn._native.Simulator: unknown middle level '" + middle + "'");
    }
    // low level
    const nb::dict l = get_d(c, "low", w);
    cs.low.hp = parse_hyd(get_d(l, "hydraulics", "low"), "low.hydraulics");
    cs.low.cyl = parse_cylinders(nb::cast<nb::list>(item(l, "cylinders", "low")), cs.low.hp,
                                 "low.cylinders");
    cs.low.K4 = get_v(l, "K4", "low", 2);
    cs.low.proj = parse_proj(l, "low", 4);
    cs.low.alpha = get_f(l, "alpha", "low");
    cs.low.beta_min = get_f(l, "beta_min", "low");
    cs.low.dt = dt;
    cs.low.theta = Vec4(cs.low.hp.be, cs.low.hp.be, 0.0, 0.0);

    const int nq = (m.kind == Middle::C1) ? 0 : 9;
    cols_ = {1, 2, 3, 2, 1, 3, 3, 2, 2, 2, 2, 2, 4, nq, 4, 2, 2, 2, 2, 2, 2, 2, 2, 2};
  }

  // sim/loop.py _measure
  void measure(double t) {
    Vec10 d;
    plant_.evaluate(t, x_, Vec2::Zero(), d, &out_);
    meas_.t = t;
    meas_.force_xy = out_.force_xy;
    meas_.tau_ez = out_.tau_ez;
    meas_.q = out_.q;
    meas_.dq = out_.dq;
    meas_.p1 = out_.p1;
    meas_.p2 = out_.p2;
    if (noise_active_) {
      const auto w = noise_.row(k_);
      for (int i = 0; i < 2; ++i) meas_.force_xy[i] = out_.force_xy[i] + sigma_[0] * w[i];
      for (int i = 0; i < 3; ++i) meas_.q[i] = out_.q[i] + sigma_[1] * w[2 + i];
      for (int i = 0; i < 3; ++i) meas_.dq[i] = out_.dq[i] + sigma_[2] * w[5 + i];
      for (int i = 0; i < 2; ++i) meas_.p1[i] = out_.p1[i] + sigma_[3] * w[8 + i];
      for (int i = 0; i < 2; ++i) meas_.p2[i] = out_.p2[i] + sigma_[3] * w[10 + i];
    }
  }

  template <typename V>
  void push(Sig s, const V &v) {
    auto &dst = logs_[static_cast<size_t>(s)];
    for (Eigen::Index i = 0; i < v.size(); ++i) dst.push_back(v[i]);
  }

  // sim/loop.py _log
  void log(double t, const Vec2 &u) {
    logs_[S_t].push_back(t);
    push(S_x_h, out_.x_h);
    push(S_x_e, out_.x_e);
    push(S_F_hm, out_.force_xy);
    logs_[S_tau_ez].push_back(out_.tau_ez);
    push(S_q, out_.q);
    push(S_dq, out_.dq);
    push(S_P1, out_.p1);
    push(S_P2, out_.p2);
    push(S_F_L, out_.cylinder_force);
    push(S_x_L, out_.piston_position);
    push(S_u, u);
    push(S_u_cmd, ctrl_.low.u_cmd);
    push(S_theta_F, ctrl_.high.theta);
    push(S_theta_q, ctrl_.middle.theta);
    push(S_theta_u, ctrl_.low.theta);
    push(S_z1a, ctrl_.high.z1a);
    push(S_z2, ctrl_.middle.z2);
    push(S_z3, ctrl_.middle.z3);
    push(S_z4, ctrl_.low.z4);
    push(S_x_m, ctrl_.x_m);
    push(S_dx_m, ctrl_.dxm_hat);
    push(S_tau_actd, ctrl_.tau_actd);
    push(S_F_Ld, ctrl_.low.F_Ld);
    ++n_logged_;
  }

  // The RK4 substeps of run_python over one control period from t with u held.
  void rk4(double t, const Vec2 &u) {
    const double h = dt_ / static_cast<double>(substeps_);
    const double hh = 0.5 * h;
    const double h6 = h / 6.0;
    Vec10 k1, k2, k3, k4, xs;
    for (long j = 0; j < substeps_; ++j) {
      const double tj = t + static_cast<double>(j) * h;
      plant_.evaluate(tj, x_, u, k1, nullptr);
      xs = x_ + hh * k1;
      plant_.evaluate(tj + 0.5 * h, xs, u, k2, nullptr);
      xs = x_ + hh * k2;
      plant_.evaluate(tj + 0.5 * h, xs, u, k3, nullptr);
      xs = x_ + h * k3;
      plant_.evaluate(tj + h, xs, u, k4, nullptr);
      Vec10 sum = k1 + 2.0 * k2;
      sum = sum + 2.0 * k3;
      sum = sum + k4;
      x_ = x_ + h6 * sum;
    }
  }

  void run_impl(long n) {
    long done = 0;
    while (status_ == "running" && done < n) {
      const double t = static_cast<double>(k_) * dt_;
      while (change_idx_ < changes_.size() && t >= changes_[change_idx_].first - 1e-12)
        plant_.leg = changes_[change_idx_++].second;
      try {
        if (k_ > 0) measure(t);
        const Vec2 u = ctrl_.step(meas_);
        log(t, u);
        if (k_ == n_steps_) {
          status_ = "complete";
          ++k_;
          break;
        }
        rk4(t, u);
        plant_.check_state(t + dt_, x_, margin_);
      } catch (const StepFailure &e) {
        failure_ = std::make_unique<StepFailure>(e);
        status_ = (e.kind == "state") ? "diverged" : "error";
        ++k_;
        break;
      }
      ++k_;
      ++done;
      if ((k_ & 63) == 0) {
        nb::gil_scoped_acquire acquire;
        if (PyErr_CheckSignals() != 0) {
          PyErr_Clear();
          status_ = "interrupted";
        }
      }
    }
  }
};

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

// Seconds per call of Pinocchio's rigid-body algorithms on any URDF model (built as
// pinocchio.buildModelFromUrdf does: no free-flyer, the URDF's gravity), measured here with
// std::chrono over n calls at (q, v, tau); `frame` names the frame of computeFrameJacobian
// (LOCAL_WORLD_ALIGNED). For the benchmarks' scaling with the degrees of freedom.
nb::dict time_rigid_body(const std::string &urdf_path, const Vector &q, const Vector &v,
                         const Vector &tau, const std::string &frame, long n) {
  pinocchio::Model model;
  try {
    pinocchio::urdf::buildModel(urdf_path, model);
  } catch (const std::exception &e) {
    throw std::invalid_argument("exodyn._native: cannot build a Pinocchio model from URDF '" +
                                urdf_path + "': " + e.what());
  }
  if (q.size() != model.nq || v.size() != model.nv || tau.size() != model.nv || n < 1)
    throw std::invalid_argument("exodyn._native.time_rigid_body: q needs nq = " +
                                std::to_string(model.nq) + ", v and tau nv = " +
                                std::to_string(model.nv) + " entries, n >= 1");
  if (!model.existFrame(frame))
    throw std::invalid_argument("exodyn._native.time_rigid_body: no frame '" + frame + "'");
  const pinocchio::FrameIndex fid = model.getFrameId(frame);
  pinocchio::Data data(model);
  Matrix6x J6 = Matrix6x::Zero(6, model.nv);
  double sink = 0.0;
  std::vector<std::pair<const char *, double>> times_s;  // filled without the GIL
  auto timeit = [&](const char *name, auto &&f) {
    f();  // warm-up
    const auto t0 = std::chrono::steady_clock::now();
    for (long i = 0; i < n; ++i) f();
    const auto t1 = std::chrono::steady_clock::now();
    times_s.emplace_back(name, std::chrono::duration<double>(t1 - t0).count() /
                                   static_cast<double>(n));
  };
  {
    nb::gil_scoped_release release;
    timeit("crba", [&] { sink += crba_local(model, data, q)(0, 0); });
    timeit("nle", [&] { sink += pinocchio::nonLinearEffects(model, data, q, v)[0]; });
    timeit("gravity", [&] { sink += pinocchio::computeGeneralizedGravity(model, data, q)[0]; });
    timeit("coriolis", [&] { sink += pinocchio::computeCoriolisMatrix(model, data, q, v)(0, 0); });
    // aba's generic wrapper would instantiate the algorithm in this TU (+1.3 GB to compile);
    // with Eigen::Ref arguments it is libpinocchio_default's explicit instantiation.
    const CRef qr(q), vr(v), taur(tau);
    timeit("aba", [&] {
      sink += pinocchio::aba<double, 0, pinocchio::JointCollectionDefaultTpl, CRef, CRef, CRef>(
          model, data, qr, vr, taur, pinocchio::Convention::LOCAL)[0];
    });
    timeit("frame_jacobian", [&] {
      pinocchio::computeFrameJacobian(model, data, q, fid, pinocchio::LOCAL_WORLD_ALIGNED, J6);
      sink += J6(0, 0);
    });
  }
  nb::dict r;
  for (const auto &[name, sec] : times_s) r[name] = sec;
  r["nq"] = static_cast<long>(model.nq);
  r["nv"] = static_cast<long>(model.nv);
  r["njoints"] = static_cast<long>(model.njoints);
  r["nframes"] = static_cast<long>(model.nframes);
  r["n"] = n;
  r["sink"] = sink;
  return r;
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
  info["simulator_api"] = 2;  // 2: time_pieces, time_controller, time_rigid_body
  return info;
}

}  // namespace exodyn

NB_MODULE(_native, m) {
  using exodyn::Simulator;
  m.doc() = "exodyn native backend (C++/Pinocchio, built with nanobind)";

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
           "ConstrainedRegressor(nominal leg).evaluate(q, dq, dx_r, ddx_r) -> (f0, Y, Y_B).")
      .def("beta_nominal", &Simulator::beta_nominal)
      .def("controller_initialise", &Simulator::controller_initialise, "t"_a, "force_xy"_a,
           "tau_ez"_a, "q"_a, "dq"_a, "p1"_a, "p2"_a, "ControllerSet.initialise(Measurement(...)).")
      .def("controller_step", &Simulator::controller_step, "t"_a, "force_xy"_a, "tau_ez"_a, "q"_a,
           "dq"_a, "p1"_a, "p2"_a, "ControllerSet.step(Measurement(...)) -> u (V).")
      .def("controller_signals", &Simulator::controller_signals, "ControllerSet.signals().")
      .def("reset", &Simulator::reset,
           "Rewind to t = 0: state x0, first measurement, controller initialised, logs cleared.")
      .def("run", &Simulator::run, "n"_a,
           "Advance by up to n loop iterations (n_steps + 1 in a whole run); returns a dict with\n"
           "status (running, complete, diverged, error, interrupted), iterations, n_logged,\n"
           "periods, changes_applied (payload changes done) and, after a failure, kind, name,\n"
           "message, t, index, values.")
      .def("time_pieces", &Simulator::time_pieces, "t"_a, "states"_a, "u"_a, "n"_a,
           "Seconds per call (measured in C++, std::chrono, n calls cycling through the K\n"
           "given t (K,), states (K, 10), u (K, 2)) of the pieces of one plant derivative:\n"
           "ik, crba, coriolis, gravity, nle, jacobian, jacobian_dot, floor (just the Pinocchio\n"
           "calls one derivative makes), floor_reference (those of the Python reference's\n"
           "derivative), projection (Eq. 3 from M, C, G, J, dJ/dt),\n"
           "constrained_acc, constrained_acc_reference, derivative, derivative_reference (the\n"
           "Eq. 7 solve in the Python reference's order) and regressor (C2/C3). For benchmarks/.")
      .def("time_controller", &Simulator::time_controller, "measurements"_a, "passes"_a,
           "Seconds per ControllerSet.step (C++ timing) over recorded measurements (K, 14):\n"
           "t, force_xy, tau_ez, q, dq, p1, p2; each pass re-initialises on row 0. Rewinds\n"
           "the simulator afterwards. For benchmarks/.")
      .def("logs", &Simulator::logs, "The logged signals so far (sim.loop.SIGNAL_NAMES).")
      .def("state", &Simulator::state, "The current plant state (10,).")
      .def_prop_ro("n_steps", &Simulator::n_steps);
}
