// The flight MPC's tick in C++: harpy_control/flight/mpc.py's FlightMPC.step on its default
// solver, ProxQP's dense QP (the same C++ solver the Python binding wraps, header-only).
//
// One tick: the linearisation about (x, u_prev) (FlightMPC._affine_model), the error map
// (FlightMPC._error_terms on the fixed patterns), the targets (FlightMPC.targets), the
// condensing into the unit-scaled H and g (harpy_control/flight/condensing.py), and the solve
// with the box, warm-started from the shifted previous plan, the previous plan shifted as
// the fallback when a solve fails. Every number it needs beyond the tick's inputs is handed
// over once at construction, from the Python objects that define it (the two-body table's
// basis, the CoM levers, the error patterns and weightings, the input-change cost, the box,
// the solver's settings): no law is derived a second time here. tests/twins/test_mpc_kernel.py
// holds it to the Python tick (the oracle) to rounding.
//
// The algebra follows the Python's, with one difference of method: H = Gam^T Gam is summed
// by blocks over the lower block-Toeplitz structure of Gam (each block once) instead of one
// dense product, which at these sizes is what keeps the tick small in scalar code.

#include <proxsuite/proxqp/dense/dense.hpp>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#ifdef HARPY_NUMPY_HEADERS
// numpy's C API (its table is imported with the module): the tick reads a float64 array's
// data from its fields and makes its two result arrays itself
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#endif

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <optional>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

namespace nb = nanobind;
namespace pq = proxsuite::proxqp;

namespace {

constexpr int NX = 8;  // states
constexpr int NU = 3;  // inputs
constexpr int NE = 8;  // error rows
constexpr int NZ = NX + 1;  // the augmented state z = [x; 1]
constexpr int NTERMS = 7;  // the error map's moving terms (FlightMPC._error_terms)

using M9 = Eigen::Matrix<double, NZ, NZ>;
using M94 = Eigen::Matrix<double, NZ, NU + 1>;
using M84 = Eigen::Matrix<double, NE, NU + 1>;
using M83 = Eigen::Matrix<double, NE, NU>;
using M89 = Eigen::Matrix<double, NE, NZ>;
using M88 = Eigen::Matrix<double, NE, NE>;
using M33 = Eigen::Matrix<double, NU, NU>;
using V8 = Eigen::Matrix<double, NE, 1>;
using MatrixXd = Eigen::MatrixXd;
using VectorXd = Eigen::VectorXd;

using In = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

using Clock = std::chrono::steady_clock;

double us_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
}

void check_size(const In& a, size_t n, const char* what) {
  if (a.size() != n)
    throw std::invalid_argument(std::string("MPCKernel: ") + what + " has " +
                                std::to_string(a.size()) + " entries, expected " +
                                std::to_string(n));
}

// a row-major (rows, cols) numpy array as an Eigen matrix (its own copy)
MatrixXd matrix_of(const In& a, int rows, int cols, const char* what) {
  check_size(a, size_t(rows) * size_t(cols), what);
  MatrixXd m(rows, cols);
  const double* p = a.data();
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) m(r, c) = p[r * cols + c];
  return m;
}

template <class M>
nb::ndarray<nb::numpy, double> to_numpy(const M& m) {  // a row-major copy
  const size_t rows = size_t(m.rows()), cols = size_t(m.cols());
  double* data = new double[rows * cols];
  for (size_t r = 0; r < rows; ++r)
    for (size_t c = 0; c < cols; ++c) data[r * cols + c] = m(Eigen::Index(r), Eigen::Index(c));
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  if (cols == 1) return nb::ndarray<nb::numpy, double>(data, {rows}, owner);
  return nb::ndarray<nb::numpy, double>(data, {rows, cols}, owner);
}

// The Cholesky factor of the symmetric n x n matrix in a (column-major, leading dimension
// ld), in place: its lower triangle becomes L (A = L L^T); the upper is neither read nor
// written. False unless A is positive definite (a NaN fails too). Right-looking, one column
// at a time, each update a contiguous column segment (y -= l x, Eigen's packets): a few
// hundred bytes of code, where Eigen's LLT and its matrix-vector kernels are tens of
// kilobytes, which a tick on the caches a simulation has emptied fetches again every time.
bool cholesky_in_place(double* a, int n, int ld) {
  using Segment = Eigen::Map<Eigen::VectorXd>;
  for (int j = 0; j < n; ++j) {
    double* cj = a + size_t(j) * size_t(ld);
    if (!(cj[j] > 0.0)) return false;
    const double d = std::sqrt(cj[j]);
    cj[j] = d;
    for (int i = j + 1; i < n; ++i) cj[i] /= d;
    for (int k = j + 1; k < n; ++k) {  // the trailing lower triangle less column j's share
      double* ck = a + size_t(k) * size_t(ld);
      Segment(ck + k, n - k) -= cj[k] * Segment(cj + k, n - k);
    }
  }
  return true;
}

// b := A^-1 b from cholesky_in_place's factor (L y = b, then L^T x = y), in place
void cholesky_solve(const double* L, int n, int ld, double* b) {
  for (int j = 0; j < n; ++j) {  // forward, by columns
    const double* cj = L + size_t(j) * size_t(ld);
    b[j] /= cj[j];
    for (int i = j + 1; i < n; ++i) b[i] -= cj[i] * b[j];
  }
  for (int j = n - 1; j >= 0; --j) {  // backward: row j of L^T is column j of L
    const double* cj = L + size_t(j) * size_t(ld);
    double s = b[j];
    for (int i = j + 1; i < n; ++i) s -= cj[i] * b[i];
    b[j] = s / cj[j];
  }
}

