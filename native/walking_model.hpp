// exodyn native backend: the walking model and its constraint rows (exodyn/walking/{model,
// constraints}.py, docs/design.md §10.1), mirrored operation by operation.
//
// State (exodyn.walking.plant.STATE_NAMES): p = [x_b, y_b, theta_b, 6 joints] (m, rad), dp/dt
// (world frame), P1, P2 of the four cylinders (left knee, left hip, right knee, right hip; Pa),
// the spools' x_v, dx_v/dt with the spool modelled, then the discrete part: mode (0 double,
// 1 left, 2 right support), the soles' weld poses, armed flags, weld times.
//
// In a phase: M a + h = tau + J_c^T lambda, tau = S^T tau_cyl - B v + J_b^T F_b
// + sum_feet J_a^T F_f, the rows of the mode J_c a = gamma,
// gamma = -dJ/dt v + a_ref - 2 w (J v - v_ref) - w^2 (phi - phi_ref), solved as one KKT system
// [M J^T; J 0] [a; -lambda] = [tau - h; gamma] (LU with partial pivoting, as numpy.linalg.solve).
// The straps: F_b = K_b (x_hb - x_b) + B_b (dx_hb - dx_b), F_f = K_f (x_hf - x_f) + B_f (...).
// The cylinders (docs/design.md §3, §7): tau_i = (F_L - F_f) dl/dq_i, dP/dt of Eq. 1.

#pragma once

#include "hydraulics.hpp"
#include "types.hpp"
#include "walking_gait.hpp"

#include <Eigen/LU>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace exodyn {

using Mat39 = Eigen::Matrix<double, 3, 9>;
using Vec9 = Eigen::Matrix<double, 9, 1>;
using Mat9 = Eigen::Matrix<double, 9, 9>;
// the walking state: 37 entries, 45 with the spool modelled
using WState = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 45, 1>;

// wrap_angle: into (-pi, pi]
inline double wrap_angle(double a) {
  const double r = std::remainder(a, 2.0 * kPi);
  return r == -kPi ? kPi : r;
}
// _back_angle: atan2(s, c) in (-3pi/2, pi/2]
inline double back_angle(double c, double s) {
  return -0.5 * kPi + wrap_angle(std::atan2(s, c) + 0.5 * kPi);
}

// Frames the plant reads (WalkingModel.terms), in this order.
enum WFrame { F_BACK = 0, F_LANKLE, F_RANKLE, F_LSOLE, F_RSOLE, F_COUNT };
constexpr const char *kWFrameNames[F_COUNT] = {"back_contact", "left_ankle", "right_ankle",
                                               "left_sole", "right_sole"};

struct WTerms {
  Mat9 M;
  Vec9 h;
  Vec3 pose[F_COUNT];  // (x, y, angle); the ankles' angle, read by nothing, is NaN
  Mat39 J[F_COUNT];
  Vec3 drift[F_COUNT];
};

// The constraint rows of a mode (constraints.constraint_set), at most 7.
struct WRows {
  int m = 0;
  Eigen::Matrix<double, Eigen::Dynamic, 9, 0, 7, 9> J;
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 7, 1> drift, pos, vres, vref, aref;
};

struct WOutputs {
  WState rate;
  int mode = 0;
  Vec2 Fb, Ff[2];
  bool welded[2] = {false, false};
  Vec3 weld[2];
  Vec2 tau_wearer;
  Vec4 x_l, dx_l, force, friction, torque;
  double drift = 0.0;
  Vec2 hb, ha[2];
  double sole_y[2] = {0.0, 0.0};  // the soles' heights (m): the events' functions
};

// world coordinates p (9) -> Pinocchio's q (10); world rates -> v (WalkingModel.configuration,
// WalkingModel.velocity)
inline Vec10 walking_configuration(const Vec9 &p) {
  Vec10 q;
  q << p[0], p[1], std::cos(p[2]), std::sin(p[2]), p.tail<6>();
  return q;
}
inline Vec9 walking_velocity(const Vec10 &q, const Vec9 &r) {
  const double c = q[2], s = q[3];
  Vec9 v;
  v << c * r[0] + s * r[1], -s * r[0] + c * r[1], r[2], r.tail<6>();
  return v;
}

