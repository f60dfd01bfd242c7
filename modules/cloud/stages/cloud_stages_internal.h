// Shared by the cloud stage adapters: the `cloud` artifact is one binary PLY
// file (float64 positions in world coordinates plus every attribute present).
#pragma once

#include <string>

#include "percept/cloud/io.h"
#include "percept/cloud/normals.h"
#include "percept/core/point_set.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

pipeline::StageDef LoadCloudStage();
pipeline::StageDef FilterStage();
pipeline::StageDef NormalsStage();
pipeline::StageDef AttributesStage();
pipeline::StageDef RegisterStage();
pipeline::StageDef SegmentStage();
pipeline::StageDef CompareStage();
pipeline::StageDef FitPrimitivesStage();
pipeline::StageDef ExportCloudStage();

// The cloud feeding input `slot` of the running stage.
StatusOr<PointSet> ReadCloudInput(const pipeline::StageContext& ctx, const std::string& slot);
// Writes `points` as OUTPUT_DIR/`file` and registers it as a `cloud` artifact.
Status WriteCloudOutput(pipeline::StageContext& ctx, const PointSet& points,
                        const std::string& file = "cloud.ply");
// `points` moved by the world transform t (positions and normals; the origin
// is kept).
PointSet TransformedCloud(const PointSet& points, const Eigen::Matrix4d& t);
// Estimates normals (20 neighbours) when `points` has none.
Status EnsureNormals(PointSet* points, int threads);
using pipeline::Vec3;  // a parameter [x, y, z] as a vector

// A `format` parameter (auto, ply, pcd, xyz) as the cloud module's format.
cloud::CloudFormat CloudFormatParam(const std::string& format);
// The neighbourhood parameters k, radius and viewpoint (optional) of the
// running stage, with its thread count, checked.
StatusOr<cloud::NormalOptions> NormalOptionsFromParams(const pipeline::StageContext& ctx);
// Point count and world bounding box, for metrics.
void AddCloudMetrics(const PointSet& points, nlohmann::json* metrics);

}  // namespace percept::stages
