// Row-major 2D grids shared by the distance transforms, filter responses and
// part inference. Row index = y, column index = x.
#pragma once

#include <cstdint>

#include <Eigen/Core>

namespace percept::recognition2d {

using Grid = Eigen::Array<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using IndexGrid = Eigen::Array<int32_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Mask = Eigen::Array<uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

}  // namespace percept::recognition2d