// mpc_solvers.polish_box_qp, as a functor with its work arrays: the exact minimiser of
// 1/2 u^T H u + g^T u in the box on the active set of a point x (ProxQP's converged one, or
// for the hot start the shifted previous plan): the bounds x sits on within 1e-7 of the
// box's size held, the free entries from H_ff u_f = -(g_f + H_fa u_a); false unless that
// point meets the KKT conditions. It makes the plan a function of H, g and the active set
// alone (ProxQP's minimisers differ by ~1e-13 between solver objects); a wrong x is not
// repaired. H_ff is factored by Cholesky (H is positive definite: the input-change cost is);
// numpy's polish solves by LU, so the two agree to rounding, not bit for bit.
//
// It reads H's lower triangle only (entry (i, j) at row max(i, j)), which is all the tick
// writes of it, and forms the gradient H u + g only in the rows it tests (the held ones).
class BoxPolish {
 public:
  // up to this size H_ff is factored by cholesky_in_place (the default horizon's 30 and
  // the next ones: small code, what a cold tick fetches); above it by Eigen's blocked LLT,
  // whose matrix kernels are faster where the arithmetic outweighs the fetch (horizons
  // 40 and 80 in bench_mpc: 2x)
  static constexpr int kCompactCholesky = 64;

  explicit BoxPolish(int n) : n_(n), at_lower_(n), at_upper_(n), free_(n), held_(n),
                              Hff_(n, n), rhs_(n) {}

  // the exact minimiser of 1/2 u^T H u + g^T u in [lower, upper] on x's active set, into u;
  // false unless it meets the KKT conditions. Work arrays allocated once (the tick runs on
  // caches the simulation between two ticks has emptied: no allocation, few passes, small
  // code).
  bool operator()(const MatrixXd& H, const VectorXd& g, const VectorXd& lower,
                  const VectorXd& upper, const VectorXd& x, VectorXd& u) {
    const int n = n_;
    int nf = 0, nh = 0;
    u.resize(n);
    for (int i = 0; i < n; ++i) {
      const double tol = 1e-7 * std::max(upper(i) - lower(i), 1.0);
      at_lower_[i] = x(i) <= lower(i) + tol;
      at_upper_[i] = !at_lower_[i] && x(i) >= upper(i) - tol;
      u(i) = at_lower_[i] ? lower(i) : (at_upper_[i] ? upper(i) : 0.0);
      if (at_lower_[i] || at_upper_[i])
        held_[nh++] = i;
      else
        free_[nf++] = i;
    }
    if (nf > 0) {  // H_ff u_f = -(g_f + H_fa u_a), H_ff's lower triangle into Hff_
      double* F = Hff_.data();
      double* rhs = rhs_.data();
      for (int b = 0; b < nf; ++b) {
        const double* Hb = H.data() + size_t(free_[b]) * size_t(n);  // column free_[b]
        double* Fb = F + size_t(b) * size_t(n);
        for (int a = b; a < nf; ++a) Fb[a] = Hb[free_[a]];  // free_ ascends: rows >= column
      }
      for (int a = 0; a < nf; ++a) {
        double r = g(free_[a]);
        for (int b = 0; b < nh; ++b) r += lower_entry(H, free_[a], held_[b]) * u(held_[b]);
        rhs[a] = -r;
      }
      if (nf <= kCompactCholesky) {
        if (!cholesky_in_place(F, nf, n)) return false;
        cholesky_solve(F, nf, n, rhs);
      } else {  // long horizons: Eigen's blocked LLT, in place in Hff_'s storage
        auto Hff = Hff_.topLeftCorner(nf, nf);
        Eigen::LLT<Eigen::Ref<MatrixXd>> llt(Hff);
        if (llt.info() != Eigen::Success) return false;
        auto head = rhs_.head(nf);
        llt.solveInPlace(head);
      }
      for (int a = 0; a < nf; ++a) u(free_[a]) = rhs[a];
    }
    for (int i = 0; i < n; ++i) {  // written so that a NaN fails each test, as in numpy
      if (at_lower_[i] || at_upper_[i]) {
        double grad = g(i);  // row i of H u + g
        for (int c = 0; c < n; ++c) grad += lower_entry(H, i, c) * u(c);
        if (!(at_lower_[i] ? grad >= 0.0 : grad <= 0.0)) return false;
      } else if (!(lower(i) <= u(i) && u(i) <= upper(i))) {
        return false;
      }
    }
    return true;
  }

  // H(i, j) of a symmetric H from its lower triangle
  static double lower_entry(const MatrixXd& H, int i, int j) {
    return i >= j ? H(i, j) : H(j, i);
  }

 private:
  int n_;
  std::vector<char> at_lower_, at_upper_;
  std::vector<int> free_, held_;
  MatrixXd Hff_;
  VectorXd rhs_;
};

std::string status_name(int code) {  // as Python prints proxsuite.proxqp.QPSolverOutput
  switch (static_cast<pq::QPSolverOutput>(code)) {
    case pq::QPSolverOutput::PROXQP_SOLVED: return "QPSolverOutput.PROXQP_SOLVED";
    case pq::QPSolverOutput::PROXQP_MAX_ITER_REACHED:
      return "QPSolverOutput.PROXQP_MAX_ITER_REACHED";
    case pq::QPSolverOutput::PROXQP_PRIMAL_INFEASIBLE:
      return "QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE";
    case pq::QPSolverOutput::PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE:
      return "QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE";
    case pq::QPSolverOutput::PROXQP_DUAL_INFEASIBLE:
      return "QPSolverOutput.PROXQP_DUAL_INFEASIBLE";
    case pq::QPSolverOutput::PROXQP_NOT_RUN: return "QPSolverOutput.PROXQP_NOT_RUN";
  }
  return "QPSolverOutput(" + std::to_string(code) + ")";
}

