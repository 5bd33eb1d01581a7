// Pinocchio's side of issue 11's side-by-side benchmark (bench/peers/pinocchio_bench.sh builds
// and runs it). Reads an arm in the flat text form pinocchio_bench.sh writes from
// `visforce model export` and states, builds the same arm in Pinocchio (each joint RX/RY/RZ
// when its axis is a unit basis vector, else revolute-unaligned; armature; the tip as an
// operational frame), then:
//   check  — prints, per state, tau (RNEA), M (CRBA, upper triangle mirrored), the tip
//            Jacobian (LOCAL_WORLD_ALIGNED, linear rows first) and ABA of the given torques;
//   time   — prints the median ns per call of fk, jacobian, jdot_qd, rnea, crba, aba, timed as
//            visforce bench times its own: a 50 ms warm-up, then 51 batches of about 4 ms,
//            cycling through the states.
// Usage: pinocchio_bench check|time ARM.txt STATES.txt [TAU.txt]

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

namespace pin = pinocchio;
using Clock = std::chrono::steady_clock;

static pin::SE3 read_placement(std::istream &in) {
  Eigen::Matrix3d r;
  Eigen::Vector3d t;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) in >> r(i, j);
  for (int i = 0; i < 3; ++i) in >> t(i);
  return pin::SE3(r, t);
}

// The arm: n, gravity, then per joint placement (R row-major, t), axis, armature, mass, com,
// inertia (row-major); then the tip's placement in the last link.
static pin::Model read_arm(const char *path, pin::FrameIndex &tip) {
  std::ifstream in(path);
  int n = 0;
  in >> n;
  pin::Model model;
  Eigen::Vector3d g;
  in >> g(0) >> g(1) >> g(2);
  model.gravity.linear(g);
  std::vector<double> armature;
  pin::JointIndex parent = 0;
  for (int k = 0; k < n; ++k) {
    pin::SE3 placement = read_placement(in);
    Eigen::Vector3d axis, com;
    double arm, mass;
    Eigen::Matrix3d inertia;
    in >> axis(0) >> axis(1) >> axis(2) >> arm >> mass >> com(0) >> com(1) >> com(2);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) in >> inertia(i, j);
    const std::string name = "joint" + std::to_string(k + 1);
    pin::JointIndex id;
    if (axis.isApprox(Eigen::Vector3d::UnitX(), 1e-12))
      id = model.addJoint(parent, pin::JointModelRX(), placement, name);
    else if (axis.isApprox(Eigen::Vector3d::UnitY(), 1e-12))
      id = model.addJoint(parent, pin::JointModelRY(), placement, name);
    else if (axis.isApprox(Eigen::Vector3d::UnitZ(), 1e-12))
      id = model.addJoint(parent, pin::JointModelRZ(), placement, name);
    else
      id = model.addJoint(parent, pin::JointModelRevoluteUnaligned(axis.normalized()), placement,
                          name);
    model.appendBodyToJoint(id, pin::Inertia(mass, com, inertia), pin::SE3::Identity());
    armature.push_back(arm);
    parent = id;
  }
  pin::SE3 tip_placement = read_placement(in);
  tip = model.addFrame(pin::Frame("tip", parent, tip_placement, pin::OP_FRAME));
  for (int k = 0; k < n; ++k) model.armature[k] = armature[k];
  if (!in) {
    std::fprintf(stderr, "%s: not a complete arm\n", path);
    std::exit(2);
  }
  return model;
}

static std::vector<Eigen::VectorXd> read_vectors(const char *path, int n) {
  std::ifstream in(path);
  std::vector<Eigen::VectorXd> out;
  while (true) {
    Eigen::VectorXd v(n);
    for (int i = 0; i < n; ++i) in >> v(i);
    if (!in) break;
    out.push_back(v);
  }
  return out;
}

template <class F> static double time_per_call(F &&f) {
  const auto warmup = std::chrono::milliseconds(50);
  const auto start = Clock::now();
  long calls = 0;
  while (Clock::now() - start < warmup || calls == 0) {
    f();
    ++calls;
  }
  const double per_call =
      std::chrono::duration<double>(Clock::now() - start).count() / static_cast<double>(calls);
  const long batch = std::max(1L, static_cast<long>(0.004 / std::max(per_call, 1e-12)));
  std::vector<double> samples;
  for (int s = 0; s < 51; ++s) {
    const auto t0 = Clock::now();
    for (long b = 0; b < batch; ++b) f();
    samples.push_back(std::chrono::duration<double, std::nano>(Clock::now() - t0).count() /
                      static_cast<double>(batch));
  }
  std::sort(samples.begin(), samples.end());
  return samples[samples.size() / 2];
}

