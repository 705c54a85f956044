// exodyn native backend: the timing API of benchmarks/ (Simulator.time_pieces, Simulator.time_controller, time_rigid_body).

#pragma once

#include "loop.hpp"

#include <chrono>
#include <string>

namespace exodyn {

// Seconds per call of each piece of one plant derivative, measured here with
// std::chrono::steady_clock over n calls that cycle through the K given (t, state, u)
// (benchmarks/__main__.py calls it several times and keeps the minimum). The pieces run on
// the current plant leg; q and dq come from the state as in Plant._evaluate.
inline nb::dict Simulator::time_pieces(const VecX &times, const MatXR &states, const MatXR &inputs, long n) {
  const Eigen::Index K = times.size();
  if (K < 1 || states.rows() != K || states.cols() != run_.plant.n_state() || inputs.rows() != K ||
      inputs.cols() != 2 || n < 1)
    throw std::invalid_argument("exodyn._native.Simulator.time_pieces: need times (K,), states "
                                "(K, 10), u (K, 2) with K >= 1 and n >= 1");
  Leg &leg = *run_.plant.leg;
  std::vector<Vec3> qs, dqs, xes;
  std::vector<Mat3> Js;
  std::vector<State> xs;
  std::vector<Vec2> us;
  call_guarded([&] {
    for (Eigen::Index k = 0; k < K; ++k) {
      double xz, dxz, ddxz;
      run_.plant.posture.evaluate(times[k], &xz, &dxz, &ddxz);
      const State x = states.row(k).transpose();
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
        State d;
        run_.plant.evaluate(times[static_cast<Eigen::Index>(k)], xs[k], us[k], d, nullptr);
        sink += d[4];
      });
      run_.plant.reference_order = true;
      timeit("derivative_reference", [&](size_t k) {
        State d;
        run_.plant.evaluate(times[static_cast<Eigen::Index>(k)], xs[k], us[k], d, nullptr);
        sink += d[4];
      });
      run_.plant.reference_order = false;
      if (ctrl_.middle.regressor) {
        Regressor &reg = *ctrl_.middle.regressor;
        auto time_regressor = [&](const char *name, bool reference) {
          timeit(name, [&](size_t k) {
            Mat3 J, dJ;
            ctrl_.leg->kin(qs[k], dqs[k], J, dJ);
            Vec2 f0;
            Eigen::Matrix<double, 2, 4> Y;
            Eigen::Matrix<double, 2, 3> Y_B;
            const Vec3 dx_e = J * dqs[k];
            const Vec2 ddx_r(0.1, -0.1);
            if (reference)
              reg.evaluate_reference(qs[k], dqs[k], dx_e.head<2>(), ddx_r, J, dJ, f0, Y, Y_B);
            else
              reg.evaluate(qs[k], dqs[k], dx_e.head<2>(), ddx_r, J, dJ, f0, Y, Y_B);
            sink += f0[0];
          });
        };
        time_regressor("regressor", false);
        time_regressor("regressor_reference", true);
      }
    } catch (const StepFailure &e) {
      run_.plant.reference_order = false;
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
inline double Simulator::time_controller(const MatXR &meas, long passes) {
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

// Seconds per call of Pinocchio's rigid-body algorithms on any URDF model (built as
// pinocchio.buildModelFromUrdf does: no free-flyer, the URDF's gravity), measured here with
// std::chrono over n calls at (q, v, tau); `frame` names the frame of computeFrameJacobian
// (LOCAL_WORLD_ALIGNED). For the benchmarks' scaling with the degrees of freedom.
inline nb::dict time_rigid_body(const std::string &urdf_path, const Vector &q, const Vector &v,
                         const Vector &tau, const std::string &frame, long n) {
  const pinocchio::Model model = build_urdf_model(urdf_path);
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

}  // namespace exodyn
