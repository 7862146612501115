// The compiled leg IK: harpy_control/robot/leg_ik.py's LegIK.solve in C++ on Pinocchio.
//
// The same iteration, operation by operation and in the same order: the foot frame's
// LOCAL_WORLD_ALIGNED Jacobian by Pinocchio's computeFrameJacobian (the instance of the
// libpinocchio that `import pinocchio` loads, on the same vector and matrix types as its
// Python binding), the damped least-squares step by the adjugate of
// harpy_control/numerics/linalg3.py's damped_least_squares3, the same limits, halving and stopping
// rules, and Python's min/max (which keep their first argument unless the second is
// strictly smaller/larger). tests/twins/test_ik_kernel.py holds both equal. Build with
// floating-point contraction off (no fused multiply-add): the Python reference rounds every
// product.

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/joint/joint-free-flyer.hpp>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace nb = nanobind;
namespace pin = pinocchio;

namespace {

using Vec3 = std::array<double, 3>;
using Mat3 = std::array<Vec3, 3>;  // rows
using In = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
template <class T>
using Array = nb::ndarray<T, nb::numpy, nb::c_contig, nb::device::cpu>;

// Python's min(a, b) and max(a, b): the first argument unless the second is strictly
// smaller (larger); NaN passes as Python passes it
inline double py_min(double a, double b) { return b < a ? b : a; }
inline double py_max(double a, double b) { return b > a ? b : a; }

Array<double> to_numpy(const double* values, std::vector<size_t> shape) {
  size_t n = 1;
  for (size_t s : shape) n *= s;
  double* data = new double[n];
  std::copy(values, values + n, data);
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return Array<double>(data, shape.size(), shape.data(), owner);
}

// harpy_control/numerics/linalg3.py damped_least_squares3: J^T (J J^T + d^2 I)^-1 e by the
// adjugate; false (and the determinant) where J J^T + d^2 I is singular
bool damped_least_squares3(const Mat3& j, const Vec3& e, double damping2, Vec3& out,
                           double& det) {
  const double j00 = j[0][0], j01 = j[0][1], j02 = j[0][2];
  const double j10 = j[1][0], j11 = j[1][1], j12 = j[1][2];
  const double j20 = j[2][0], j21 = j[2][1], j22 = j[2][2];
  const double a00 = j00 * j00 + j01 * j01 + j02 * j02 + damping2;
  const double a01 = j00 * j10 + j01 * j11 + j02 * j12;
  const double a02 = j00 * j20 + j01 * j21 + j02 * j22;
  const double a11 = j10 * j10 + j11 * j11 + j12 * j12 + damping2;
  const double a12 = j10 * j20 + j11 * j21 + j12 * j22;
  const double a22 = j20 * j20 + j21 * j21 + j22 * j22 + damping2;
  const double c00 = a11 * a22 - a12 * a12;
  const double c01 = a12 * a02 - a01 * a22;
  const double c02 = a01 * a12 - a11 * a02;
  det = a00 * c00 + a01 * c01 + a02 * c02;
  if (det == 0.0 || !std::isfinite(det)) return false;
  const double c11 = a00 * a22 - a02 * a02;
  const double c12 = a01 * a02 - a00 * a12;
  const double c22 = a00 * a11 - a01 * a01;
  const double e0 = e[0], e1 = e[1], e2 = e[2];
  const double y0 = (c00 * e0 + c01 * e1 + c02 * e2) / det;
  const double y1 = (c01 * e0 + c11 * e1 + c12 * e2) / det;
  const double y2 = (c02 * e0 + c12 * e1 + c22 * e2) / det;
  out = {j00 * y0 + j10 * y1 + j20 * y2, j01 * y0 + j11 * y1 + j21 * y2,
         j02 * y0 + j12 * y1 + j22 * y2};
  return true;
}

class LegIK {
 public:
  // legs: per leg its first joint's index in q and in v; bounds: per leg (lower, upper) of
  // its three joints, as (n_legs, 3, 2)
  LegIK(const std::string& urdf_text, std::vector<std::string> foot_frames,
        std::vector<int> q_start, std::vector<int> v_start, In bounds) {
    // as RobotModel: pin.buildModelFromXML(urdf_text, pin.JointModelFreeFlyer())
    pin::urdf::buildModelFromXML(urdf_text, pin::JointModelFreeFlyer(), model_);
    data_ = pin::Data(model_);
    const size_t n = foot_frames.size();
    if (q_start.size() != n || v_start.size() != n || bounds.ndim() != 3 ||
        bounds.shape(0) != n || bounds.shape(1) != 3 || bounds.shape(2) != 2)
      throw std::invalid_argument("one foot frame, q start, v start and (3, 2) bounds per leg");
    for (size_t k = 0; k < n; ++k) {
      if (!model_.existFrame(foot_frames[k]))
        throw std::invalid_argument("no frame '" + foot_frames[k] + "' in the URDF's model");
      frame_.push_back(model_.getFrameId(foot_frames[k]));
      if (q_start[k] < 0 || q_start[k] + 3 > model_.nq || v_start[k] < 0 ||
          v_start[k] + 3 > model_.nv)
        throw std::invalid_argument("a leg's joints lie outside q or v");
      Mat3 b{};
      for (size_t i = 0; i < 3; ++i) {
        const double* lo_hi = bounds.data() + (k * 3 + i) * 2;
        b[i] = {lo_hi[0], lo_hi[1], 0.0};
      }
      bounds_.push_back(b);
    }
    q_start_ = std::move(q_start);
    v_start_ = std::move(v_start);
    q_ = pin::neutral(model_);
    jac_ = pin::Data::Matrix6x::Zero(6, model_.nv);
  }

  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }

