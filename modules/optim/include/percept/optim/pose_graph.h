// 3D pose graphs: reading and writing g2o / iSAM text files, and optimising
// them with Ceres (which stays inside modules/optim/src), with robust losses
// or switchable constraints on loop closures.
//
// Conventions. A vertex holds world_from_node (p_world = R p_node + t). An
// edge from -> to holds the measurement from_T_to: T_to = T_from * meas. Its
// 6x6 information matrix is in g2o order: translation first, then rotation
// (the rotation error being 2 vec(q_err), i.e. the rotation vector for small
// errors, about the x, y, z axes of the measurement frame).
//
// File formats (one record per line; blank lines and lines starting with '#'
// are skipped, except "# label: TEXT", which labels the next edge):
//   VERTEX_SE3:QUAT id x y z qx qy qz qw
//   EDGE_SE3:QUAT   i j x y z qx qy qz qw  I11 I12 .. I16 I22 .. I66
//                   (21 upper-triangular information entries, g2o order)
//   FIX id [id ...]                       vertices held constant
//   VERTEX3 id x y z roll pitch yaw        (iSAM / GTSAM text format)
//   EDGE3   i j x y z roll pitch yaw  R11 R12 .. R16 R22 .. R66
// with R = Rz(yaw) Ry(pitch) Rx(roll) and T_j = T_i * T_ij. The 21 numbers of
// EDGE3 are, as iSAM's loader reads them, the upper-triangular SQUARE-ROOT
// information matrix R (information = R^T R), in the order of the fields
// (x y z roll pitch yaw: translation first). Checked on sphere2500: its
// entries are diag(10, 10, 10, 100, 100, 25), and its measurements differ
// from the noise-free ones (sphere2500_groundtruth.txt) by standard
// deviations 0.100 m per axis and (0.010, 0.010, 0.040) rad about x, y, z,
// i.e. exactly 1/R_kk. (GTSAM's reader instead takes the numbers as the
// information matrix, rotation first; Edge3Information::kInformation reads
// them as a plain information matrix, translation first.)
//
// A file without any vertex line (sphere2500 has none) gets initial vertices
// by chaining odometry: the smallest id at the identity, then each id k from
// an edge k-1 -> k (or k -> k-1, inverted). Every id must then be consecutive.
//
// Errors name file:line:col and what was expected: a wrong field count, a
// number that does not parse or is not finite, a quaternion whose norm is
// not 1 within 1e-3 (smaller deviations are normalised), a duplicate vertex,
// an edge to an unknown vertex or from a vertex to itself, an information
// matrix that is not positive definite.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "percept/core/pose.h"
#include "percept/core/status.h"

namespace percept::optim {

using Matrix6d = Eigen::Matrix<double, 6, 6>;

struct PoseGraphVertex {
  int64_t id = 0;
  Rigid3 world_from_node;
  bool fixed = false;  // held constant by the optimiser
};

struct PoseGraphEdge {
  int64_t from = 0;
  int64_t to = 0;
  Rigid3 measurement;  // from_T_to: T_to = T_from * measurement
  // g2o order (translation, rotation); symmetric positive definite.
  Matrix6d information = Matrix6d::Identity();
  // Not between consecutive ids (|to - from| != 1). Robust losses and
  // switches apply to these edges only.
  bool loop_closure = false;
  std::string label;  // optional, for people (written as "# label: ...")
};

struct PoseGraph {
  std::vector<PoseGraphVertex> vertices;
  std::vector<PoseGraphEdge> edges;