#ifdef HARPY_NUMPY_HEADERS
// the data of obj if it is a numpy.ndarray (the type itself, not a subclass) of n native
// float64 entries, aligned and C-contiguous, read from the array's fields; nullptr
// otherwise. Buffer takes this way first where numpy's headers were found at the build: on
// the cold caches of a tick, the buffer protocol's export and release are the larger part
// of passing an array.
const double* numpy_data(PyObject* obj, size_t n) {
  if (!PyArray_CheckExact(obj)) return nullptr;
  auto* a = reinterpret_cast<PyArrayObject*>(obj);
  const int need = NPY_ARRAY_C_CONTIGUOUS | NPY_ARRAY_ALIGNED;
  if ((PyArray_FLAGS(a) & need) != need) return nullptr;
  if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISNOTSWAPPED(a)) return nullptr;
  size_t size = 1;
  for (int d = 0; d < PyArray_NDIM(a); ++d) size *= size_t(PyArray_DIMS(a)[d]);
  return size == n ? static_cast<const double*>(PyArray_DATA(a)) : nullptr;
}
#endif

// A new float64 numpy array of shape (rows,) or (rows, cols) holding a copy of p, read-only
// if asked: made by numpy's C API where built with its headers, else exported by nanobind
// (a call into numpy.asarray, slower on a tick's cold caches)
nb::object new_array(const double* p, size_t rows, size_t cols, bool read_only) {
  const size_t n = rows * (cols ? cols : 1);
#ifdef HARPY_NUMPY_HEADERS
  npy_intp dims[2] = {npy_intp(rows), npy_intp(cols)};
  PyObject* a = PyArray_SimpleNew(cols ? 2 : 1, dims, NPY_DOUBLE);
  if (a == nullptr) throw nb::python_error();
  std::memcpy(PyArray_DATA(reinterpret_cast<PyArrayObject*>(a)), p, sizeof(double) * n);
  if (read_only) PyArray_CLEARFLAGS(reinterpret_cast<PyArrayObject*>(a), NPY_ARRAY_WRITEABLE);
  return nb::steal(a);
#else
  double* data = new double[n];
  std::memcpy(data, p, sizeof(double) * n);
  nb::capsule owner(data, [](void* q) noexcept { delete[] static_cast<double*>(q); });
  const size_t shape[2] = {rows, cols};
  const size_t nd = cols ? 2 : 1;
  if (read_only) return nb::cast(nb::ndarray<nb::numpy, const double>(data, nd, shape, owner));
  return nb::cast(nb::ndarray<nb::numpy, double>(data, nd, shape, owner));
#endif
}

// A float64 array of n entries, for the tick's arguments: a plain numpy one read from its
// fields (numpy_data, above), anything else seen through the buffer protocol, which on the
// cold caches a simulation leaves between two ticks costs a third of nanobind's ndarray
// import (measured: 8 against 22 us for the tick's five arrays). A strided input (a column
// slice of a reference's table) is copied into C order; anything else (a list, another
// dtype, another size) is a TypeError, which the Python side answers by converting once.
class Buffer {
 public:
  Buffer(nb::handle obj, size_t n, const char* what) {
#ifdef HARPY_NUMPY_HEADERS
    data_ = numpy_data(obj.ptr(), n);
    if (data_ != nullptr) return;
#endif
    if (PyObject_GetBuffer(obj.ptr(), &view_, PyBUF_STRIDES | PyBUF_FORMAT) != 0) {
      PyErr_Clear();
      throw nb::type_error((std::string("MPCKernel: ") + what + " is not a float64 array")
                               .c_str());
    }
    viewed_ = true;
    if (view_.itemsize != sizeof(double) || view_.format == nullptr ||
        std::strcmp(view_.format, "d") != 0 || size_t(view_.len) != n * sizeof(double)) {
      PyBuffer_Release(&view_);
      throw nb::type_error((std::string("MPCKernel: ") + what + " is not " +
                            std::to_string(n) + " float64 entries")
                               .c_str());
    }
    data_ = static_cast<const double*>(view_.buf);
    if (!PyBuffer_IsContiguous(&view_, 'C')) {
      copy_.resize(n);
      if (PyBuffer_ToContiguous(copy_.data(), &view_, view_.len, 'C') != 0) {
        PyErr_Clear();
        PyBuffer_Release(&view_);
        throw nb::type_error((std::string("MPCKernel: ") + what + " cannot be read").c_str());
      }
      data_ = copy_.data();
    }
  }
  ~Buffer() {
    if (viewed_) PyBuffer_Release(&view_);
  }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  const double* data() const { return data_; }

 private:
  Py_buffer view_;
  bool viewed_ = false;  // view_ holds a buffer to release (not when read from numpy's fields)
  const double* data_ = nullptr;
  std::vector<double> copy_;
};

