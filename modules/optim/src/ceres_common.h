// Private helpers shared by the Ceres problems of this module: losses, the
// linear solver choice, solver options and a progress/cancel callback.
#pragma once

#include <ceres/ceres.h>

#include <functional>
#include <memory>
#include <string>

#include "percept/optim/bundle_adjustment.h"

namespace percept::optim::internal {

// nullptr for kTrivial (Ceres' convention for the squared loss). The caller
// hands it to the problem, which takes ownership.
ceres::LossFunction* MakeLoss(LossType loss, double scale);

struct SolverChoice {
  ceres::LinearSolverType linear_solver = ceres::DENSE_SCHUR;
  ceres::SparseLinearAlgebraLibraryType sparse_library = ceres::SUITE_SPARSE;
  ceres::PreconditionerType preconditioner = ceres::JACOBI;
  std::string
      name;  // for reports: "DENSE_SCHUR", "SPARSE_SCHUR (SUITE_SPARSE)", ...
};

// `schur` is false when the problem has no block to eliminate or nothing
// left after elimination (then sparse normal Cholesky, or dense QR when no
// sparse library exists).
SolverChoice ChooseSolver(BundleAdjustmentOptions::Solver requested,
                          size_t num_images, bool schur);

// Logs each iteration (debug level) and polls options.cancelled.
class ProgressCallback : public ceres::IterationCallback {
 public:
  ProgressCallback(std::string tag, std::function<bool()> cancelled)
      : tag_(std::move(tag)), cancelled_(std::move(cancelled)) {}
  ceres::CallbackReturnType operator()(
      const ceres::IterationSummary& summary) override;
  bool was_cancelled() const { return was_cancelled_; }

 private:
  std::string tag_;
  std::function<bool()> cancelled_;
  bool was_cancelled_ = false;
};

// Solver options from ours (tolerances, iterations, threads, linear solver):
// `options` is any of our option structs with max_iterations and the
// function / gradient / parameter tolerances (bundle adjustment, pose
// graphs). `callback` must outlive the solve.
template <class Options>
ceres::Solver::Options MakeSolverOptions(const Options& options, const SolverChoice& choice,
                                         int num_threads, ProgressCallback* callback) {
  ceres::Solver::Options o;
  o.linear_solver_type = choice.linear_solver;
  o.sparse_linear_algebra_library_type = choice.sparse_library;
  o.preconditioner_type = choice.preconditioner;
  o.max_num_iterations = options.max_iterations;
  o.function_tolerance = options.function_tolerance;
  o.gradient_tolerance = options.gradient_tolerance;
  o.parameter_tolerance = options.parameter_tolerance;
  o.num_threads = num_threads;
  o.minimizer_progress_to_stdout = false;
  o.logging_type = ceres::SILENT;
  if (callback != nullptr) o.callbacks.push_back(callback);
  return o;
}

// Copies Ceres' outcome into the report: success, message, costs,
// iterations (without the evaluation at the start) and time.
void FillReport(const ceres::Solver::Summary& summary, BundleAdjustmentReport* report);

}  // namespace percept::optim::internal