  // the foot's position (torso frame) and its 3x3 Jacobian in the leg's joints at `joints`
  void evaluate(size_t leg, const Vec3& joints, Vec3& p, Mat3& jac) {
    for (int i = 0; i < 3; ++i) q_[q_start_[leg] + i] = joints[i];
    jac_.setZero();
    pin::computeFrameJacobian(model_, data_, q_, frame_[leg], pin::LOCAL_WORLD_ALIGNED, jac_);
    const auto& t = data_.oMf[frame_[leg]].translation();
    p = {t[0], t[1], t[2]};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) jac[r][c] = jac_(r, v_start_[leg] + c);
  }

  nb::tuple foot(size_t leg, In joints) {
    check_leg(leg);
    if (joints.size() != 3) throw std::invalid_argument("joints: three entries");
    Vec3 p;
    Mat3 jac;
    evaluate(leg, {joints.data()[0], joints.data()[1], joints.data()[2]}, p, jac);
    return nb::make_tuple(to_numpy(p.data(), {3}), to_numpy(jac[0].data(), {3, 3}));
  }

  // LegIK.solve: (joints, best error, iterations, jacobian, status, determinant); status 0,
  // or 1 where a damped system was singular (Python raises numpy's LinAlgError there)
  nb::tuple solve(size_t leg, In target, In initial, double tolerance, double damping,
                  int max_iterations, double max_step) {
    check_leg(leg);
    if (target.size() != 3 || initial.size() != 3)
      throw std::invalid_argument("target and initial: three entries each");
    const Mat3& bounds = bounds_[leg];
    Vec3 joints;
    for (int i = 0; i < 3; ++i)
      joints[i] = py_min(py_max(initial.data()[i], bounds[i][0]), bounds[i][1]);
    const double tx = target.data()[0], ty = target.data()[1], tz = target.data()[2];
    const double damping2 = damping * damping;
    double best_norm = std::numeric_limits<double>::infinity();
    Vec3 best_joints = joints;
    Mat3 best_jac{};
    double max_step_scale = 1.0, det = 0.0;
    int it = 0, status = 0;
    Vec3 p;
    Mat3 jac;
    for (it = 1; it <= max_iterations; ++it) {
      evaluate(leg, joints, p, jac);
      const double ex = tx - p[0], ey = ty - p[1], ez = tz - p[2];
      const double norm = std::sqrt(ex * ex + ey * ey + ez * ez);
      if (norm < best_norm) {
        best_norm = norm;
        best_joints = joints;
        best_jac = jac;
      } else if (norm > best_norm + 1e-12) {
        joints = best_joints;  // the step made it worse: back off, shorter steps
        max_step_scale *= 0.5;
        if (max_step_scale < 1e-6) break;
        continue;
      }
      if (norm < tolerance) break;
      const double scale = py_min(1.0, max_step * max_step_scale / norm);
      const Vec3 err = {ex * scale, ey * scale, ez * scale};
      Vec3 step;
      if (!damped_least_squares3(jac, err, damping2, step, det)) {
        status = 1;
        break;
      }
      std::array<bool, 3> blocked;
      bool any = false;
      for (int i = 0; i < 3; ++i) {
        const double x = joints[i], s = step[i];
        blocked[i] = (x <= bounds[i][0] && s < 0.0) || (x >= bounds[i][1] && s > 0.0);
        any = any || blocked[i];
      }
      if (any) {  // joints held at a limit: solve with the free joints only
        Mat3 free = jac;
        for (auto& row : free)
          for (int i = 0; i < 3; ++i)
            if (blocked[i]) row[i] = 0.0;
        if (!damped_least_squares3(free, err, damping2, step, det)) {
          status = 1;
          break;
        }
      }
      Vec3 next;
      for (int i = 0; i < 3; ++i)
        next[i] = py_min(py_max(joints[i] + step[i], bounds[i][0]), bounds[i][1]);
      // Python's max over the three changes, in order
      double change = std::fabs(next[0] - joints[0]);
      for (int i = 1; i < 3; ++i) change = py_max(change, std::fabs(next[i] - joints[i]));
      if (change < 1e-14) break;  // stuck on a limit, or at the closest reachable point
      joints = next;
    }
    if (it > max_iterations) it = max_iterations;  // Python's loop variable after the loop
    return nb::make_tuple(to_numpy(best_joints.data(), {3}), best_norm, it,
                          to_numpy(best_jac[0].data(), {3, 3}), status, det);
  }

 private:
  void check_leg(size_t leg) const {
    if (leg >= frame_.size()) throw std::out_of_range("no such leg");
  }

  pin::Model model_;
  pin::Data data_;
  std::vector<pin::FrameIndex> frame_;
  std::vector<int> q_start_, v_start_;
  std::vector<Mat3> bounds_;  // per leg, per joint: (lower, upper, unused)
  Eigen::VectorXd q_;
  pin::Data::Matrix6x jac_;
};

}  // namespace

NB_MODULE(_harpy_ik, m) {
  m.attr("pinocchio_version") = PINOCCHIO_VERSION;
  nb::class_<LegIK>(m, "LegIK")
      .def(nb::init<const std::string&, std::vector<std::string>, std::vector<int>,
                    std::vector<int>, In>())
      .def("foot", &LegIK::foot)
      .def("solve", &LegIK::solve)
      .def_prop_ro("nq", &LegIK::nq)
      .def_prop_ro("nv", &LegIK::nv);
}
