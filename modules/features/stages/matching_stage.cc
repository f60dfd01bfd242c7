// matching: features -> putative matches for each selected image pair
// (exhaustive, sequential or from a list), in parallel over pairs.
#include <algorithm>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "percept/core/parallel.h"
#include "percept/core/progress.h"
#include "percept/features/matching.h"
#include "percept/stages/features.h"
#include "percept/stages/images_artifact.h"
#include "stages_internal.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(ImageList list, ReadImageList(ctx.InputPath("images")));
  const std::string dir = ctx.InputPath("features");
  PERCEPT_ASSIGN_OR_RETURN(FeatureIndex index, ReadFeatureIndex(dir));

  // The images that have features, in import order.
  std::vector<const ImportedImage*> images;
  std::vector<std::string> names;
  for (const ImportedImage& im : list.images) {
    if (index.Find(im.id) != nullptr) {
      images.push_back(&im);
      names.push_back(im.name);
    }
  }
  const auto n = static_cast<uint32_t>(images.size());
  std::vector<std::pair<uint32_t, uint32_t>> pairs;
  const std::string mode = p["pairs"];
  if (mode == "exhaustive") {
    pairs = features::ExhaustivePairs(n);
  } else if (mode == "sequential") {
    pairs = features::SequentialPairs(n, static_cast<uint32_t>(p["window"].get<int64_t>()));
  } else {
    PERCEPT_ASSIGN_OR_RETURN(pairs, features::ReadPairList(p["list"], names));
  }

  features::MatchOptions options;
  options.ratio = p["ratio"];
  options.cross_check = p["cross_check"];
  options.flann_checks = static_cast<int>(p["flann_checks"].get<int64_t>());
  PERCEPT_RETURN_IF_ERROR(options.Check());

  // Load every image's features and build its search index once.
  std::vector<features::FeatureSet> sets(n);
  std::vector<features::DescriptorIndex> indexes(n);
  const int threads = ResolveThreads(ctx.threads(), n);
  Progress load("matching: indexing", n, "images");
  PERCEPT_RETURN_IF_ERROR(ParallelFor(n, threads, [&](size_t i, int) -> Status {
    PERCEPT_RETURN_IF_ERROR(ctx.Tick());
    PERCEPT_ASSIGN_OR_RETURN(sets[i], features::ReadFeatures(dir + "/" + index.Find(images[i]->id)->file));
    indexes[i] = features::DescriptorIndex::Build(sets[i], options);
    load.Add();
    return Status::Ok();
  }));
  load.Finish();

  std::vector<features::PairMatches> results(pairs.size());
  Progress progress("matching", pairs.size(), "pairs");
  PERCEPT_RETURN_IF_ERROR(ParallelFor(pairs.size(), ResolveThreads(ctx.threads(), pairs.size()),
                                      [&](size_t k, int) -> Status {
    PERCEPT_RETURN_IF_ERROR(ctx.Tick());
    const auto [i, j] = pairs[k];
    results[k].image1 = images[i]->id;
    results[k].image2 = images[j]->id;
    results[k].matches = features::MatchFeatures(sets[i], indexes[i], sets[j], indexes[j], options);
    progress.Add();
    return Status::Ok();
  }));
  progress.Finish();

  PERCEPT_RETURN_IF_ERROR(features::WriteMatches(results, ctx.output_dir() + "/matches.bin"));
  ctx.AddOutput("matches", "matches.bin");
  std::vector<size_t> counts;
  for (const auto& r : results) counts.push_back(r.matches.size());
  std::sort(counts.begin(), counts.end());
  auto& m = ctx.metrics();
  m["pairs"] = pairs.size();
  m["pairs_with_matches"] = std::count_if(counts.begin(), counts.end(), [](size_t c) { return c > 0; });
  m["matches_median"] = counts.empty() ? 0 : counts[counts.size() / 2];
  spdlog::info("matching: {} pairs, median {} matches", pairs.size(),
               counts.empty() ? 0 : counts[counts.size() / 2]);
  return Status::Ok();
}

std::vector<std::pair<std::string, std::string>> Validate(const json& p) {
  if (p["pairs"] == "from_list" && !p.contains("list")) {
    return {{"list", "pairs: from_list needs 'list', a text file of 'NAME1 NAME2' lines"}};
  }
  return {};
}

}  // namespace

pipeline::StageDef MatchingStage() {
  pipeline::StageDef def;
  def.type = "matching";
  def.module = "features";
  def.version = 1;
  def.summary = "Matches descriptors between image pairs (ratio test, optional mutual check)";
  def.params = {
      ParamSpec::Enum("pairs", "exhaustive", {"exhaustive", "sequential", "from_list"})
          .Doc("which pairs: all, each image with the next `window` (video), or a list"),
      ParamSpec::Int("window", 10).Range(1, 100000).Doc("for sequential: how many following images"),
      ParamSpec::Path("list", pipeline::PathKind::kExistingFile)
          .Doc("for from_list: a text file of 'NAME1 NAME2' lines"),
      ParamSpec::Double("ratio", 0.8).Range(0.01, 1.0).Doc("Lowe's ratio test threshold"),
      ParamSpec::Bool("cross_check", false).Doc("keep only mutual nearest neighbours"),
      ParamSpec::Int("flann_checks", 64).Range(1, 100000)
          .Doc("kd-tree leaves visited per query (float descriptors): more is slower and more exact"),
  };
  def.inputs = {{"images", true, "image names (for from_list)"},
                {"features", true, "keypoints and descriptors"}};
  def.outputs = {{"matches", "matches.bin: putative matches per pair"}};
  def.run = Run;
  def.validate = Validate;
  return def;
}

}  // namespace percept::stages
