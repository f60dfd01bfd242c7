// import_images: a folder (or a text list) of images -> the `images` artifact.
// Reads each image's header for its size; unreadable files are skipped with a
// warning naming the file and the reason; fails only if none is readable.
#include <algorithm>
#include <filesystem>
#include <fstream>

#include <spdlog/spdlog.h>

#include "percept/stages/exif.h"
#include "percept/stages/images_artifact.h"
#include "percept/core/atomic_file.h"
#include "percept/core/image_header.h"
#include "percept/core/progress.h"
#include "percept/core/strings.h"
#include "stages_internal.h"

namespace percept::stages {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using pipeline::ParamSpec;

std::vector<std::string> ModelNames() {
  std::vector<std::string> names;
  for (const auto& m : CameraModels()) names.push_back(m.name);
  return names;
}

// (name, absolute path) of every candidate image, sorted by name.
StatusOr<std::vector<std::pair<std::string, std::string>>> ListImages(const std::string& path,
                                                                       bool recursive) {
  std::vector<std::pair<std::string, std::string>> out;
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    // Names are relative to the folder as listed: a symbolic link keeps its
    // own name (fs::relative would resolve it to its target's path).
    std::string base = path;
    while (base.size() > 1 && base.back() == '/') base.pop_back();
    auto add = [&](const fs::directory_entry& de) {
      if (de.is_regular_file() && HasImageExtension(de.path().string())) {
        out.emplace_back(de.path().lexically_relative(base).generic_string(), de.path().string());
      }
    };
    if (recursive) {
      for (const auto& de : fs::recursive_directory_iterator(path, ec)) add(de);
    } else {
      for (const auto& de : fs::directory_iterator(path, ec)) add(de);
    }
    if (ec) return IoError(path + ": cannot list folder: " + ec.message());
  } else {
    // A text file: one image path per line, relative to the list's folder;
    // blank lines and '#' comments are ignored.
    std::ifstream in(path);
    if (!in) return IoError(path + ": cannot open the image list");
    const fs::path base = fs::path(path).parent_path();
    std::string line;
    while (std::getline(in, line)) {
      while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
      if (line.empty() || line[0] == '#') continue;
      fs::path p(line);
      out.emplace_back(line, (p.is_absolute() ? p : base / p).lexically_normal().string());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  const std::string path = p["path"];
  PERCEPT_ASSIGN_OR_RETURN(auto candidates, ListImages(path, p["recursive"].get<bool>()));
  const int64_t max_images = p["max_images"];
  if (max_images > 0 && static_cast<int64_t>(candidates.size()) > max_images) {
    candidates.resize(static_cast<size_t>(max_images));
  }
  if (candidates.empty()) {
    return FailedPrecondition(path + ": no image files (.jpg, .png, .bmp, .pnm, .tif) found");
  }

  ImageList list;
  Progress progress("import_images", candidates.size(), "images");
  for (const auto& [name, abs] : candidates) {
    PERCEPT_RETURN_IF_ERROR(ctx.Tick());
    auto header = ReadImageHeader(abs);
    progress.Add();
    if (!header.ok()) {
      spdlog::warn("skipping {}", header.status().message());
      list.skipped.emplace_back(abs, header.status().message());
      continue;
    }
    ImportedImage im;
    im.id = static_cast<uint32_t>(list.images.size() + 1);
    im.name = name;
    im.path = abs;
    im.width = header->width;
    im.height = header->height;
    list.images.push_back(im);
  }
  progress.Finish();
  if (list.images.empty()) {
    return FailedPrecondition(path + ": none of the " + std::to_string(candidates.size()) +
                              " image files could be read (first: " + list.skipped[0].second + ")");
  }

  // Cameras: intrinsics from the config; else the EXIF focal length (35 mm
  // equivalent) with the principal point at the centre; else the prior
  // f = 1.2 max(w, h), as COLMAP does.
  const json& cam = p["camera"];
  const CameraModelId model = *CameraModelFromName(cam["model"].get<std::string>());
  const std::vector<double> given = cam.value("params", std::vector<double>{});
  const bool single = cam["single"];
  const bool use_exif = cam["exif"];
  auto make_camera = [&](uint32_t id, const ImportedImage& im) {
    ImportedCamera ic;
    Camera& c = ic.camera;
    c.id = CameraId(id);
    c.model = model;
    c.width = im.width;
    c.height = im.height;
    if (!given.empty()) {
      c.params = given;
      ic.focal_source = "config";
      return ic;
    }
    double f = 1.2 * std::max(im.width, im.height);
    if (use_exif) {
      if (auto exif = ReadExifFocal(im.path, im.width, im.height)) {
        f = exif->focal_px;
        ic.focal_source = "exif";
        spdlog::debug("{}: EXIF focal {:.1f} px from {} ({})", im.path, f, exif->source, exif->camera);
      }
    }
    const double cx = im.width / 2.0, cy = im.height / 2.0;
    c.params = CameraParamsFromPinhole(model, f, f, cx, cy);
    return ic;
  };
  if (single) {
    const ImportedImage& first = list.images.front();
    for (const ImportedImage& im : list.images) {
      if (im.width != first.width || im.height != first.height) {
        return FailedPrecondition("camera.single is true but " + im.path + " is " +
                                  std::to_string(im.width) + "x" + std::to_string(im.height) +
                                  " while " + first.path + " is " + std::to_string(first.width) +
                                  "x" + std::to_string(first.height) +
                                  "; set camera.single: false");
      }
    }
    list.cameras.push_back(make_camera(1, first));
    for (ImportedImage& im : list.images) im.camera_id = 1;
  } else {
    for (ImportedImage& im : list.images) {
      im.camera_id = im.id;
      list.cameras.push_back(make_camera(im.id, im));
    }
  }
  size_t known = 0;
  for (const auto& c : list.cameras) known += c.KnownIntrinsics() ? 1 : 0;

  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir() + "/images.json", ImageListToJson(list)));
  ctx.AddOutput("images", "images.json");
  ctx.metrics()["images"] = list.images.size();
  ctx.metrics()["skipped"] = list.skipped.size();
  ctx.metrics()["cameras"] = list.cameras.size();
  ctx.metrics()["cameras_with_known_focal"] = known;
  spdlog::info("import_images: {} images, {} skipped, {} camera(s), {} with a known focal length",
               list.images.size(), list.skipped.size(), list.cameras.size(), known);
  return Status::Ok();
}

