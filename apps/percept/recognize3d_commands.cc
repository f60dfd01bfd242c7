#include "recognize3d_commands.h"

#include <filesystem>
#include <iostream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "command_util.h"
#include "percept/core/strings.h"
#include "percept/recognition3d/model_io.h"
#include "percept/recognition3d/recognizer.h"

namespace percept::app {

namespace fs = std::filesystem;

int RunTrain3d(const Train3dArgs& args) {
  std::error_code ec;
  if (!fs::exists(args.models, ec)) {
    std::cerr << "percept train-3d: --models " << args.models << ": no such file or folder\n";
    return 2;
  }
  if (fs::is_directory(args.out, ec)) {
    std::cerr << "percept train-3d: --out " << args.out << ": is a folder, expected a file name\n";
    return 2;
  }
  auto units = cloud::UnitsFromName(args.units);
  auto descriptor = recognition3d::DescriptorTypeFromName(args.descriptor);
  auto keypoints = recognition3d::KeypointMethodFromName(args.keypoints);
  for (const Status& s : {units.status(), descriptor.status(), keypoints.status()}) {
    if (!s.ok()) {
      std::cerr << "percept train-3d: " << s.message() << "\n";
      return 2;
    }
  }
  auto files = recognition3d::ModelFiles(args.models);
  if (!files.ok()) {
    std::cerr << "percept train-3d: " << files.status().message() << "\n";
    return 2;
  }
  recognition3d::ModelOptions options;
  options.descriptor = *descriptor;
  options.keypoints = *keypoints;
  options.keypoint_radius = args.keypoint_radius;
  options.descriptor_radius = args.descriptor_radius;
  options.threads = args.threads;
  std::vector<std::string> warnings;
  auto models = recognition3d::BuildModels(*files, *units, options, &warnings);
  for (const std::string& w : warnings) std::cerr << "percept train-3d: warning: " << w << "\n";
  if (!models.ok()) {
    std::cerr << "percept train-3d: " << models.status().message() << "\n";
    return 1;
  }
  if (args.global_descriptor != "none") {
    recognition3d::ViewOptions views;
    views.subdivisions = args.view_subdivisions;
    const auto type = recognition3d::GlobalDescriptorTypeFromName(args.global_descriptor);
    if (!type.ok()) {
      std::cerr << "percept train-3d: " << type.status().message() << "\n";
      return 2;
    }
    for (recognition3d::Model& m : *models) {
      // A model too small for its views still serves the local strategy.
      if (Status s = recognition3d::BuildModelViews(&m, views, *type, args.threads); !s.ok()) {
        std::cerr << "percept train-3d: warning: no views stored for '" << m.name
                  << "': " << s.message() << "\n";
      }
    }
  }
  if (Status s = recognition3d::WriteModelLibrary(args.out, *models); !s.ok()) {
    std::cerr << "percept train-3d: " << s.message() << "\n";
    return 1;
  }
  for (const auto& m : *models) {
    std::cout << m.name << ": " << m.surface.size() << " surface points, " << m.keypoints.size()
              << " keypoints, " << m.descriptors.NumValid() << " "
              << recognition3d::DescriptorTypeName(m.options.descriptor)
              << " descriptors, " << m.views.size() << " views ("
              << m.view_descriptors.cols() << " "
              << (m.views.empty() ? "none" : recognition3d::GlobalDescriptorTypeName(m.view_descriptor))
              << " descriptors), diameter " << m.diameter << " m\n";
  }
  std::cout << "library " << args.out << " (version " << recognition3d::kModelLibraryVersion
            << ", " << models->size() << " models)\n";
  return 0;
}

std::string RecognizeConfigYaml(const RecognizeArgs& args, std::string* error) {
  *error = MissingFile({{"--scene", args.scene}});
  if (!error->empty()) return "";
  std::error_code ec;
  if (!fs::exists(args.models, ec)) {
    *error = "--models " + args.models + ": no such file or folder";
    return "";
  }
  if (args.method == "global" && args.viewpoint == "outward") {
    *error = "--method global needs the sensor's position (--viewpoint x,y,z): its rendered views "
             "are what a sensor sees";
    return "";
  }
  if (fs::exists(args.out, ec) && !fs::is_directory(args.out, ec)) {
    *error = "--out " + args.out + ": exists and is not a folder";
    return "";
  }
  std::ostringstream rec;
  rec << "{models: " << Quote(fs::absolute(args.models).string()) << ", units: " << args.units
      << ", keypoints: " << args.keypoints << ", descriptor: " << args.descriptor;
  if (args.viewpoint == "outward") {
    rec << ", orientation: outward";
  } else {
    std::stringstream in(args.viewpoint);
    std::string item;
    std::vector<double> v;
    while (std::getline(in, item, ',')) {
      try {
        size_t used = 0;
        v.push_back(std::stod(item, &used));
        if (used != item.size()) throw std::invalid_argument(item);
      } catch (const std::exception&) {
        *error = "--viewpoint '" + args.viewpoint +
                 "': expected x,y,z (three numbers, scene coordinates) or 'outward'";
        return "";
      }
    }
    if (v.size() != 3) {
      *error = "--viewpoint '" + args.viewpoint +
               "': expected x,y,z (three numbers, scene coordinates) or 'outward'";
      return "";
    }
    rec << ", viewpoint: [" << FormatDouble17(v[0]) << ", " << FormatDouble17(v[1]) << ", "
        << FormatDouble17(v[2]) << "]";
  }
  rec << ", keypoint_radius: " << FormatDouble17(args.keypoint_radius)
      << ", scene_keypoint_radius: " << FormatDouble17(args.scene_keypoint_radius)
      << ", descriptor_radius: " << FormatDouble17(args.descriptor_radius)
      << ", method: " << args.method << ", global_descriptor: " << args.global_descriptor
      << ", view_subdivisions: " << args.view_subdivisions << ", grouping: " << args.grouping << "}";
  std::ostringstream y;
  y << "# Generated by `percept recognize`; rerun with `percept run` on this file.\n"
    << "version: 1\n"
    << "stages:\n"
    << "  - load_cloud: {path: " << Quote(fs::absolute(args.scene).string())
    << ", units: " << args.scene_units << "}\n"
    << "  - recognize_3d: " << rec.str() << "\n";
  return y.str();
}

int FinishRecognize(const RecognizeArgs& args, const pipeline::RunReport& report) {
  const pipeline::StageRecord* st = FindStage(report, "recognize_3d", "percept recognize");
  if (st == nullptr) return 1;
  const fs::path out = fs::absolute(args.out).lexically_normal();
  const std::string dir = fs::path(OutputPath(report, *st, "detections")).parent_path().string();
  if (!CopyFolderFiles(dir, out, "percept recognize")) return 1;
  const auto& m = st->metrics;
  std::cout << "recognize_3d: " << m.value("detections", 0) << " detections of "
            << m.value("hypotheses", 0) << " hypotheses (" << m.value("models", 0)
            << " models, scene " << m.value("scene_points", 0) << " points, "
            << (args.method == "global" ? m.value("scene_clusters", 0) : m.value("scene_keypoints", 0))
            << (args.method == "global" ? " clusters)\n" : " keypoints)\n");
  for (const auto& f : m.value("found", nlohmann::json::array())) {
    std::cout << "  " << f.value("model", std::string()) << "  score "
              << f.value("score", 0.0) << "\n";
  }
  std::cout << "results in " << out.string() << " (detections.json, scene_detections.ply)\n";
  return 0;
}

}  // namespace percept::app
