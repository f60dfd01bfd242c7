#include "ceres_common.h"

#include <spdlog/spdlog.h>

namespace percept::optim::internal {

ceres::LossFunction* MakeLoss(LossType loss, double scale) {
  switch (loss) {
    case LossType::kTrivial:
      return nullptr;
    case LossType::kSoftL1:
      return new ceres::SoftLOneLoss(scale);
    case LossType::kHuber:
      return new ceres::HuberLoss(scale);
    case LossType::kCauchy:
      return new ceres::CauchyLoss(scale);
  }
  return nullptr;
}

namespace {

bool SparseAvailable(ceres::SparseLinearAlgebraLibraryType* library) {
  for (auto candidate :
       {ceres::SUITE_SPARSE, ceres::EIGEN_SPARSE, ceres::CX_SPARSE}) {
    if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(candidate)) {
      *library = candidate;
      return true;
    }
  }
  return false;
}

}  // namespace

SolverChoice ChooseSolver(BundleAdjustmentOptions::Solver requested,
                          size_t num_images, bool schur) {
  using Solver = BundleAdjustmentOptions::Solver;
  SolverChoice c;
  const bool sparse = SparseAvailable(&c.sparse_library);
  const std::string library =
      ceres::SparseLinearAlgebraLibraryTypeToString(c.sparse_library);
  if (!schur) {
    if (sparse) {
      c.linear_solver = ceres::SPARSE_NORMAL_CHOLESKY;
      c.name = "SPARSE_NORMAL_CHOLESKY (" + library + ")";
    } else {
      c.linear_solver = ceres::DENSE_QR;
      c.name = "DENSE_QR";
    }
    return c;
  }
  Solver s = requested;
  if (s == Solver::kAuto) {
    s = num_images <= 50 ? Solver::kDenseSchur
                         : (num_images <= 1000 ? Solver::kSparseSchur
                                               : Solver::kIterativeSchur);
  }
  if (s == Solver::kSparseSchur && !sparse) s = Solver::kIterativeSchur;
  switch (s) {
    case Solver::kAuto:
    case Solver::kDenseSchur:
      c.linear_solver = ceres::DENSE_SCHUR;
      c.name = "DENSE_SCHUR";
      break;
    case Solver::kSparseSchur:
      c.linear_solver = ceres::SPARSE_SCHUR;
      c.name = "SPARSE_SCHUR (" + library + ")";
      break;
    case Solver::kIterativeSchur:
      c.linear_solver = ceres::ITERATIVE_SCHUR;
      c.preconditioner = ceres::SCHUR_JACOBI;
      c.name = "ITERATIVE_SCHUR (SCHUR_JACOBI)";
      break;
  }
  return c;
}

ceres::CallbackReturnType ProgressCallback::operator()(
    const ceres::IterationSummary& s) {
  spdlog::debug(
      "{}: iteration {:3d}  cost {:.6e}  change {:.3e}  |gradient| {:.3e}  "
      "|step| {:.3e}{}",
      tag_, s.iteration, s.cost, s.cost_change, s.gradient_max_norm,
      s.step_norm, s.step_is_successful ? "" : "  (step rejected)");
  if (cancelled_ && cancelled_()) {
    was_cancelled_ = true;
    return ceres::SOLVER_ABORT;
  }
  return ceres::SOLVER_CONTINUE;
}

void FillReport(const ceres::Solver::Summary& summary, BundleAdjustmentReport* report) {
  report->success = summary.IsSolutionUsable();
  report->termination = summary.message;
  report->initial_cost = summary.initial_cost;
  report->final_cost = summary.final_cost;
  // summary.iterations starts with the evaluation at the initial point.
  report->iterations =
      summary.iterations.empty() ? 0 : static_cast<int>(summary.iterations.size()) - 1;
  report->time_s = summary.total_time_in_seconds;
}

}  // namespace percept::optim::internal
