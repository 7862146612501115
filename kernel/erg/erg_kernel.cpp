// The compiled Explicit Reference Governor: harpy_control/erg/governor.py's
// ExplicitReferenceGovernor.update in C++ (Eigen only).
//
// The same law (eq:erg_update, eq:erg_update_v, eq:erg_update_alpha), branch by branch and
// in the same order: the carry along the desired reference's rate, the velocity with its
// switching gains, the deceleration limit, the step cut at the boundary and the slide
// along it, the brake; Python's min/max semantics (the first argument unless the second is
// strictly smaller/larger), and the pseudo-inverse of the blocking rows' Gram matrix by its
// eigen-decomposition with numpy's cut-off (pinv(..., rcond=1e-12, hermitian=True)).
// Products are summed in index order, where numpy's BLAS may not be: the two agree to
// rounding, not bit for bit (tests/twins/test_erg_kernel.py).
//
// FootRows: the walking controller's constraint rows for the governor, its
// _foot_force_model (the VLIP's leg-force Jacobian in x_w, vlip.py; each leg's joint-PD
// stiffness; the double-support load transfer, grf_constraints.py
// double_support_split_matrix) and GRFConstraints.from_affine_feet, in the same way.

#include <Eigen/Dense>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

namespace nb = nanobind;

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using In = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using Array = nb::ndarray<double, nb::numpy, nb::c_contig, nb::device::cpu>;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

inline double py_min(double a, double b) { return b < a ? b : a; }
inline double py_max(double a, double b) { return b > a ? b : a; }

// min(values, default=inf) as Python takes it, in order
double list_min(const std::vector<double>& values) {
  if (values.empty()) return std::numeric_limits<double>::infinity();
  double m = values[0];
  for (size_t k = 1; k < values.size(); ++k) m = py_min(m, values[k]);
  return m;
}

Array to_numpy(const VectorXd& v) {
  double* data = new double[v.size()];
  std::copy(v.data(), v.data() + v.size(), data);
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  size_t shape[1] = {static_cast<size_t>(v.size())};
  return Array(data, 1, shape, owner);
}

std::vector<double> clamped(const std::vector<double>& h) {
  std::vector<double> out(h.size());
  for (size_t k = 0; k < h.size(); ++k) out[k] = h[k] > 0.0 ? h[k] : 0.0;
  return out;
}

// The eigen-decomposition of a small symmetric matrix by cyclic Jacobi rotations (to
// rounding: sweeps until the off-diagonal part is negligible): eigenvalues in `lam`, unit
// eigenvectors in the columns of `V`. A few lines instead of Eigen's solvers, which would
// double this module's compile time for matrices of at most ten rows.
void symmetric_eigen(MatrixXd A, VectorXd& lam, MatrixXd& V) {
  const Eigen::Index n = A.rows();
  V = MatrixXd::Identity(n, n);
  for (int sweep = 0; sweep < 100; ++sweep) {
    double off = 0.0, all = 0.0;
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index j = 0; j < n; ++j) {
        all += A(i, j) * A(i, j);
        if (i != j) off += A(i, j) * A(i, j);
      }
    if (!(off > 1e-34 * all)) break;  // also all == 0, and NaN
    for (Eigen::Index p = 0; p < n; ++p)
      for (Eigen::Index q = p + 1; q < n; ++q) {
        if (A(p, q) == 0.0) continue;
        const double theta = (A(q, q) - A(p, p)) / (2.0 * A(p, q));
        const double t = (theta >= 0.0 ? 1.0 : -1.0) /
                         (std::abs(theta) + std::sqrt(theta * theta + 1.0));
        const double c = 1.0 / std::sqrt(t * t + 1.0), s = t * c;
        for (Eigen::Index k = 0; k < n; ++k) {  // A <- A G (columns p, q)
          const double akp = A(k, p), akq = A(k, q);
          A(k, p) = c * akp - s * akq;
          A(k, q) = s * akp + c * akq;
        }
        for (Eigen::Index k = 0; k < n; ++k) {  // A <- G^T A (rows p, q)
          const double apk = A(p, k), aqk = A(q, k);
          A(p, k) = c * apk - s * aqk;
          A(q, k) = s * apk + c * aqk;
        }
        for (Eigen::Index k = 0; k < n; ++k) {  // V <- V G
          const double vkp = V(k, p), vkq = V(k, q);
          V(k, p) = c * vkp - s * vkq;
          V(k, q) = s * vkp + c * vkq;
        }
      }
  }
  lam = A.diagonal();
}