class WalkingModelN {
 public:
  pinocchio::Model model;
  mutable pinocchio::Data data;
  pinocchio::FrameIndex fid[F_COUNT];
  // what the model was built from (build's arguments): two models built from the same are
  // the same model (the same terms at every (q, v))
  std::string urdf_path;
  double payload = -1.0, gravity_value = 0.0;

  bool same_as(const WalkingModelN &o) const {
    return urdf_path == o.urdf_path && payload == o.payload && gravity_value == o.gravity_value;
  }

  // exodyn/walking/model.py WalkingModel(urdf, payload_mass, gravity); payload_mass < 0: keep
  // the file's
  void build(const std::string &urdf, double payload_mass, double gravity) {
    try {
      pinocchio::urdf::buildModel(urdf, pinocchio::JointModelPlanar(), model);
    } catch (const std::exception &e) {
      throw std::invalid_argument("exodyn._native.WalkingPlant: " + urdf +
                                  ": Pinocchio could not build the model: " + e.what());
    }
    if (model.nq != 10 || model.nv != 9)
      throw std::invalid_argument("exodyn._native.WalkingPlant: " + urdf +
                                  ": expected a planar root and six joints (nq = 10)");
    for (int f = 0; f < F_COUNT; ++f) {
      if (!model.existFrame(kWFrameNames[f]))
        throw std::invalid_argument("exodyn._native.WalkingPlant: " + urdf + ": missing frame '" +
                                    kWFrameNames[f] + "'");
      fid[f] = model.getFrameId(kWFrameNames[f]);
    }
    model.gravity.linear(Eigen::Vector3d(0.0, -gravity, 0.0));
    if (payload_mass >= 0.0) set_payload(payload_mass, urdf);
    data = pinocchio::Data(model);
    urdf_path = urdf;
    payload = payload_mass;
    gravity_value = gravity;
  }

  // WalkingModel._set_payload: the payload point mass of frame payload_mount set to mass (kg);
  // the joint's dynamic parameters change by (mass - old mass) times those of a unit point
  // mass at the lever (linear in the mass).
  void set_payload(double mass, const std::string &urdf) {
    if (!model.existFrame("payload_mount"))
      throw std::invalid_argument("exodyn._native.WalkingPlant: " + urdf +
                                  ": no 'payload_mount' fixed joint for the payload");
    const auto id = model.getFrameId("payload_mount");
    pinocchio::Frame frame = model.frames[id];
    const pinocchio::Inertia old = frame.inertia;
    if (mass == old.mass()) return;  // the file's payload (the Python model left unchanged)
    const Eigen::Vector3d lever = frame.placement.act(old.lever());
    const auto unit =
        pinocchio::Inertia(1.0, lever, Eigen::Matrix3d::Zero()).toDynamicParameters();
    Eigen::Matrix<double, 10, 1> params = model.inertias[frame.parentJoint].toDynamicParameters();
    params = params + (mass - old.mass()) * unit;
    model.inertias[frame.parentJoint] = pinocchio::Inertia::FromDynamicParameters(params);
    frame.inertia = pinocchio::Inertia(mass, old.lever(), Eigen::Matrix3d::Zero());
    model.frames[id] = frame;
  }

  double total_mass() const {
    double m = 0.0;
    for (const auto &in : model.inertias) m += in.mass();
    return m;
  }

  // WalkingPlant.pinocchio_state: q = [x, y, cos th, sin th, joints],
  // v = [R(th)^T (dx, dy), dth, joint rates]
  static void pinocchio_state(const WState &x, Eigen::Matrix<double, 10, 1> &q, Vec9 &v) {
    q[0] = x[0];
    q[1] = x[1];
    q[2] = std::cos(x[2]);
    q[3] = std::sin(x[2]);
    for (int i = 0; i < 6; ++i) q[4 + i] = x[3 + i];
    const double c = q[2], s = q[3];
    v[0] = c * x[9] + s * x[10];
    v[1] = -s * x[9] + c * x[10];
    v[2] = x[11];
    for (int i = 0; i < 6; ++i) v[3 + i] = x[12 + i];
  }