// Keeps a value the optimiser would otherwise drop.
template <class T> static void keep(const T &value) { asm volatile("" : : "g"(&value) : "memory"); }

int main(int argc, char **argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s check|time ARM.txt STATES.txt [TAU.txt]\n", argv[0]);
    return 2;
  }
  const std::string mode = argv[1];
  pin::FrameIndex tip;
  const pin::Model model = read_arm(argv[2], tip);
  pin::Data data(model);
  const int n = model.nv;
  // States: q, qd, qdd per line (3n numbers).
  std::vector<Eigen::VectorXd> rows = read_vectors(argv[3], 3 * n);
  if (rows.empty()) {
    std::fprintf(stderr, "%s: no states\n", argv[3]);
    return 2;
  }
  std::vector<Eigen::VectorXd> q, qd, qdd;
  for (const auto &r : rows) {
    q.push_back(r.segment(0, n));
    qd.push_back(r.segment(n, n));
    qdd.push_back(r.segment(2 * n, n));
  }
  std::printf("# %d joints, pinocchio %s\n", n, PINOCCHIO_VERSION);
  if (mode == "check") {
    std::vector<Eigen::VectorXd> taus =
        argc > 4 ? read_vectors(argv[4], n) : std::vector<Eigen::VectorXd>{};
    pin::Data::Matrix6x j(6, n);
    for (size_t k = 0; k < q.size(); ++k) {
      const Eigen::VectorXd tau = pin::rnea(model, data, q[k], qd[k], qdd[k]);
      pin::crba(model, data, q[k], pin::Convention::LOCAL);
      Eigen::MatrixXd m = data.M;
      m.triangularView<Eigen::StrictlyLower>() = m.transpose().triangularView<Eigen::StrictlyLower>();
      j.setZero();
      pin::computeFrameJacobian(model, data, q[k], tip, pin::LOCAL_WORLD_ALIGNED, j);
      Eigen::VectorXd accel = Eigen::VectorXd::Zero(n);
      if (k < taus.size()) accel = pin::aba(model, data, q[k], qd[k], taus[k], pin::Convention::LOCAL);
      std::printf("tau");
      for (int i = 0; i < n; ++i) std::printf(" %.17g", tau(i));
      std::printf("\nM");
      for (int i = 0; i < n; ++i)
        for (int c = 0; c < n; ++c) std::printf(" %.17g", m(i, c));
      std::printf("\nJ");
      for (int i = 0; i < 6; ++i)
        for (int c = 0; c < n; ++c) std::printf(" %.17g", j(i, c));
      std::printf("\naba");
      for (int i = 0; i < n; ++i) std::printf(" %.17g", accel(i));
      std::printf("\n");
    }
    return 0;
  }
  if (mode != "time") {
    std::fprintf(stderr, "unknown mode %s\n", mode.c_str());
    return 2;
  }
  size_t k = 0;
  auto next = [&]() -> size_t { k = (k + 1) % q.size(); return k; };
  pin::Data::Matrix6x j(6, n);
  j.setZero();
  const double fk = time_per_call([&] {
    const size_t s = next();
    pin::forwardKinematics(model, data, q[s]);
    pin::updateFramePlacement(model, data, tip);
    keep(data.oMf[tip]);
  });
  const double jacobian = time_per_call([&] {
    const size_t s = next();
    pin::computeJointJacobians(model, data, q[s]);
    pin::updateFramePlacement(model, data, tip);
    pin::getFrameJacobian(model, data, tip, pin::LOCAL_WORLD_ALIGNED, j);
    keep(j);
  });
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(n);
  const double jdot_qd = time_per_call([&] {
    const size_t s = next();
    pin::forwardKinematics(model, data, q[s], qd[s], zero);
    keep(pin::getFrameClassicalAcceleration(model, data, tip, pin::LOCAL_WORLD_ALIGNED));
  });
  const double rnea = time_per_call([&] {
    const size_t s = next();
    keep(pin::rnea(model, data, q[s], qd[s], qdd[s]));
  });
  const double crba = time_per_call([&] {
    const size_t s = next();
    keep(pin::crba(model, data, q[s], pin::Convention::LOCAL));
  });
  const double aba = time_per_call([&] {
    const size_t s = next();
    keep(pin::aba(model, data, q[s], qd[s], qdd[s], pin::Convention::LOCAL));
  });
  std::printf("{\"fk_ns\": %.1f, \"jacobian_ns\": %.1f, \"jdot_qd_ns\": %.1f, \"rnea_ns\": %.1f, "
              "\"crba_ns\": %.1f, \"aba_ns\": %.1f}\n",
              fk, jacobian, jdot_qd, rnea, crba, aba);
  return 0;
}