// The pseudo-inverse of a symmetric matrix as numpy's pinv(a, rcond, hermitian=True) forms
// it: the eigenvalues above rcond times the largest magnitude inverted, the rest dropped
MatrixXd symmetric_pinv(const MatrixXd& a, double rcond) {
  VectorXd lam;
  MatrixXd V;
  symmetric_eigen(a, lam, V);
  const double cutoff = rcond * lam.cwiseAbs().maxCoeff();
  MatrixXd out = MatrixXd::Zero(a.rows(), a.cols());
  for (Eigen::Index i = 0; i < lam.size(); ++i)
    if (std::abs(lam[i]) > cutoff) out += V.col(i) * V.col(i).transpose() / lam[i];
  return out;
}

class Governor {
 public:
  // P: the metric (dim x dim), or empty for the identity
  Governor(int dim, double dt, double alpha_r, double alpha_t, double alpha_n, double tol,
           In P)
      : dim_(dim), dt_(dt), alpha_r_(alpha_r), alpha_t_(alpha_t), alpha_n_(alpha_n),
        tol_(tol), law_rate_(VectorXd::Zero(dim)) {
    if (dim < 1) throw std::invalid_argument("dim must be at least 1");
    if (P.size() != 0) {
      if (P.ndim() != 2 || P.shape(0) != size_t(dim) || P.shape(1) != size_t(dim))
        throw std::invalid_argument("P must be (dim, dim)");
      P_ = Eigen::Map<const RowMatrix>(P.data(), dim, dim);
      P_inv_ = P_.inverse();
      identity_ = false;
    }
  }

  Array law_rate() const { return to_numpy(law_rate_); }
  void set_law_rate(In rate) {
    if (rate.size() != size_t(dim_)) throw std::invalid_argument("law_rate: dim entries");
    law_rate_ = Eigen::Map<const VectorXd>(rate.data(), dim_);
  }