  Vec3 pose_of(int f) const {
    const auto &M = data.oMf[fid[f]];
    const auto &p = M.translation();
    const auto &R = M.rotation();
    const double angle = f == F_BACK ? back_angle(R(0, 0), R(1, 0)) : std::atan2(R(1, 0), R(0, 0));
    return Vec3(p[0], p[1], angle);
  }

  // WalkingModel.frame_pose (forward kinematics of q alone)
  Vec3 frame_pose(const Eigen::Matrix<double, 10, 1> &q, int f) const {
    pinocchio::forwardKinematics(model, data, q);
    pinocchio::updateFramePlacement(model, data, fid[f]);
    return pose_of(f);
  }

  // WalkingModel.terms_unchecked: M, h, the frame placements, LOCAL_WORLD_ALIGNED Jacobians
  // (rows 0, 1, 5) and classical accelerations (rows 0, 1, 5). The reference calls
  // pinocchio::computeAllTerms; here one pass of the same recursion (TermsForward and
  // TermsBackward below: computeAllTerms' steps, the same operations in the same order) keeps
  // only what the plant reads: the joint placements, velocities, accelerations at a = 0 (for
  // the frames' drifts), the world-frame joint Jacobians data.J, M (upper triangle, CRBA in
  // the world frame) and h = nle (RNEA at a = 0); not the centre of mass, the centroidal
  // terms, dJ/dt or the energies. Only the five frames' placements are updated (the model
  // has 33). The same numbers bit for bit as computeAllTerms (tests/test_walking_native.py
  // checks the derivatives against the reference).
  void terms(const Eigen::Matrix<double, 10, 1> &q, const Vec9 &v, WTerms &t) const {
    data.v[0].setZero();
    data.a[0].setZero();
    data.a_gf[0] = -model.gravity;
    data.oYcrb[0].setZero();
    for (pinocchio::JointIndex i = 1; i < static_cast<pinocchio::JointIndex>(model.njoints); ++i)
      TermsForward::run(model.joints[i], data.joints[i],
                        TermsForward::ArgsType(model, data, q, v));
    for (pinocchio::JointIndex i = static_cast<pinocchio::JointIndex>(model.njoints - 1); i > 0;
         --i)
      TermsBackward::run(model.joints[i], data.joints[i], TermsBackward::ArgsType(model, data));
    data.M.diagonal() += model.armature;
    for (int f = 0; f < F_COUNT; ++f) pinocchio::updateFramePlacement(model, data, fid[f]);
    t.h = data.nle;
    t.M = data.M;
    t.M.template triangularView<Eigen::StrictlyLower>() = t.M.transpose();
    Eigen::Matrix<double, 6, 9> J6;  // fixed size: no allocation per call
    for (int f = 0; f < F_COUNT; ++f) {
      if (f == F_LANKLE || f == F_RANKLE) {  // the straps read the ankles' position only
        const auto &p = data.oMf[fid[f]].translation();
        t.pose[f] = Vec3(p[0], p[1], std::numeric_limits<double>::quiet_NaN());
      } else {
        t.pose[f] = pose_of(f);
      }
      J6.setZero();
      pinocchio::getFrameJacobian(model, data, fid[f], pinocchio::LOCAL_WORLD_ALIGNED, J6);
      t.J[f].row(0) = J6.row(0);
      t.J[f].row(1) = J6.row(1);
      t.J[f].row(2) = J6.row(5);
      const pinocchio::Motion acc = pinocchio::getFrameClassicalAcceleration(
          model, data, fid[f], pinocchio::LOCAL_WORLD_ALIGNED);
      t.drift[f] = Vec3(acc.linear()[0], acc.linear()[1], acc.angular()[2]);
    }
  }

 private:
  using Model = pinocchio::Model;
  using Data = pinocchio::Data;
  using Q10 = Eigen::Matrix<double, 10, 1>;

