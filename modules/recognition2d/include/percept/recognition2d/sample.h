// Sampling object hypotheses from the posterior of a star part model
// (Felzenszwalb & Huttenlocher 2005, section 6): with the model's scores read
// as log-likelihoods at inverse temperature beta and its quadratic springs as
// Gaussians, the sum-product message of a part is a Gaussian convolution of
// exp(beta * response), computed in linear time by repeated box filters. Root
// placements are drawn from the resulting marginal (over every component and
// level), then each part from its conditional given the root: K diverse
// hypotheses for a hypothesize-and-verify step, rather than the one MAP.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "percept/core/status.h"
#include "percept/recognition2d/detect.h"
#include "percept/recognition2d/grid.h"
#include "percept/recognition2d/hog.h"
#include "percept/recognition2d/part_model.h"

namespace percept::recognition2d {

struct SampleOptions {
  int samples = 20;          // hypotheses drawn (distinct root placements)
  double beta = 1.0;         // inverse temperature: larger = closer to the MAP
  int box_passes = 3;        // box filters per Gaussian (3: within a few % of it)
  uint64_t seed = 0;
};

// The message (1 / beta) log sum_q exp(beta (R(q) - def(x - q))) for every x,
// with def(t) = ax tx^2 + bx tx + ay ty^2 + by ty, by box filters: each axis'
// kernel exp(-beta (a t^2 + b t)) is a Gaussian of variance 1 / (2 beta a)
// centred at -b / (2a) (rounded to a whole cell), times its integral.
// -infinity in R is allowed (no mass).
Grid SumProductMessage(const Grid& response, const std::array<double, 4>& deformation, double beta,
                       int box_passes);

// The same by direct summation, O(n^2) (for tests and small grids).
Grid SumProductMessageExact(const Grid& response, const std::array<double, 4>& deformation,
                            double beta);

// K hypotheses drawn from the posterior. Detection::score is the root
// placement's log marginal (1 / beta units, parts summed out); parts hold the
// sampled placements. Star components only (every part's parent is the root).
StatusOr<std::vector<Detection>> SamplePosterior(const PartModel& model, const FeaturePyramid& pyramid,
                                                 const SampleOptions& options);

}  // namespace percept::recognition2d