  // update(x_w, x_r, J, d, x_r_rate or empty, braking, deceleration) ->
  // (x_w, h_r, h_w, V, (alpha_r, alpha_t, alpha_n), clipped, carried)
  nb::tuple update(In x_w_in, In x_r_in, In J_in, In d_in, In rate_in, bool braking,
                   double deceleration) {
    const int m = static_cast<int>(d_in.size());
    if (x_w_in.size() != size_t(dim_) || x_r_in.size() != size_t(dim_))
      throw std::invalid_argument("x_w and x_r: dim entries each");
    if (J_in.size() != size_t(m) * size_t(dim_) ||
        (m > 0 && (J_in.ndim() != 2 || J_in.shape(1) != size_t(dim_))))
      throw std::invalid_argument("J: (m, dim), one row per offset in d");
    const bool has_rate = rate_in.size() != 0;
    if (has_rate && rate_in.size() != size_t(dim_))
      throw std::invalid_argument("x_r_rate: dim entries");
    J_ = Eigen::Map<const RowMatrix>(J_in.data(), m, dim_);
    d_ = Eigen::Map<const VectorXd>(d_in.data(), m);
    VectorXd x_w = Eigen::Map<const VectorXd>(x_w_in.data(), dim_);
    const VectorXd x_r = Eigen::Map<const VectorXd>(x_r_in.data(), dim_);
    VectorXd rate = has_rate ? VectorXd(Eigen::Map<const VectorXd>(rate_in.data(), dim_))
                             : VectorXd::Zero(dim_);

    const VectorXd x_start = x_w;
    double carried = 1.0;
    bool moving = false;
    for (int i = 0; i < dim_; ++i) moving = moving || rate[i] != 0.0;
    if (has_rate && moving) {
      VectorXd carry = dt_ * rate;
      const std::vector<double> h_now = values(x_w);
      if (!h_now.empty() && list_min(h_now) > -tol_) {
        carried = fraction(clamped(h_now), products(carry), carry);
        carry = carried * carry;
      }
      x_w = x_w + carry;
    }
    const std::vector<double> h_r = values(x_r);
    std::vector<double> h_w = values(x_w);
    std::vector<int> violated;
    for (int k = 0; k < m; ++k)
      if (h_r[k] < 0.0) violated.push_back(k);
    int a_r, a_t, a_n;
    const VectorXd v = velocity(x_r - x_w, h_r, h_w, violated, a_r, a_t, a_n);
    VectorXd step = dt_ * v;
    bool clipped = false;
    if (braking) {
      const VectorXd change = step / dt_ - law_rate_;
      const double size = std::sqrt(dot(change, change));
      if (size > deceleration * dt_)
        step = dt_ * (law_rate_ + change * (deceleration * dt_ / size));
    }
    VectorXd next = x_w + step;
    if (!h_w.empty() && list_min(h_w) > -tol_) {
      h_w = clamped(h_w);
      const std::vector<double> rates = products(step);
      const double tau = fraction(h_w, rates, step);
      if (tau < 1.0) {
        clipped = true;
        const VectorXd boundary = x_w + tau * step;
        std::vector<double> h_b(m);
        for (int k = 0; k < m; ++k) h_b[k] = h_w[k] + tau * rates[k];
        h_b = clamped(h_b);
        const VectorXd tangent = this->tangent(blocking(violated, h_b), x_r - boundary);
        const VectorXd rest = ((1.0 - tau) * dt_) * (alpha_t_ * tangent);
        next = boundary + fraction(h_b, products(rest), rest) * rest;
      }
    }
    if (braking) {
      const std::vector<double> h_start = values(x_start);
      double frac = 1.0;
      if (!h_start.empty() && list_min(h_start) > -tol_)
        frac = braked(clamped(h_start), next - x_start, deceleration);
      next = x_start + frac * (next - x_start);
      carried *= frac;
      law_rate_ = (next - x_start - (carried * dt_) * rate) / dt_;
    }
    const std::vector<double> h_new = values(next);
    const VectorXd e = x_r - next;
    const double V = identity_ ? dot(e, e) : dot(P_.transpose() * e, e);
    return nb::make_tuple(to_numpy(next), to_numpy(as_vector(h_r)), to_numpy(as_vector(h_new)),
                          V, nb::make_tuple(a_r, a_t, a_n), clipped, carried);
  }

 private:
  static double dot(const VectorXd& a, const VectorXd& b) {
    double s = 0.0;
    for (Eigen::Index i = 0; i < a.size(); ++i) s += a[i] * b[i];
    return s;
  }
  double row_dot(int k, const VectorXd& x) const {
    double s = 0.0;
    for (int i = 0; i < dim_; ++i) s += J_(k, i) * x[i];
    return s;
  }
  static VectorXd as_vector(const std::vector<double>& h) {
    return Eigen::Map<const VectorXd>(h.data(), static_cast<Eigen::Index>(h.size()));
  }
  std::vector<double> values(const VectorXd& x) const {  // J x + d
    std::vector<double> h(d_.size());
    for (Eigen::Index k = 0; k < d_.size(); ++k) h[k] = row_dot(int(k), x) + d_[k];
    return h;
  }
  std::vector<double> products(const VectorXd& x) const {  // J x
    std::vector<double> r(d_.size());
    for (Eigen::Index k = 0; k < d_.size(); ++k) r[k] = row_dot(int(k), x);
    return r;
  }