class MPCKernel {
 public:
  // The MPC of horizon N and step dt. basis: TwoBodyModel._mass_bias_basis (7, 28);
  // lever: (m1, m2, a1x, a1z, hip_x, hip_z, a2x, a2z); error_basis: the patterns of
  // [E | e0] (7, 72); sqrt_w (8,) and LT (8, 8): the weightings along the horizon and at its
  // end; input_hessian (3N, 3N) and input_gradient (3N, 3): Condensing's input-change cost;
  // lower, upper (3N,): the box; the ProxQP settings of the Python solver.
  MPCKernel(int N, double dt, double q_c, double theta_h, double gravity, In basis, In lever,
            In error_basis, In sqrt_w, In LT, In input_hessian, In input_gradient, In lower,
            In upper, double eps_abs, double eps_rel, double default_rho, int max_iter)
      : N_(N), n_(NU * N), dt_(dt), q_c_(q_c), theta_h_(theta_h), gravity_(gravity),
        qp_(NU * N, 0, 0, true),
        polish_(NU * N) {
    if (N < 1 || !(dt > 0.0)) throw std::invalid_argument("MPCKernel: N >= 1 and dt > 0");
    basis_ = matrix_of(basis, 7, 4 * 7, "basis");
    check_size(lever, 8, "lever");
    std::memcpy(lever_, lever.data(), sizeof lever_);
    // the error map's patterns by their nonzero entries, term by term (an [E | e0] entry that
    // a pattern leaves at zero gains an exact zero from it: skipping it changes no value)
    MatrixXd eb = matrix_of(error_basis, NTERMS, NE * NZ, "error_basis");
    for (int i = 0; i < NTERMS; ++i)
      for (int c = 0; c < NZ; ++c)
        for (int r = 0; r < NE; ++r)
          if (eb(i, r * NZ + c) != 0.0)
            pattern_entries_.push_back({i, c * NE + r, eb(i, r * NZ + c)});
    check_size(sqrt_w, NE, "sqrt_w");
    for (int i = 0; i < NE; ++i) sqrt_w_(i) = sqrt_w.data()[i];
    LT_ = matrix_of(LT, NE, NE, "LT");
    // the input-change cost couples inputs a few steps apart: its block lower triangle by
    // diagonals, up to the last one with a nonzero block (the rest adds exact zeros)
    const MatrixXd ih = matrix_of(input_hessian, n_, n_, "input_hessian");
    ih_band_ = 0;
    for (int d = 0; d < N; ++d)
      for (int j = 0; j + d < N; ++j)
        if (ih.block<NU, NU>(NU * (j + d), NU * j).cwiseAbs().maxCoeff() != 0.0) ih_band_ = d;
    for (int d = 0; d <= ih_band_; ++d)
      for (int j = 0; j + d < N; ++j) ih_blocks_.push_back(ih.block<NU, NU>(NU * (j + d), NU * j));
    input_gradient_ = matrix_of(input_gradient, n_, NU, "input_gradient");
    lower_ = matrix_of(lower, n_, 1, "lower");
    upper_ = matrix_of(upper, n_, 1, "upper");
    qp_.settings.eps_abs = eps_abs;
    qp_.settings.eps_rel = eps_rel;
    qp_.settings.default_rho = default_rho;
    qp_.settings.max_iter = max_iter;
    Q_.resize(N);
    T_.resize(N);
    rhs_.resize(N);
    goal_.resize(N, NE);
    H_.setZero(n_, n_);
    g_.setZero(n_);
    guess_.setZero(n_);
    plan_.setZero(n_);
  }

  void reset() { initialised_ = false; }

  // FlightMPC(hot_start=...): try the warm start's active set before ProxQP
  void set_hot_start(bool on) { hot_start_ = on; }

  // FlightMPC._affine_model: F (9, 9) and Bd (8, 3)
  nb::tuple linearise(In x, In u) {
    check_size(x, NX, "x");
    check_size(u, NU, "u");
    affine_model(x.data(), u.data());
    return nb::make_tuple(to_numpy(F_), to_numpy(Bd_));
  }

  // FlightMPC.error_map's [E | e0] (8, 9)
  nb::ndarray<nb::numpy, double> error_map(In x) {
    check_size(x, NX, "x");
    error_terms(x.data());
    return to_numpy(E_);
  }

  // FlightMPC.targets (N, 8)
  nb::ndarray<nb::numpy, double> targets(In c_ref, In v_ref, std::optional<In> a_ref) {
    check_references(c_ref, v_ref, a_ref);
    set_targets(c_ref.data(), v_ref.data(), a_ref ? a_ref->data() : nullptr);
    return to_numpy(goal_);
  }

  // The tick's H and g (unit-scaled), without the solve
  nb::tuple condense(In x, In u_prev, In c_ref, In v_ref, std::optional<In> a_ref) {
    check_size(x, NX, "x");
    check_size(u_prev, NU, "u_prev");
    check_references(c_ref, v_ref, a_ref);
    build(x.data(), u_prev.data(), c_ref.data(), v_ref.data(), a_ref ? a_ref->data() : nullptr);
    return nb::make_tuple(to_numpy(full_hessian()), to_numpy(g_));
  }

  // The previous plan (N, 3), which the next tick shifts (step keeps it itself)
  void set_plan(In plan) {
    check_size(plan, size_t(n_), "plan");
    std::memcpy(plan_.data(), plan.data(), sizeof(double) * size_t(n_));
  }

  // The whole tick: returns (plan (N, 3), read-only, and kept for the next tick; u, its
  // first row, a writable copy; ok; status code; hot start or update + solve time [us];
  // hot: ProxQP not called). A failed solve (not PROXQP_SOLVED, or a non-finite x) plans
  // the shifted previous plan.
  nb::tuple step(nb::handle x, nb::handle u_prev, nb::handle c_ref, nb::handle v_ref,
                 nb::handle a_ref) {
    {
      const Buffer bx(x, NX, "x"), bu(u_prev, NU, "u_prev");
      const Buffer bc(c_ref, size_t(2 * N_), "c_ref");
      const Buffer bv(v_ref, size_t(2 * N_), "v_ref");
      std::optional<Buffer> ba;
      if (!a_ref.is_none()) ba.emplace(a_ref, size_t(2 * N_), "a_ref");
      build(bx.data(), bu.data(), bc.data(), bv.data(), ba ? ba->data() : nullptr);
    }
    const auto [ok, code, hot] = solve();
    return nb::make_tuple(new_array(plan_.data(), size_t(N_), size_t(NU), true),
                          new_array(plan_.data(), size_t(NU), 0, false), ok, code, solve_us_,
                          hot);
  }

  nb::tuple qp_matrices() { return nb::make_tuple(to_numpy(full_hessian()), to_numpy(g_)); }

  // the last tick's parts [us]: linearisation, error map + targets + condensing, solve
  nb::tuple parts_us() const { return nb::make_tuple(linearise_us_, condense_us_, solve_us_); }

  int iterations() const { return int(qp_.results.info.iter); }