std::vector<std::pair<std::string, std::string>> Validate(const json& p) {
  std::vector<std::pair<std::string, std::string>> errors;
  const json& cam = p["camera"];
  const auto model = CameraModelFromName(cam["model"].get<std::string>());
  if (model && cam.contains("params")) {
    const size_t n = cam["params"].size();
    const CameraModelInfo& info = GetCameraModelInfo(*model);
    if (static_cast<int>(n) != info.num_params) {
      errors.emplace_back("camera.params", std::string("model ") + info.name + " takes " +
                                               std::to_string(info.num_params) + " parameters (" +
                                               info.param_names + "), got " + std::to_string(n));
    }
  }
  return errors;
}

}  // namespace

pipeline::StageDef ImportImagesStage() {
  pipeline::StageDef def;
  def.type = "import_images";
  def.module = "core";
  def.version = 2;  // 2: symbolic links keep their own names
  def.summary = "Imports a folder or list of images: names, sizes and cameras";
  def.params = {
      ParamSpec::Path("path", pipeline::PathKind::kExistingPath)
          .Required()
          .Doc("a folder of images, or a text file listing one image path per line"),
      ParamSpec::Bool("recursive", false).Doc("also take images from subfolders"),
      ParamSpec::Int("max_images", 0).Min(0).Doc("import at most this many (by name); 0 = all"),
      ParamSpec::Object(
          "camera",
          {ParamSpec::Enum("model", "SIMPLE_RADIAL", ModelNames())
               .Doc("camera model, with COLMAP's name and parameter order"),
           ParamSpec::DoubleList("params").Optional().Doc(
               "intrinsics in the model's order; absent = EXIF focal or the prior f = 1.2 max(w, h), centred"),
           ParamSpec::Bool("single", false).Doc("all images share one camera"),
           ParamSpec::Bool("exif", true)
               .Doc("without params, take the focal length from EXIF (35 mm equivalent) when present")})
          .Doc("camera model and intrinsics"),
  };
  def.outputs = {{"images", "images.json: image names, paths, sizes, cameras"}};
  def.run = Run;
  def.validate = Validate;
  return def;
}

}  // namespace percept::stages