  // _branch: the switching gains from min h_r and min h_w
  void branch(double min_r, double min_w, int& a_r, int& a_t, int& a_n) const {
    if (min_w > -tol_) min_w = py_max(min_w, 0.0);
    a_r = (min_w >= 0.0 || min_r >= 0.0);
    a_t = (min_w >= 0.0 || min_r < 0.0);
    if (min_w <= min_r && min_r < 0.0)
      a_n = 1;
    else if (min_r < min_w && min_w < 0.0)
      a_n = -1;
    else
      a_n = 0;
  }

  std::vector<int> blocking(const std::vector<int>& violated, const std::vector<double>& h_w) const {
    const double active = tol_ * 10.0;
    std::vector<int> out;
    for (int k : violated)
      if (h_w[k] <= active) out.push_back(k);
    return out;
  }

  // _tangent: e minus its P^-1-weighted projection on the blocking rows
  VectorXd tangent(const std::vector<int>& rows, const VectorXd& e) const {
    if (rows.empty()) return e;
    if (rows.size() == 1) {
      const VectorXd row = J_.row(rows[0]).transpose();
      const VectorXd pa = identity_ ? row : VectorXd(P_inv_ * row);
      const double g = dot(row, pa);
      if (g <= 1e-24) return e;
      return e - pa * (dot(row, e) / g);
    }
    const int k = static_cast<int>(rows.size());
    MatrixXd A(k, dim_);
    for (int i = 0; i < k; ++i) A.row(i) = J_.row(rows[i]);
    const MatrixXd pa = identity_ ? MatrixXd(A.transpose()) : MatrixXd(P_inv_ * A.transpose());
    const MatrixXd gram = A * pa;
    const MatrixXd pinv = symmetric_pinv(gram, 1e-12);  // numpy's pinv(..., hermitian=True)
    return e - pa * (pinv * (A * e));
  }

  VectorXd velocity(const VectorXd& e, const std::vector<double>& h_r,
                    const std::vector<double>& h_w, const std::vector<int>& violated, int& a_r,
                    int& a_t, int& a_n) const {
    const double min_w = list_min(h_w);
    branch(list_min(h_r), min_w, a_r, a_t, a_n);
    VectorXd v = a_r ? VectorXd(alpha_r_ * e) : VectorXd::Zero(dim_);
    if (a_t) {
      const bool w_feasible = !h_w.empty() && min_w > -tol_;
      v += alpha_t_ * tangent(w_feasible ? blocking(violated, h_w) : violated, e);
    }
    if (a_n) {
      size_t k = 0;  // argmin h_w: the first row within tol of the least
      while (k < h_w.size() && !(h_w[k] <= min_w + tol_)) ++k;
      if (k == h_w.size()) k = 0;  // NaN: Python's next() would fail there; never taken
      VectorXd row = J_.row(int(k)).transpose();
      row = row / py_max(std::sqrt(dot(row, row)), 1e-300);
      const double along = dot(row, e);
      v += ((double(a_n) * alpha_n_) * row) * along;
    }
    return v;
  }

  // _fraction: the largest tau in [0, 1] with h + tau rate >= 0
  double fraction(const std::vector<double>& h, const std::vector<double>& rate,
                  const VectorXd& step) const {
    const double limit = -tol_ * std::sqrt(dot(step, step));
    double tau = 1.0;
    for (size_t k = 0; k < h.size(); ++k)
      if (rate[k] < limit && -h[k] / rate[k] < tau) tau = -h[k] / rate[k];
    return py_max(0.0, tau);
  }

  // _braked: the largest fraction of the step whose speed toward each boundary allows a
  // stop at the deceleration; a row neared by less than tol does not brake, a row within
  // tol of its boundary is on it
  double braked(const std::vector<double>& h, const VectorXd& step, double decel) const {
    double frac = 1.0;
    for (Eigen::Index k = 0; k < d_.size(); ++k) {
      const VectorXd row = J_.row(k).transpose();
      const double along = dot(row, step);
      if (along < -tol_) {
        const double norm = std::sqrt(dot(row, row));
        const double toward = -along / (norm * dt_);
        const double allowed = std::sqrt(2.0 * decel * (h[k] > tol_ ? h[k] : 0.0) / norm);
        frac = py_min(frac, allowed / toward);
      }
    }
    return py_max(0.0, frac);
  }