 private:
  // The tick's solve on the built H_, g_, into plan_: (ok, status code, hot)
  std::tuple<bool, int, bool> solve() {
    for (int i = 0; i < n_ - NU; ++i) guess_(i) = plan_(i + NU);  // the shifted previous plan
    for (int i = n_ - NU; i < n_; ++i) guess_(i) = plan_(i);
    const auto t_solve = Clock::now();
    // FlightMPC's hot start: the guess's active set, if it certifies, is the minimiser
    if (hot_start_ && polish_(H_, g_, lower_, upper_, guess_, plan_)) {
      solve_us_ = us_since(t_solve);
      return {true, static_cast<int>(pq::QPSolverOutput::PROXQP_SOLVED), true};
    }
    // the calls of mpc_solvers._ProxQP.solve: init with the box at the first tick (and
    // after a reset), then update(H, g) keeping the preconditioner, solve from the guess
    const auto none = proxsuite::nullopt;
    if (initialised_) {
      qp_.update(full_hessian(), g_, none, none, none, none, none, false);
    } else {
      qp_.init(full_hessian(), g_, none, none, none, none, none, lower_, upper_, true);
      initialised_ = true;
    }
    qp_.solve(guess_, none, none);
    solve_us_ = us_since(t_solve);
    const VectorXd& sol = qp_.results.x;
    const bool ok = qp_.results.info.status == pq::QPSolverOutput::PROXQP_SOLVED &&
                    std::isfinite(sol.squaredNorm());
    if (!ok) {
      plan_ = guess_;
    } else if (!polish_(H_, g_, lower_, upper_, sol, plan_)) {
      plan_ = sol;
    }
    return {ok, static_cast<int>(qp_.results.info.status), false};
  }

