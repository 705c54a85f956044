// exodyn native backend: the constrained Cartesian regressor of C2/C3 (arc/regressor.py).

#pragma once

#include "leg.hpp"

#include <array>

namespace exodyn {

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
    const Mat6 Y0 = pinocchio::Inertia::FromDynamicParameters(pi0).matrix();
    for (size_t k = 0; k < 4; ++k) {
      Eigen::Matrix<double, 10, 1> pi = pi0;
      pi[kBeta[k]] += 1.0;
      dY[k] = pinocchio::Inertia::FromDynamicParameters(pi).matrix() - Y0;
    }
  }

  // ConstrainedRegressor._expr with dx_ez = ddx_ez = 0
  Vec2 expr(const Model &model, Data &data, const Vec3 &q, const Vec3 &dq, const Mat3 &Ji,
            const Mat3 &dJ, const Vec2 &dx_r, const Vec2 &ddx_r) {
    Mat3 M, C;
    Vec3 G;
    joint_dynamics(model, data, args_, q, dq, M, C, G);
    return expr_from(M, C, G, Ji, dJ, dx_r, ddx_r);
  }

  // ConstrainedRegressor.evaluate with the caller's J, dJ: one pass (docs/design.md §5).
  // M, C and G are linear in the back body's 6x6 spatial inertia Y (body frame), and the back
  // body ends the chain, so its part of M a + C w + G is, in its own frame (Pinocchio's
  // factorisation of C, computeCoriolisMatrix):
  //   tau_Y = J_b^T (Y (J_b a + dJ_b w - g_b) + B(Y, v_b) J_b w),
  //   B(Y, v) = Y.variation(v / 2) + forceCross((Y v) / 2),
  // with J_b, dJ_b = v x J_b, v_b and gravity g_b from the nominal pass. Column k of Y is that
  // expression with Y = Y(pi0 + e_k) - Y(pi0) (exact: Y is linear in pi), mapped by J^-T like
  // _expr, with a = J^-1 ([ddx_r, 0] - dJ w), w = J^-1 [dx_r, 0]. f0 and the nominal
  // expression come from the same single pass (crba and computeCoriolisMatrix; G from the
  // composite inertias of the latter).
  void evaluate(const Vec3 &q, const Vec3 &dq, const Vec2 &dx_r, const Vec2 &ddx_r, const Mat3 &J,
                const Mat3 &dJ, Vec2 &f0, Eigen::Matrix<double, 2, 4> &Y,
                Eigen::Matrix<double, 2, 3> &Y_B) {
    const Model &model = leg->model;
    Data &data = data0;
    const Mat3 Ji = inv3(J);
    args_.set(q, dq);
    crba_local(model, data, args_.q);
    const Mat3 M = symmetric_upper(data.M);
    const Mat3 C = pinocchio::computeCoriolisMatrix(model, data, args_.q, args_.v);
    // G from the same pass: at rest every body accelerates at -g (world frame), so
    // G_i = S_i^T (Ycrb_i (-g)) with the composite inertias computeCoriolisMatrix leaves in
    // data.oYcrb (world frame) and the world joint axes data.J
    Vec3 G;
    const pinocchio::Motion minus_g = -model.gravity;
    for (pinocchio::JointIndex i = 1; i < static_cast<pinocchio::JointIndex>(model.njoints); ++i) {
      const int iv = model.joints[i].idx_v();
      G[iv] = data.J.col(iv).dot((data.oYcrb[i] * minus_g).toVector());
    }
    // the back body's frame quantities
    const pinocchio::SE3 &oM = data.oMi[leg->hip];
    const Mat6 Xinv = oM.inverse().toActionMatrix();
    const Eigen::Matrix<double, 6, 3> Jb = Xinv * data.J;
    const Eigen::Matrix<double, 6, 3> dJb = Xinv * data.dJ;
    const pinocchio::Motion vb = data.v[leg->hip];
    const Vec6 gb = oM.actInv(model.gravity).toVector();
    const Vec2 base = expr_from(M, C, G, Ji, dJ, dx_r, ddx_r);
    const Vec3 w = Ji * Vec3(dx_r[0], dx_r[1], 0.0);
    const Vec3 a = Ji * (Vec3(ddx_r[0], ddx_r[1], 0.0) - dJ * w);
    const pinocchio::Motion u(Vec6(Jb * w));
    const Vec6 acc = Jb * a + dJb * w - gb;
    const Vec6 vxu = vb.cross(u).toVector();
    const Mat3 JiT = Ji.transpose();
    for (size_t k = 0; k < 4; ++k) {
      // B(dY, v) u = (v x* (dY u) - dY (v x u) + u x* (dY v)) / 2, since Y.variation(v) =
      // v x* Y - Y v x and forceCross(f) u = u x* f
      const pinocchio::Force f1(Vec6(dY[k] * u.toVector()));
      const pinocchio::Force f3(Vec6(dY[k] * vb.toVector()));
      const Vec6 Bu = 0.5 * (vb.cross(f1).toVector() - dY[k] * vxu + u.cross(f3).toVector());
      const Vec3 tau = Jb.transpose() * (dY[k] * acc + Bu);
      Y.col(static_cast<Eigen::Index>(k)) = (JiT * tau).head<2>();
    }
    const Vec2 Yb = Y * beta_nominal;
    f0 = base - Yb;
    damping_columns(J, dq, Ji, Y_B);
  }

  // The former path, kept for the equivalence test and benchmarks/: the constrained expression
  // on five models (nominal and each parameter raised by one unit), differenced.
  void evaluate_reference(const Vec3 &q, const Vec3 &dq, const Vec2 &dx_r, const Vec2 &ddx_r,
                          const Mat3 &J, const Mat3 &dJ, Vec2 &f0, Eigen::Matrix<double, 2, 4> &Y,
                          Eigen::Matrix<double, 2, 3> &Y_B) {
    const Mat3 Ji = inv3(J);
    const Vec2 base = expr(leg->model, data0, q, dq, Ji, dJ, dx_r, ddx_r);
    for (size_t k = 0; k < 4; ++k)
      Y.col(static_cast<Eigen::Index>(k)) =
          expr(models[k], datas[k], q, dq, Ji, dJ, dx_r, ddx_r) - base;
    const Vec2 Yb = Y * beta_nominal;
    f0 = base - Yb;
    damping_columns(J, dq, Ji, Y_B);
  }

 private:
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  std::array<Mat6, 4> dY;  // Y(pi0 + e_k) - Y(pi0), body frame

  // ConstrainedRegressor._expr from M, C, G
  static Vec2 expr_from(const Mat3 &M, const Mat3 &C, const Vec3 &G, const Mat3 &Ji,
                        const Mat3 &dJ, const Vec2 &dx_r, const Vec2 &ddx_r) {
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

  // Y_B of Eq. (18)
  static void damping_columns(const Mat3 &J, const Vec3 &dq, const Mat3 &Ji,
                              Eigen::Matrix<double, 2, 3> &Y_B) {
    const Vec3 dx_e = J * dq;
    const Mat3 JiT = Ji.transpose();
    for (int k = 0; k < 3; ++k) {
      const double s = Ji.row(k).dot(dx_e);
      for (int i = 0; i < 2; ++i) Y_B(i, k) = JiT(i, k) * s;
    }
  }
};

}  // namespace exodyn