  int dim_;
  double dt_, alpha_r_, alpha_t_, alpha_n_, tol_;
  bool identity_ = true;
  MatrixXd P_, P_inv_;
  VectorXd law_rate_;
  RowMatrix J_;
  VectorXd d_;
};


using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
using Bools = nb::ndarray<const bool, nb::c_contig, nb::device::cpu>;

Vec3 vec3(const In& a) {
  if (a.size() != 3) throw std::invalid_argument("a 3-vector expected");
  return Vec3(a.data()[0], a.data()[1], a.data()[2]);
}

Mat3 mat3(const double* a) {  // row-major
  Mat3 m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = a[3 * i + j];
  return m;
}

// sum_l a(i, l) b(l, j), in order
Mat3 product(const Mat3& a, const Mat3& b) {
  Mat3 out;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(i, j) = a(i, 0) * b(0, j) + a(i, 1) * b(1, j) + a(i, 2) * b(2, j);
  return out;
}

// linalg3.py inv3 (the adjugate); false where the determinant is zero or not finite
bool inv3(const Mat3& a, Mat3& out) {
  const double c00 = a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1);
  const double c01 = a(1, 2) * a(2, 0) - a(1, 0) * a(2, 2);
  const double c02 = a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0);
  const double det = a(0, 0) * c00 + a(0, 1) * c01 + a(0, 2) * c02;
  if (det == 0.0 || !std::isfinite(det)) return false;
  const double r = 1.0 / det;
  out << c00 * r, (a(0, 2) * a(2, 1) - a(0, 1) * a(2, 2)) * r, (a(0, 1) * a(1, 2) - a(0, 2) * a(1, 1)) * r,
      c01 * r, (a(0, 0) * a(2, 2) - a(0, 2) * a(2, 0)) * r, (a(0, 2) * a(1, 0) - a(0, 0) * a(1, 2)) * r,
      c02 * r, (a(0, 1) * a(2, 0) - a(0, 0) * a(2, 1)) * r, (a(0, 0) * a(1, 1) - a(0, 1) * a(1, 0)) * r;
  return true;
}

class FootRows {
 public:
  // the VLIP's constants (vlip.py: mass, mask, kp, kd, g, thrust budget, thrust from the
  // whole demand or the feed-forward), each leg's joint stiffness (2, 3) and u_z,min
  FootRows(double mass, In mask, In kp, In kd, In g, double thrust_budget, bool from_demand,
           In leg_kp, double min_normal_force)
      : mass_(mass), mask_(vec3(mask)), kp_(vec3(kp)), kd_(vec3(kd)), g_(vec3(g)),
        budget_(thrust_budget), from_demand_(from_demand), min_normal_(min_normal_force) {
    if (leg_kp.size() != 6) throw std::invalid_argument("leg_kp: (2, 3)");
    for (int k = 0; k < 2; ++k)
      leg_kp_[k] = Vec3(leg_kp.data()[3 * k], leg_kp.data()[3 * k + 1], leg_kp.data()[3 * k + 2]);
  }