  // computeAllTerms' forward step (CATForwardStep) less ov, doYcrb and dJ: joint i's
  // placement, velocity, acceleration at a = 0 (a and a_gf, with gravity), Jacobian columns,
  // composite inertia in the world frame and the force f_i = I_i a_gf_i + v_i x (I_i v_i).
  struct TermsForward : pinocchio::fusion::JointUnaryVisitorBase<TermsForward> {
    typedef boost::fusion::vector<const Model &, Data &, const Q10 &, const Vec9 &> ArgsType;
    template <typename JointModel>
    static void algo(const pinocchio::JointModelBase<JointModel> &jmodel,
                     pinocchio::JointDataBase<typename JointModel::JointDataDerived> &jdata,
                     const Model &model, Data &data, const Q10 &q, const Vec9 &v) {
      typedef typename pinocchio::SizeDepType<JointModel::NV>::template ColsReturn<
          typename Data::Matrix6x>::Type ColsBlock;
      const pinocchio::JointIndex i = jmodel.id();
      const pinocchio::JointIndex parent = model.parents[i];
      jmodel.calc(jdata.derived(), q, v);
      data.liMi[i] = model.jointPlacements[i] * jdata.M();
      data.v[i] = jdata.v();
      if (parent > 0) {
        data.oMi[i] = data.oMi[parent] * data.liMi[i];
        data.v[i] += data.liMi[i].actInv(data.v[parent]);
      } else {
        data.oMi[i] = data.liMi[i];
      }
      data.oYcrb[i] = data.oMi[i].act(model.inertias[i]);
      ColsBlock J_cols = jmodel.jointCols(data.J);
      J_cols = data.oMi[i].act(jdata.S());
      data.a_gf[i] = data.a[i] = jdata.c() + (data.v[i] ^ jdata.v());
      if (parent > 0) data.a[i] += data.liMi[i].actInv(data.a[parent]);
      data.a_gf[i] += data.liMi[i].actInv(data.a_gf[parent]);
      data.h[i] = model.inertias[i] * data.v[i];
      data.f[i] = model.inertias[i] * data.a_gf[i] + data.v[i].cross(data.h[i]);
    }
  };

  // computeAllTerms' backward step (CATBackwardStep) less dAg, h and the centre of mass:
  // M's rows of joint i (S_i^T of the composite inertia times the subtree's Jacobian
  // columns), nle_i = S_i^T f_i, the composite inertia and the force passed to the parent.
  struct TermsBackward : pinocchio::fusion::JointUnaryVisitorBase<TermsBackward> {
    typedef boost::fusion::vector<const Model &, Data &> ArgsType;
    template <typename JointModel>
    static void algo(const pinocchio::JointModelBase<JointModel> &jmodel,
                     pinocchio::JointDataBase<typename JointModel::JointDataDerived> &jdata,
                     const Model &model, Data &data) {
      typedef typename pinocchio::SizeDepType<JointModel::NV>::template ColsReturn<
          typename Data::Matrix6x>::Type ColsBlock;
      const pinocchio::JointIndex i = jmodel.id();
      const pinocchio::JointIndex parent = model.parents[i];
      ColsBlock J_cols = jmodel.jointCols(data.J);
      ColsBlock Ag_cols = jmodel.jointCols(data.Ag);
      pinocchio::motionSet::inertiaAction(data.oYcrb[i], J_cols, Ag_cols);
      data.M.block(jmodel.idx_v(), jmodel.idx_v(), jmodel.nv(), data.nvSubtree[i]).noalias() =
          J_cols.transpose() * data.Ag.middleCols(jmodel.idx_v(), data.nvSubtree[i]);
      jmodel.jointVelocitySelector(data.nle) = jdata.S().transpose() * data.f[i];
      data.oYcrb[parent] += data.oYcrb[i];
      data.f[parent] += data.liMi[i].act(data.f[i]);
    }
  };
};