  // ---------------------------------------------------------------- the linearisation
  // FlightMPC._affine_model, operation by operation
  void affine_model(const double* x, const double* u) {
    const double q = x[2], th = x[3], dq = x[6], dth = x[7];
    // TwoBodyModel._feature_derivatives, then mass_bias_jacobian: features @ basis
    const double c1 = std::cos(th), s1 = std::sin(th);
    const double c2 = std::cos(th + q), s2 = std::sin(th + q);
    const double c3 = std::cos(q), s3 = std::sin(q);
    const double feat[3][7] = {{1.0, c1, s1, c2, s2, c3, s3},
                               {0.0, 0.0, 0.0, -s2, c2, -s3, c3},
                               {0.0, -s1, c1, -s2, c2, 0.0, 0.0}};
    double table[3][4][7];
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 28; ++k) {
        double s = 0.0;
        for (int f = 0; f < 7; ++f) s += feat[r][f] * basis_(f, k);
        table[r][k / 7][k % 7] = s;
      }
    const auto& T0 = table[0];
    double Minv[4][4];
    inverse_mass_rows(T0, Minv);
    const double w1 = dth * dth, w2 = (dth + dq) * (dth + dq);
    const double rl = 2.0 * (dth + dq), rt = 2.0 * dth;
    double h[4];
    for (int i = 0; i < 4; ++i) h[i] = T0[i][4] + w1 * T0[i][5] + w2 * T0[i][6];
    const double b[4] = {u[0] - h[0], u[1] - h[1], u[2] - h[2], -h[3]};
    double v[7];
    for (int i = 0; i < 4; ++i)
      v[i] = Minv[i][0] * b[0] + Minv[i][1] * b[1] + Minv[i][2] * b[2] + Minv[i][3] * b[3];
    v[4] = 1.0;
    v[5] = w1;
    v[6] = w2;
    double d_q[4], d_th[4];
    for (int i = 0; i < 4; ++i) {
      double sq = 0.0, st = 0.0;
      for (int c = 0; c < 7; ++c) {
        sq += table[1][i][c] * v[c];
        st += table[2][i][c] * v[c];
      }
      d_q[i] = sq;
      d_th[i] = st;
    }
    // the acceleration rows before M^-1: [0, 0, R_q, R_th, 0, 0, R_q', R_th' | c~ | B_dp]
    double R[4][12] = {};
    for (int i = 0; i < 4; ++i) {
      const double r_dq = -rl * T0[i][6], r_dth = -(rt * T0[i][5] + rl * T0[i][6]);
      const double r_q = -d_q[i], r_th = -d_th[i];
      R[i][2] = r_q;
      R[i][3] = r_th;
      R[i][6] = r_dq;
      R[i][7] = r_dth;
      R[i][8] = -h[i] - r_q * q - r_th * th - r_dq * dq - r_dth * dth;
    }
    R[0][9] = R[1][10] = R[2][11] = 1.0;
    // Z = [A~ | B~] (9, 12): the rates, M^-1 R, a zero row
    double Z[NZ][12] = {};
    for (int i = 0; i < 4; ++i) Z[i][4 + i] = 1.0;
    for (int i = 0; i < 4; ++i)
      for (int c = 0; c < 12; ++c)
        Z[4 + i][c] = Minv[i][0] * R[0][c] + Minv[i][1] * R[1][c] + Minv[i][2] * R[2][c] +
                      Minv[i][3] * R[3][c];
    // F = I + (dt I + dt^2/2 A~) [A~ | B~]
    const double half = 0.5 * dt_ * dt_;
    double K[NZ][NZ];
    for (int r = 0; r < NZ; ++r)
      for (int c = 0; c < NZ; ++c) K[r][c] = Z[r][c] * half + (r == c ? dt_ : 0.0);
    // K Z over Z's nonzero rows: its rate rows 0-3 are unit entries (Z[i][4 + i] = 1), its
    // row 8 is zero; the terms skipped are exact zeros, the others summed in the same order
    for (int r = 0; r < NZ; ++r)
      for (int c = 0; c < 12; ++c) {
        double s = (c >= 4 && c < 8) ? K[r][c - 4] : 0.0;
        for (int k = 4; k < 8; ++k) s += K[r][k] * Z[k][c];
        if (r == c) s += 1.0;
        if (c < NZ)
          F_(r, c) = s;
        else if (r < NX)
          Bd_(r, c - NZ) = s;
      }
  }

  // flight_mpc._inverse_mass_rows: M^-1 by its 2x2 Schur complement
  static void inverse_mass_rows(const double (&M)[4][7], double (&out)[4][4]) {
    const double m = M[0][0], c11 = M[0][2], c12 = M[0][3], c21 = M[1][2], c22 = M[1][3];
    const double d11 = M[2][2], d12 = M[2][3], d22 = M[3][3];
    const double s11 = d11 - (c11 * c11 + c21 * c21) / m;
    const double s12 = d12 - (c11 * c12 + c21 * c22) / m;
    const double s22 = d22 - (c12 * c12 + c22 * c22) / m;
    const double det = s11 * s22 - s12 * s12;
    const double i11 = s22 / det, i12 = -s12 / det, i22 = s11 / det;
    const double t11 = -(c11 * i11 + c12 * i12) / m, t12 = -(c11 * i12 + c12 * i22) / m;
    const double t21 = -(c21 * i11 + c22 * i12) / m, t22 = -(c21 * i12 + c22 * i22) / m;
    const double l11 = (1.0 - (c11 * t11 + c12 * t12)) / m;
    const double l12 = -(c11 * t21 + c12 * t22) / m;
    const double l22 = (1.0 - (c21 * t21 + c22 * t22)) / m;
    const double rows[4][4] = {
        {l11, l12, t11, t12}, {l12, l22, t21, t22}, {t11, t21, i11, i12}, {t12, t22, i12, i22}};
    std::memcpy(out, rows, sizeof rows);
  }

  // ---------------------------------------------------------------- the error map
  // FlightMPC._error_terms (TwoBodyModel.com_lever) placed on the fixed patterns: E_ = [E | e0]
  void error_terms(const double* x) {
    const double q = x[2], th = x[3];
    const double c1 = std::cos(th), s1 = std::sin(th);
    const double c2 = std::cos(th + q), s2 = std::sin(th + q);
    const double m1 = lever_[0], m2 = lever_[1];
    const double a1x = lever_[2], a1z = lever_[3], hx = lever_[4], hz = lever_[5];
    const double a2x = lever_[6], a2z = lever_[7];
    const double f1 = m1 / (m1 + m2), f2 = m2 / (m1 + m2);
    const double dx = f1 * (c1 * a1x + s1 * a1z) + f2 * (c1 * hx + s1 * hz + c2 * a2x + s2 * a2z);
    const double dz =
        f1 * (-s1 * a1x + c1 * a1z) + f2 * (-s1 * hx + c1 * hz - s2 * a2x + c2 * a2z);
    const double lx = f2 * (-s2 * a2x + c2 * a2z), lz = f2 * (-c2 * a2x - s2 * a2z);
    const double tx = f1 * (-s1 * a1x + c1 * a1z) + f2 * (-s1 * hx + c1 * hz) + lx;
    const double tz = f1 * (-c1 * a1x - s1 * a1z) + f2 * (-c1 * hx - s1 * hz) + lz;
    const double s[NTERMS] = {1.0, lx, tx, lz, tz, dx - lx * q - tx * th, dz - lz * q - tz * th};
    E_.setZero();
    double* e = E_.data();
    for (const PatternEntry& p : pattern_entries_) e[p.index] += s[p.term] * p.value;
  }

  // ---------------------------------------------------------------- the targets
  // FlightMPC.targets: the CoM reference, the balanced attitude tilted by the reference's
  // acceleration (FlightMPC.tilt), the tilt's rate by forward differences
  void check_references(const In& c_ref, const In& v_ref, const std::optional<In>& a_ref) {
    check_size(c_ref, size_t(2 * N_), "c_ref");
    check_size(v_ref, size_t(2 * N_), "v_ref");
    if (a_ref) check_size(*a_ref, size_t(2 * N_), "a_ref");
  }

  // c, v, a: (N, 2) row-major; a may be null (no accelerations: no tilt)
  void set_targets(const double* c, const double* v, const double* a) {
    for (int k = 0; k < N_; ++k) {
      goal_(k, 0) = c[2 * k];
      goal_(k, 1) = c[2 * k + 1];
      goal_(k, 2) = q_c_;
      goal_(k, 3) = theta_h_;
      goal_(k, 4) = v[2 * k];
      goal_(k, 5) = v[2 * k + 1];
      goal_(k, 6) = 0.0;
      goal_(k, 7) = 0.0;
    }
    if (a != nullptr) {
      double previous = 0.0;
      for (int k = 0; k < N_; ++k) {
        const double d = std::atan2(a[2 * k], gravity_ + a[2 * k + 1]);
        goal_(k, 2) -= d;
        goal_(k, 3) += d;
        if (k > 0) goal_(k - 1, 7) = (d - previous) / dt_;
        previous = d;
      }
      goal_(N_ - 1, 7) = 0.0;  // the last tilt is held past the horizon
      for (int k = 0; k < N_; ++k) goal_(k, 6) = -goal_(k, 7);
    }
  }

  // ---------------------------------------------------------------- the condensing
  // the model, error map and targets of a tick, condensed into H_ and g_ (Condensing's)
  void build(const double* x, const double* u_prev, const double* c, const double* v,
             const double* a) {
    const auto t0 = Clock::now();
    affine_model(x, u_prev);
    const auto t1 = Clock::now();
    linearise_us_ = std::chrono::duration<double, std::micro>(t1 - t0).count();
    set_targets(c, v, a);
    error_terms(x);
    condense_qp(x, u_prev);
    condense_us_ = us_since(t1);
  }

  // Condensing.weighted_rows and Condensing.qp: the responses S_i = F^i [[Bd, x], [0, 1]],
  // their errors Y_i = [E | e0] S_i, weighted (W^1/2 along the horizon, L^T at its end) into
  // the blocks of Gam (Gam_kj = Ew_k Y_(k-j)) and rhs (Ew_k (Y_(k+1) z-column) - Ew_k r_k);
  // H = 2 (Gam^T Gam) + the input-change cost, g = Gam^T rhs - that cost's map of u_prev,
  // then the unit scale.
  //
  // Written for a tick that runs on the caches a simulation has emptied, where every cache
  // line it touches costs: S_i and Y_i roll along the horizon (only the weighted blocks Q_i,
  // T_i are kept), and H_ gets its block lower triangle alone, scaled as it is written (the
  // polish reads no more; full_hessian() mirrors it for ProxQP and for Python). Each entry
  // of H_ gets the dense formulation's operations (twice the block, plus the cost's entry,
  // times the scale), in the same order.
  void condense_qp(const double* x, const double* u_prev) {
    const int N = N_;
    M94 S[2];  // S_i and S_(i+1)
    S[0].setZero();
    S[0].topLeftCorner<NX, NU>() = Bd_;
    for (int i = 0; i < NX; ++i) S[0](i, NU) = x[i];
    S[0](NX, NU) = 1.0;
    M84 Y;
    for (int i = 0; i <= N; ++i) {
      const M94& Si = S[i & 1];
      if (i > 0) multiply(F_, S[(i - 1) & 1], S[i & 1]);
      multiply(E_, Si, Y);
      if (i < N) {
        Q_[i] = sqrt_w_.asDiagonal() * Y.leftCols<NU>();
        multiply(LT_, Y.leftCols<NU>(), T_[i]);
      }
      if (i >= 1 && i < N)
        rhs_[i - 1] = sqrt_w_.cwiseProduct(Y.col(NU)) -
                      sqrt_w_.cwiseProduct(goal_.row(i - 1).transpose());
      if (i == N)
        rhs_[N - 1] = LT_.lazyProduct(Y.col(NU)) - LT_.lazyProduct(goal_.row(N - 1).transpose());
    }
    // Gam^T Gam by blocks: for j <= l (d = l - j), sum over the horizon rows k >= l of
    // Gam_kj^T Gam_kl = sum_{m=0}^{N-2-l} Q_(m+d)^T Q_m (rows before the end) plus the end's
    // T_(N-1-j)^T T_(N-1-l); the first sum grows as l goes down, one product a block. The
    // block (l, j) of H_ is that block transposed, times 2, plus the input-change cost's.
    // The diagonal blocks come first (d = 0): their largest entry sets the unit scale
    // 1 / max(1, max(diag H) / 2) of H and g; H_ = 1/2 unit-scaled H.
    double norm = 1.0, scale = 0.0;
    for (int d = 0; d < N; ++d) {
      M33 acc = M33::Zero();
      for (int l = N - 1; l >= d; --l) {
        const int j = l - d, m = N - 2 - l;
        if (m >= 0) acc.noalias() += Q_[m + d].transpose() * Q_[m];
        M33 block = acc;
        block.noalias() += T_[N - 1 - j].transpose() * T_[N - 1 - l];
        M33 entry = block.transpose() * 2.0;
        if (d <= ih_band_) entry += ih_block(d, j);
        if (d > 0) entry *= scale;
        H_.block<NU, NU>(NU * l, NU * j) = entry;
      }
      if (d == 0) {  // the diagonal blocks are in: the scale, and them scaled
        double top = H_(0, 0);
        for (int i = 1; i < n_; ++i) top = std::max(top, H_(i, i));
        norm = 1.0 / std::max(1.0, 0.5 * top);
        scale = 0.5 * norm;
        for (int l = 0; l < N; ++l) H_.block<NU, NU>(NU * l, NU * l) *= scale;
      }
    }
    // Gam^T rhs
    for (int j = 0; j < N; ++j) {
      Eigen::Matrix<double, NU, 1> s = T_[N - 1 - j].transpose() * rhs_[N - 1];
      for (int k = j; k < N - 1; ++k) s.noalias() += Q_[k - j].transpose() * rhs_[k];
      g_.segment<NU>(NU * j) = s;
    }
    for (int i = 0; i < n_; ++i)  // the input-change cost's map of u_prev, as a plain loop
      g_(i) -= input_gradient_(i, 0) * u_prev[0] + input_gradient_(i, 1) * u_prev[1] +
               input_gradient_(i, 2) * u_prev[2];
    g_ *= norm;
    full_ = false;
  }

  // out = A B for the tick's small fixed-size matrices, column by column as sums of A's
  // columns (each a few packets): Eigen's default for 9 x 9 by 9 x 4 (9 + 9 + 4 >= 20) is its
  // general matrix-matrix kernel with its packing, tens of kilobytes of code for a few
  // hundred products, and its lazyProduct a scalar dot product per coefficient
  template <class MA, class MB, class MO>
  static void multiply(const MA& A, const MB& B, MO& out) {
    for (int c = 0; c < B.cols(); ++c) {
      auto column = out.col(c);
      column.noalias() = A.col(0) * B(0, c);
      for (int k = 1; k < A.cols(); ++k) column.noalias() += A.col(k) * B(k, c);
    }
  }

  // the input-change cost's block (j + d, j), d <= ih_band_
  const M33& ih_block(int d, int j) const {
    // diagonal d starts after the d diagonals before it, of N, N - 1, ... blocks
    return ih_blocks_[size_t(d * N_ - d * (d - 1) / 2 + j)];
  }

  // H_ whole: its strict upper triangle mirrored from the lower one the tick writes (for
  // ProxQP, which reads the whole matrix, and for the arrays Python is given)
  const MatrixXd& full_hessian() {
    if (!full_) {
      for (int c = 1; c < n_; ++c)
        for (int r = 0; r < c; ++r) H_(r, c) = H_(c, r);
      full_ = true;
    }
    return H_;
  }

  int N_, n_;
  double dt_, q_c_, theta_h_, gravity_;
  MatrixXd basis_;
  double lever_[8];
  struct PatternEntry {
    int term, index;  // the moving term s[term]; the entry of E_'s storage (column-major)
    double value;
  };
  std::vector<PatternEntry> pattern_entries_;
  V8 sqrt_w_;
  M88 LT_;
  int ih_band_ = 0;  // the input-change cost's last nonzero block diagonal
  std::vector<M33> ih_blocks_;  // its blocks (j + d, j), d = 0..ih_band_, diagonal by diagonal
  MatrixXd input_gradient_;
  VectorXd lower_, upper_;
  // each tick's work
  M9 F_;
  M83 Bd_;
  M89 E_;
  Eigen::Matrix<double, Eigen::Dynamic, NE, Eigen::RowMajor> goal_;
  std::vector<M83> Q_, T_;
  std::vector<V8> rhs_;
  MatrixXd H_;  // the QP's (unit-scaled, halved) Hessian: the tick writes its lower triangle
  bool full_ = false;  // H_'s upper triangle mirrors the lower (full_hessian())
  VectorXd g_, guess_, plan_;
  pq::dense::QP<double> qp_;
  BoxPolish polish_;
  bool initialised_ = false;
  bool hot_start_ = true;
  double linearise_us_ = 0.0, condense_us_ = 0.0, solve_us_ = 0.0;
};

