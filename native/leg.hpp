// exodyn native backend: the stance leg on Pinocchio (exodyn/leg.py StanceLeg).

#pragma once

#include "failure.hpp"
#include "linalg.hpp"
#include "types.hpp"

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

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

// pinocchio.buildModelFromUrdf: no free-flyer, the URDF's own gravity
inline pinocchio::Model build_urdf_model(const std::string &urdf_path) {
  pinocchio::Model model;
  try {
    pinocchio::urdf::buildModel(urdf_path, model);
  } catch (const std::exception &e) {
    throw std::invalid_argument("exodyn._native: cannot build a Pinocchio model from URDF '" +
                                urdf_path + "': " + e.what());
  }
  return model;
}

// the model with exodyn's gravity (0, -9.81, 0)
inline pinocchio::Model load_urdf_model(const std::string &urdf_path) {
  pinocchio::Model model = build_urdf_model(urdf_path);
  model.gravity.linear(kGravity);
  return model;
}

// Joint-space M, C, G of any URDF model (the stage-1 binding, for the tests)
inline std::tuple<Matrix, Matrix, Vector> joint_space_dynamics(const std::string &urdf_path,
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
inline void joint_dynamics(const Model &model, Data &data, PinArgs &args, const Vec3 &q, const Vec3 &dq,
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

  // StanceLeg.inverse_kinematics_unchecked (analytic, knee branch q2 > 0); throws a "kinematics" failure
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

  // StanceLeg.constrained_acceleration_unchecked (Eq. 7), after jacobian(q) = J at the same q, Ji = J^-1. The same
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
    solve_constrained(M_x, h, gen, force_xy, ddx_ez, ddx_ea, tau_ez);
  }

  // Eq. (7) with the back's rotation prescribed: M_x [ddx_ea; ddx_ez] + h = gen + [F; tau_ez]
  // solved for ddx_ea (the first two rows) and tau_ez (the third), gen = J^-T [0; tau_act].
  static void solve_constrained(const Mat3 &M_x, const Vec3 &h, const Vec3 &gen,
                                const Vec2 &force_xy, double ddx_ez, Vec2 &ddx_ea,
                                double &tau_ez) {
    Vec2 rhs;
    for (int i = 0; i < 2; ++i) rhs[i] = gen[i] + force_xy[i] - h[i] - M_x(i, 2) * ddx_ez;
    const Mat2 Ma = M_x.topLeftCorner<2, 2>();
    ddx_ea = lu_solve(Ma, rhs);
    const double dot = M_x(2, 0) * ddx_ea[0] + M_x(2, 1) * ddx_ea[1];
    tau_ez = dot + M_x(2, 2) * ddx_ez + h[2] - gen[2];
  }

  // The reference's own order (StanceLeg.constrained_acceleration_unchecked through _cartesian: Coriolis matrix,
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
    solve_constrained(cd.M_x, h, gen, force_xy, ddx_ez, ddx_ea, tau_ez);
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
  // StanceLeg.jacobian, then constrained_acceleration_unchecked -> _cartesian -> _joint_dynamics and _kin),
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

}  // namespace exodyn