// constraints.constraint_set: the welded soles' (x, y, angle) rows, left first, the back
// angle, the swing sole's angle in single support. held: (angle, rate, acc) of the back and
// the swing foot; anchors: left (x, y, angle), right.
inline void constraint_rows(const WTerms &t, const Vec9 &v, int mode, const Vec3 anchors[2],
                            const Vec3 &held_back, const Vec3 &held_foot, WRows &r) {
  const int n_feet = mode == 0 ? 2 : 1;
  const int first = mode == 2 ? 1 : 0;  // right support welds the right foot only
  const int swing = mode == 0 ? -1 : (mode == 1 ? 1 : 0);
  const int n_weld = 3 * n_feet;
  r.m = n_weld + (swing < 0 ? 1 : 2);
  r.J.resize(r.m, 9);
  r.drift.resize(r.m);
  r.pos.resize(r.m);
  r.vref.setZero(r.m);
  r.aref.setZero(r.m);
  for (int k = 0; k < n_feet; ++k) {
    const int foot = first + k;
    const int f = F_LSOLE + foot;
    for (int i = 0; i < 3; ++i) {
      r.J.row(3 * k + i) = t.J[f].row(i);
      r.drift[3 * k + i] = t.drift[f][i];
      r.pos[3 * k + i] = t.pose[f][i] - anchors[foot][i];
    }
    r.pos[3 * k + 2] = wrap_angle(r.pos[3 * k + 2]);
  }
  auto held_row = [&](int k, int f, const Vec3 &target) {
    r.J.row(k) = t.J[f].row(2);
    r.drift[k] = t.drift[f][2];
    r.pos[k] = wrap_angle(t.pose[f][2] - target[0]);
    r.vref[k] = target[1];
    r.aref[k] = target[2];
  };
  held_row(n_weld, F_BACK, held_back);
  if (swing >= 0) held_row(n_weld + 1, F_LSOLE + swing, held_foot);
  r.vres = r.J * v - r.vref;
}

// the KKT system's matrices: at most 9 + 7 rows, on the stack
using KKTMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 16, 16>;
using KKTVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 16, 1>;
using RowVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 7, 1>;

// [M J^T; J 0] [a; -lambda] = [force; gamma] with K of size N = 9 + m (compile-time N:
// Eigen unrolls the unblocked LU's loops; the same pivots and operations as the run-time size,
// the same numbers); false when the solution is not finite (K singular)
template <int N, class Rows, class Lam>
inline bool kkt_lu(const Mat9 &M, const Vec9 &force, const Rows &J,
                   const Eigen::Ref<const VecX> &gamma, Vec9 &a, Lam &lam) {
  constexpr int Nmax = N == Eigen::Dynamic ? 16 : N;
  using Mat = Eigen::Matrix<double, N, N, 0, Nmax, Nmax>;
  using Vec = Eigen::Matrix<double, N, 1, 0, Nmax, 1>;
  const int m = static_cast<int>(J.rows());
  Mat K = Mat::Zero(9 + m, 9 + m);
  K.topLeftCorner(9, 9) = M;
  K.topRightCorner(9, m) = J.transpose();
  K.bottomLeftCorner(m, 9) = J;
  Vec rhs(9 + m);
  rhs.head(9) = force;
  rhs.tail(m) = gamma;
  const Vec sol = Eigen::PartialPivLU<Mat>(K).solve(rhs);
  if (!sol.allFinite()) return false;
  a = sol.head(9);
  lam = -sol.tail(m);
  return true;
}

// constraints.kkt_solve: (a, lambda) of M a = force + J^T lambda, J a = gamma: one LU with
// partial pivoting of [M J^T; J 0] (numpy.linalg.solve in the reference); the modes' m = 7
// (double support) and 5 (single support) rows at compile-time sizes
template <class Rows, class Lam>
inline void kkt_solve(const Mat9 &M, const Vec9 &force, const Rows &J,
                      const Eigen::Ref<const VecX> &gamma, Vec9 &a, Lam &lam) {
  const int m = static_cast<int>(J.rows());
  const bool ok = m == 7   ? kkt_lu<16>(M, force, J, gamma, a, lam)
                  : m == 5 ? kkt_lu<14>(M, force, J, gamma, a, lam)
                           : kkt_lu<Eigen::Dynamic>(M, force, J, gamma, a, lam);
  if (!ok) {
    // numpy.linalg.solve raises on a singular K (kkt_solve's ModelError); the wrapper
    // re-raises "model:" as exodyn.errors.ModelError
    const long rank = Eigen::FullPivLU<MatX>(MatX(J)).rank();
    throw std::runtime_error("model:the constraint rows are singular: rank " +
                             std::to_string(rank) + " of " + std::to_string(m) + " rows");
  }
}

}  // namespace exodyn