// MPCKernel.step as a CPython builtin bound to one kernel (METH_FASTCALL), called as
// tick(x, u_prev, reference) with reference = (c_ref, v_ref[, a_ref]), the tuple
// FlightMPC.step is given: the call goes from the interpreter straight into step, without
// nanobind's dispatch (its argument matching, overload and keyword machinery) and without a
// star-call's argument tuple, each of which costs microseconds on the cold caches a
// simulation leaves between two ticks. Its errors are step's, raised as nanobind raises
// them (a TypeError for an array it cannot read or of the wrong size).
PyObject* bound_step(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  PyObject* ref = nargs == 3 ? args[2] : nullptr;
  const Py_ssize_t nref = ref != nullptr && PyTuple_Check(ref) ? PyTuple_GET_SIZE(ref) : 0;
  if (nref != 2 && nref != 3) {
    PyErr_SetString(PyExc_TypeError,
                    "MPCKernel tick: (x, u_prev, (c_ref, v_ref[, a_ref])) expected");
    return nullptr;
  }
  try {
    MPCKernel* kernel = nb::inst_ptr<MPCKernel>(self);
    return kernel
        ->step(args[0], args[1], PyTuple_GET_ITEM(ref, 0), PyTuple_GET_ITEM(ref, 1),
               nref == 3 ? PyTuple_GET_ITEM(ref, 2) : Py_None)
        .release()
        .ptr();
  } catch (nb::python_error& e) {
    e.restore();
  } catch (const nb::builtin_exception& e) {
    const nb::exception_type type = e.type();
    PyErr_SetString(type == nb::exception_type::type_error    ? PyExc_TypeError
                    : type == nb::exception_type::value_error ? PyExc_ValueError
                                                              : PyExc_RuntimeError,
                    e.what());
  } catch (const std::invalid_argument& e) {
    PyErr_SetString(PyExc_ValueError, e.what());
  } catch (const std::exception& e) {
    PyErr_SetString(PyExc_RuntimeError, e.what());
  }
  return nullptr;
}