  // Index into `vertices` of the vertex `id`; linear search.
  std::optional<size_t> FindVertex(int64_t id) const;
};

// True when an edge from -> to is not odometry (|to - from| != 1).
bool IsLoopClosure(int64_t from, int64_t to);

// kInvalidArgument naming the vertex or edge (by index and ids): duplicate
// vertex ids, an edge naming an unknown vertex or joining a vertex to itself,
// a non-finite value, a quaternion whose norm is not 1 within 1e-3, an
// information matrix that is not symmetric (1e-9 relative) positive definite.
Status CheckPoseGraph(const PoseGraph& graph);

enum class Edge3Information {
  kSqrtInformation,  // iSAM: the 21 numbers are R, information = R^T R
  kInformation,      // the 21 numbers are the information (translation first)
};

struct ReadPoseGraphOptions {
  Edge3Information edge3_information = Edge3Information::kSqrtInformation;
};

// Reads g2o (VERTEX_SE3:QUAT, EDGE_SE3:QUAT, FIX) and iSAM (VERTEX3, EDGE3)
// records; both may be mixed in one file. kNotFound / kIoError when the file
// cannot be read, kParseError (file:line:col: ...) for malformed content,
// including an empty graph (no edges and no vertices).
StatusOr<PoseGraph> ReadPoseGraph(const std::string& path,
                                  const ReadPoseGraphOptions& options = {});

// Writes VERTEX_SE3:QUAT, then one FIX line per fixed vertex, then
// EDGE_SE3:QUAT (each preceded by "# label: ..." when it has a label), every
// number with 17 significant digits (reading it back gives the same doubles).
// Atomic. kInvalidArgument when CheckPoseGraph fails.
Status WritePoseGraph(const std::string& path, const PoseGraph& graph);

// What keeps one wrong loop closure from bending the map.
enum class LoopClosureRobustness {
  kNone,    // plain least squares
  kHuber,   // Huber loss on the whitened residual, scale = loss_scale
  kCauchy,  // Cauchy loss on the whitened residual, scale = loss_scale
  // Switchable constraints (Sünderhauf & Protzel, IROS 2012): per loop
  // closure a switch s in [0, 1] (starting at 1) multiplies its whitened
  // residual r, and a prior (1 - s) / switch_prior_sigma keeps it on. For
  // fixed poses the optimum is s = 1 / (1 + sigma^2 |r|^2): s < 0.5 exactly
  // when |r| > 1 / sigma.
  kSwitchable,
};

// "none", "huber", "cauchy", "switchable".
const char* LoopClosureRobustnessName(LoopClosureRobustness r);
std::optional<LoopClosureRobustness> LoopClosureRobustnessFromName(
    const std::string& name);

struct PoseGraphOptions {
  int max_iterations = 100;  // >= 0
  double function_tolerance = 1e-6;
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-8;
  int num_threads = 0;  // 0 = all cores
  LoopClosureRobustness loop_closure_robustness = LoopClosureRobustness::kNone;
  // Huber / Cauchy scale on the whitened residual norm (in standard
  // deviations); > 0. A loop closure counts as rejected when its final
  // whitened residual exceeds 3 * loss_scale. Cauchy is not convex: from a
  // drifted initial estimate a small scale also switches off good loop
  // closures (in the tests, scale 1 lost 14 of 21 good ones, scale 5 none);
  // kSwitchable did not have that problem there.
  double loss_scale = 1.0;
  // Standard deviation of the switch prior; > 0. The default 0.2 rejects
  // (s < 0.5) a loop closure whose whitened residual exceeds 5, which a
  // correct 6-dof constraint does with probability 3e-4.
  double switch_prior_sigma = 0.2;
  // Polled once per iteration; true stops the solve and OptimizePoseGraph
  // returns kCancelled (the graph then holds the last iterate).
  std::function<bool()> cancelled;

  // kInvalidArgument naming the field: a negative iteration or thread
  // count, a tolerance that is negative or not finite, a scale or sigma
  // that is not finite and > 0, an enum out of range.
  Status Check() const;
};

struct LoopClosureReport {
  size_t edge = 0;  // index into PoseGraph::edges
  int64_t from = 0, to = 0;
  // Final switch value (kSwitchable), or the loss's weight rho'(|r|^2)
  // (kHuber, kCauchy), or 1 (kNone).
  double weight = 1.0;
  double residual = 0.0;  // final whitened residual |r| (before s or loss)
  bool rejected = false;  // s < 0.5; for a loss |r| > 3 * loss_scale
};

struct PoseGraphSummary {
  // 0.5 * sum of squared (robustified, switched) residuals, plus the switch
  // priors (Ceres' convention).
  double initial_cost = 0.0, final_cost = 0.0;
  int iterations = 0;  // Ceres' iterations, without the initial evaluation
  double time_s = 0.0;
  bool converged = false;   // Ceres reported convergence
  bool usable = false;      // converged or hit the iteration limit
  std::string termination;  // Ceres' message
  std::string solver;       // e.g. "SPARSE_NORMAL_CHOLESKY (SUITE_SPARSE)"
  int num_threads = 0;
  size_t num_vertices = 0, num_edges = 0;
  std::vector<int64_t> fixed_vertices;  // the gauge: fixed ones, else the first
  std::vector<LoopClosureReport> loop_closures;  // in edge order
  size_t num_rejected = 0;
};

// Optimises the vertex poses in place (quaternions are re-normalised).
// Gauge: the fixed vertices are held constant; when none is fixed, the first
// vertex (graph->vertices[0]) is. A graph that falls apart into pieces not
// anchored by a fixed vertex has no unique solution: kFailedPrecondition
// naming the number of connected components and a vertex of an unanchored
// one (nothing is changed). Other errors: kInvalidArgument for bad options
// or a graph that fails CheckPoseGraph, kFailedPrecondition for a graph
// without edges, kCancelled. A numerical failure of Ceres is not an error:
// the summary says usable = false, with Ceres' message.
StatusOr<PoseGraphSummary> OptimizePoseGraph(
    PoseGraph* graph, const PoseGraphOptions& options = {});

// The whitened residual |L^T e| of `edge` for the current vertex poses,
// where e = [t; 2 vec(q)] of meas^-1 * (T_from^-1 T_to) (q with w >= 0) and
// L L^T = information. kInvalidArgument for an unknown vertex.
StatusOr<double> WhitenedEdgeResidual(const PoseGraph& graph,
                                      const PoseGraphEdge& edge);

}  // namespace percept::optim