  // rows(p_b, v_b, pivot, x_w, v_r, a_r, share, support, carrying, jac0, jac1, rot, feet,
  // forces, mus) -> (J, d); a leg's Jacobian of size 0 is a leg without one (no stiffness)
  nb::tuple rows(In p_in, In v_in, In c_in, In xw_in, In vr_in, In ar_in, In share, Bools support,
                 Bools carrying, In jac0, In jac1, In rot_in, In feet, In forces, In mus) {
    if (share.size() != 2 || support.size() != 2 || carrying.size() != 2 || mus.size() != 2 ||
        feet.size() != 6 || forces.size() != 6 || rot_in.size() != 9)
      throw std::invalid_argument("two feet: share, support, carrying, mus (2,), feet, forces (2, 3)");
    const Vec3 x_w = vec3(xw_in);
    const Mat3 d_leg = leg_force_jacobian(vec3(p_in), vec3(v_in), vec3(c_in), x_w, vec3(vr_in),
                                          vec3(ar_in));
    const bool on[2] = {support.data()[0], support.data()[1]};
    double loads[2], weights[2];
    for (int k = 0; k < 2; ++k) loads[k] = on[k] ? share.data()[k] : 0.0;
    const double total = (0.0 + loads[0]) + loads[1];  // Python's sum
    const int n_on = int(on[0]) + int(on[1]);
    for (int k = 0; k < 2; ++k)
      weights[k] = total > 0.0 ? loads[k] / total : double(on[k]) / double(std::max(n_on, 1));
    const Mat3 rot = mat3(rot_in.data());
    Mat3 jac[2];
    const In* legs[2] = {&jac0, &jac1};
    for (int k = 0; k < 2; ++k) {
      Mat3 stiff = Mat3::Zero();
      if (legs[k]->size() == 9) stiff = stiffness(mat3(legs[k]->data()), leg_kp_[k], rot);
      else if (legs[k]->size() != 0) throw std::invalid_argument("a leg's Jacobian: (3, 3)");
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          jac[k](i, j) = weights[k] * d_leg(i, j) + stiff(i, j) * (mask_[i] * mask_[j]);
    }
    const double* f = feet.data();
    if (on[0] && on[1]) {  // double support: normal forces by statics (load transfer)
      const double dx0 = f[0] - p_in.data()[0], dx1 = f[3] - p_in.data()[0];
      const double h = p_in.data()[2] - (f[2] + f[5]) / 2.0;
      if (!(std::abs(dx0 - dx1) < 1e-3)) {
        const double den = dx0 - dx1;
        const Vec3 front(-h / den, 0.0 / den, -dx1 / den);
        const Vec3 rear = Vec3(0.0, 0.0, 1.0) - front;
        Mat3 sum;
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j) sum(i, j) = jac[0](i, j) + jac[1](i, j);
        for (int j = 0; j < 3; ++j) {
          jac[0](2, j) = front[0] * sum(0, j) + front[1] * sum(1, j) + front[2] * sum(2, j);
          jac[1](2, j) = rear[0] * sum(0, j) + rear[1] * sum(1, j) + rear[2] * sum(2, j);
        }
      }
    }
    // GRFConstraints.from_affine_feet: per support foot four friction rows, then its load row
    std::vector<double> J, d;
    for (int k = 0; k < 2; ++k) {
      if (!on[k]) continue;
      const double mu = mus.data()[k];
      double fk[3];
      for (int i = 0; i < 3; ++i)
        fk[i] = forces.data()[3 * k + i] -
                (jac[k](i, 0) * x_w[0] + jac[k](i, 1) * x_w[1] + jac[k](i, 2) * x_w[2]);
      double m2[3];
      for (int j = 0; j < 3; ++j) m2[j] = mu * jac[k](2, j);
      for (int axis = 0; axis < 2; ++axis)
        for (int sign = -1; sign <= 1; sign += 2) {
          for (int j = 0; j < 3; ++j) J.push_back(sign < 0 ? m2[j] - jac[k](axis, j) : m2[j] + jac[k](axis, j));
          d.push_back(sign < 0 ? mu * fk[2] - fk[axis] : mu * fk[2] + fk[axis]);
        }
      if (carrying.data()[k]) {
        for (int j = 0; j < 3; ++j) J.push_back(jac[k](2, j));
        d.push_back(fk[2] - min_normal_);
      }
    }
    const size_t m = d.size();
    double* Jd = new double[J.size()];
    std::copy(J.begin(), J.end(), Jd);
    nb::capsule owner(Jd, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    size_t shape[2] = {m, 3};
    return nb::make_tuple(Array(Jd, 2, shape, owner), to_numpy(as_vector(d)));
  }

 private:
  static VectorXd as_vector(const std::vector<double>& h) {
    return Eigen::Map<const VectorXd>(h.data(), static_cast<Eigen::Index>(h.size()));
  }