PyMethodDef bound_step_def = {
    "tick", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(&bound_step)),
    METH_FASTCALL,
    "tick(x, u_prev, (c_ref, v_ref[, a_ref])): MPCKernel.step, bound to its kernel"};

}  // namespace

NB_MODULE(_harpy_mpc, m) {
  m.doc() = "The flight MPC's tick in C++ on ProxQP's dense solver (harpy_control.flight.mpc)";
  m.attr("PROXSUITE_VERSION") = PROXSUITE_VERSION;
  m.def("status_name", &status_name, nb::arg("code"));
#ifdef HARPY_NUMPY_HEADERS
  if (_import_array() < 0) throw nb::python_error();  // numpy's C-API table
  m.attr("NUMPY_FAST_PATH") = true;
#else
  m.attr("NUMPY_FAST_PATH") = false;
#endif
  nb::class_<MPCKernel>(m, "MPCKernel")
      .def(nb::init<int, double, double, double, double, In, In, In, In, In, In, In, In, In,
                    double, double, double, int>(),
           nb::arg("N"), nb::arg("dt"), nb::arg("q_c"), nb::arg("theta_h"), nb::arg("gravity"),
           nb::arg("basis"), nb::arg("lever"), nb::arg("error_basis"), nb::arg("sqrt_w"),
           nb::arg("LT"), nb::arg("input_hessian"), nb::arg("input_gradient"),
           nb::arg("lower"), nb::arg("upper"), nb::arg("eps_abs"), nb::arg("eps_rel"),
           nb::arg("default_rho"), nb::arg("max_iter"))
      .def("reset", &MPCKernel::reset)
      .def("set_hot_start", &MPCKernel::set_hot_start, nb::arg("on"))
      .def("linearise", &MPCKernel::linearise, nb::arg("x"), nb::arg("u"))
      .def("error_map", &MPCKernel::error_map, nb::arg("x"))
      .def("targets", &MPCKernel::targets, nb::arg("c_ref"), nb::arg("v_ref"),
           nb::arg("a_ref").none() = nb::none())
      .def("condense", &MPCKernel::condense, nb::arg("x"), nb::arg("u_prev"), nb::arg("c_ref"),
           nb::arg("v_ref"), nb::arg("a_ref").none() = nb::none())
      .def("set_plan", &MPCKernel::set_plan, nb::arg("plan"))
      .def("step", &MPCKernel::step, nb::arg("x"), nb::arg("u_prev"), nb::arg("c_ref"),
           nb::arg("v_ref"), nb::arg("a_ref").none() = nb::none())
      // the same tick as a builtin bound to this kernel, tick(x, u_prev, (c, v[, a])): step
      // without nanobind's dispatch
      .def("bound_step",
           [](nb::handle self) {
             PyObject* tick = PyCFunction_New(&bound_step_def, self.ptr());  // holds self
             if (tick == nullptr) throw nb::python_error();
             return nb::steal(tick);
           })
      .def("qp_matrices", &MPCKernel::qp_matrices)
      .def("parts_us", &MPCKernel::parts_us)
      .def("iterations", &MPCKernel::iterations);
}
