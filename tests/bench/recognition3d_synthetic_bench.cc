// Helper of tests/bench/recognition3d.sh: writes the synthetic scenes of
// recognition3d_data_tests (SyntheticScenes.*) to files, so that percept and
// PCL's recipe run on the same input.
//   recognition3d_synthetic_bench MESH OUT_DIR [SCENES]
// writes OUT_DIR/model.pcd (float32, as PCL reads it: 60000 points sampled on MESH with their normals,
// the tests' model), and per scene s = 0 .. SCENES-1 (default 8)
// OUT_DIR/scene_s.pcd (the simulated range scan: 1-5 models on a table, 30%
// occluded, noise 0.5% of the diameter, seed 100 + s, as the tests) and
// OUT_DIR/scene_s.json ({"objects": [{"M_model_to_scene": 4x4}, ...]}).
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "percept/cloud/io.h"
#include "percept/recognition3d/recognizer.h"
#include "percept/recognition3d/synthetic.h"

using namespace percept;

namespace {

int Fail(const std::string& what) {
  std::fprintf(stderr, "recognition3d_synthetic_bench: %s\n", what.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3 || argc > 4) {
    std::fprintf(stderr, "usage: recognition3d_synthetic_bench MESH OUT_DIR [SCENES]\n");
    return 2;
  }
  const std::string out = argv[2];
  const int scenes = argc == 4 ? std::atoi(argv[3]) : 8;
  if (scenes < 1) return Fail("SCENES must be a positive integer");
  StatusOr<cloud::Mesh> mesh = cloud::ReadMesh(argv[1]);
  if (!mesh.ok()) return Fail(mesh.status().message());
  const PointSet model = cloud::SampleMesh(*mesh, 60000, 1);
  const PointSet dense = cloud::SampleMesh(*mesh, 300000, 2);
  const double diameter = recognition3d::CloudDiameter(model);  // the tests' model.diameter
  Status st = cloud::WriteCloud(out + "/model.pcd", model);
  if (!st.ok()) return Fail(st.message());
  for (int s = 0; s < scenes; ++s) {
    recognition3d::SyntheticSceneOptions so;
    so.occlusion = 0.3;
    so.noise = 0.005;
    so.seed = 100 + static_cast<uint64_t>(s);
    auto scene = recognition3d::MakeSyntheticScene({dense}, {diameter}, so);
    if (!scene.ok()) return Fail(scene.status().message());
    const std::string base = out + "/scene_" + std::to_string(s);
    st = cloud::WriteCloud(base + ".pcd", scene->cloud);
    if (!st.ok()) return Fail(st.message());
    nlohmann::json objects = nlohmann::json::array();
    for (const recognition3d::SyntheticObject& o : scene->objects) {
      nlohmann::json m = nlohmann::json::array();
      for (int r = 0; r < 4; ++r) m.push_back({o.pose(r, 0), o.pose(r, 1), o.pose(r, 2), o.pose(r, 3)});
      objects.push_back({{"M_model_to_scene", m}, {"visible_points", o.visible_points}});
    }
    std::ofstream(base + ".json") << nlohmann::json{{"objects", objects}}.dump(1) << "\n";
    std::printf("scene %d: %zu objects, %zu points\n", s, scene->objects.size(), scene->cloud.size());
  }
  return 0;
}
