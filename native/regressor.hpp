// exodyn native backend: the constrained Cartesian regressor of C2/C3 (arc/regressor.py).

#pragma once

#include "leg.hpp"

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

}  // namespace exodyn