  // the leg's joint PD as a body stiffness in world axes: R J^-T K_p J^-1 R^T (the
  // pseudo-inverse at a singular leg)
  static Mat3 stiffness(const Mat3& jac, const Vec3& kp, const Mat3& rot) {
    Mat3 jinv;
    if (!inv3(jac, jinv)) {
      // numpy's pinv(jac) where the determinant is exactly zero: (J^T J)^+ J^T, which drops
      // the singular values below 1e-6 of the largest (J^T J's round-off is 1e-16 of it)
      const MatrixXd jtj = MatrixXd(jac.transpose() * jac);
      jinv = symmetric_pinv(jtj, 1e-12) * jac.transpose();
    }
    Mat3 left;  // jinv^T scaled by kp along its columns
    for (int i = 0; i < 3; ++i)
      for (int l = 0; l < 3; ++l) left(i, l) = jinv(l, i) * kp[l];
    const Mat3 stiff = product(left, jinv);
    return product(product(rot, stiff), rot.transpose());
  }

  // vlip.py VLIP.leg_force_jacobian's Jacobian, from its _law's terms
  Mat3 leg_force_jacobian(const Vec3& p, const Vec3& v, const Vec3& c, const Vec3& xr,
                          const Vec3& vr, const Vec3& ar) const {
    double a[3], force[3], r[3], basis[3], thrust[3], dd[3];
    for (int i = 0; i < 3; ++i) {
      a[i] = mask_[i] * (ar[i] + kp_[i] * (xr[i] - p[i]) + kd_[i] * (vr[i] - v[i]));
      force[i] = mask_[i] * (mass_ * (a[i] - g_[i]));
      r[i] = mask_[i] * (p[i] - c[i]);
    }
    const double r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    for (int i = 0; i < 3; ++i)
      basis[i] = from_demand_ ? force[i] : mask_[i] * (mass_ * (ar[i] - g_[i]));
    const double lam =
        r2 > 1e-12 ? (basis[0] * r[0] + basis[1] * r[1] + basis[2] * r[2]) / r2 : 0.0;
    for (int i = 0; i < 3; ++i) thrust[i] = basis[i] - lam * r[i];
    const double size =
        std::sqrt(thrust[0] * thrust[0] + thrust[1] * thrust[1] + thrust[2] * thrust[2]);
    const double scale = size > budget_ ? budget_ / size : 1.0;
    for (int i = 0; i < 3; ++i) dd[i] = mass_ * mask_[i] * kp_[i];
    Mat3 d_force = Mat3::Zero();
    for (int i = 0; i < 3; ++i) d_force(i, i) = dd[i];
    if (!from_demand_) return d_force;  // the thrust does not depend on x_ref
    Mat3 d_raw = d_force;
    if (r2 > 1e-12)
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) d_raw(i, j) = d_force(i, j) - r[i] * r[j] * dd[j] / r2;
    if (scale < 1.0) {
      const double t[3] = {thrust[0] / size, thrust[1] / size, thrust[2] / size};
      double td[3];
      for (int j = 0; j < 3; ++j)
        td[j] = t[0] * d_raw(0, j) + t[1] * d_raw(1, j) + t[2] * d_raw(2, j);
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) d_raw(i, j) = scale * (d_raw(i, j) - t[i] * td[j]);
    }
    return d_force - d_raw;
  }

  double mass_;
  Vec3 mask_, kp_, kd_, g_;
  double budget_;
  bool from_demand_;
  double min_normal_;
  Vec3 leg_kp_[2];
};

}  // namespace

NB_MODULE(_harpy_erg, m) {
  nb::class_<Governor>(m, "Governor")
      .def(nb::init<int, double, double, double, double, double, In>())
      .def("update", &Governor::update)
      .def("law_rate", &Governor::law_rate)
      .def("set_law_rate", &Governor::set_law_rate);
  nb::class_<FootRows>(m, "FootRows")
      .def(nb::init<double, In, In, In, In, double, bool, In, double>())
      .def("rows", &FootRows::rows);
}
