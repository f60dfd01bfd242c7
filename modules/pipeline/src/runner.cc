#include "percept/pipeline/runner.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>

#include <spdlog/spdlog.h>

#include "percept/core/atomic_file.h"
#include "percept/core/hash.h"
#include "percept/core/strings.h"

namespace percept::pipeline {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::atomic<bool> g_cancel{false};

std::string NowUtc() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

double CpuSeconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

// Resets the kernel's peak-RSS counter so that each stage reports its own.
void ResetPeakRss() {
  std::ofstream f("/proc/self/clear_refs");
  if (f) f << "5";
}

double PeakRssMb() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  }
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / 1024.0;
}

json ArtifactJson(const Artifact& a) {
  return {{"kind", a.kind}, {"path", a.path}, {"hash", a.hash}, {"producer", a.producer}};
}

Artifact ArtifactFromJson(const json& j) {
  Artifact a;
  a.kind = j.value("kind", "");
  a.path = j.value("path", "");
  a.hash = j.value("hash", "");
  a.producer = j.value("producer", "");
  return a;
}

// A cheap fingerprint of external inputs (files and folders named by path
// parameters): names, sizes and modification times, so that adding an image
// to an input folder invalidates the cache.
void Fingerprint(const std::vector<ParamSpec>& specs, const json& params, Sha256* h) {
  for (const ParamSpec& s : specs) {
    if (!params.contains(s.name)) continue;
    const json& v = params[s.name];
    if (s.type == ParamType::kObject && v.is_object()) Fingerprint(s.fields, v, h);
    if (s.type != ParamType::kPath || !v.is_string()) continue;
    const fs::path p(v.get<std::string>());
    std::error_code ec;
    auto add = [&](const fs::path& file) {
      std::error_code e2;
      const auto size = fs::file_size(file, e2);
      const auto mtime = fs::last_write_time(file, e2).time_since_epoch().count();
      h->Update(file.string() + "|" + std::to_string(size) + "|" + std::to_string(mtime) + "\n");
    };
    if (fs::is_directory(p, ec)) {
      std::vector<fs::path> files;
      for (const auto& de : fs::directory_iterator(p, ec)) files.push_back(de.path());
      std::sort(files.begin(), files.end());
      for (const auto& f : files) add(f);
    } else if (fs::exists(p, ec)) {
      add(p);
    }
  }
}

std::string CacheKey(const StageDef& def, const StageEntry& entry,
                     const std::map<std::string, Artifact>& inputs) {
  Sha256 h;
  h.Update("percept-cache-v1\n" + def.type + "\n" + std::to_string(def.version) + "\n");
  h.Update(entry.params.dump() + "\n");
  for (const auto& [kind, a] : inputs) h.Update(kind + "=" + a.hash + "\n");
  Fingerprint(def.params, entry.params, &h);
  return h.HexDigest();
}

Status CopyAtomic(const fs::path& src, const fs::path& dest) {
  std::error_code ec;
  const fs::path tmp = dest.string() + ".tmp." + std::to_string(::getpid());
  fs::remove_all(tmp, ec);
  PERCEPT_RETURN_IF_ERROR(MakeDirs(dest.parent_path().string()));
  fs::copy(src, tmp, fs::copy_options::recursive, ec);
  if (ec) return IoError("cannot copy " + src.string() + " to " + tmp.string() + ": " + ec.message());
  if (fs::is_directory(dest, ec)) fs::remove_all(dest, ec);
  fs::rename(tmp, dest, ec);
  if (ec) return IoError("cannot move " + tmp.string() + " to " + dest.string() + ": " + ec.message());
  return Status::Ok();
}

class Workspace {
 public:
  explicit Workspace(std::string root) : root_(std::move(root)) {}
  ~Workspace() {
    if (lock_fd_ >= 0) ::close(lock_fd_);
  }

  Status Open() {
    Status s = MakeDirs(root_);
    if (!s.ok()) return IoError("cannot create the workspace " + root_ + ": " + s.message());
    const std::string lock = root_ + "/.lock";
    lock_fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (lock_fd_ < 0) {
      return IoError("cannot write to the workspace " + root_ + ": " + std::strerror(errno));
    }
    if (::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
      return FailedPrecondition("the workspace " + root_ +
                                " is in use by another percept run; wait for it or pick "
                                "another --workspace");
    }
    // Leftovers of an interrupted run are never registered: remove them.
    std::error_code ec;
    fs::remove_all(root_ + "/.tmp", ec);
    s = MakeDirs(root_ + "/.tmp");
    if (!s.ok()) return IoError("cannot write to the workspace " + root_ + ": " + s.message());
    return LoadManifest();
  }

  Status LoadManifest() {
    const std::string path = ManifestPath();
    std::error_code ec;
    if (!fs::exists(path, ec)) {
      manifest_ = {{"format", 1}, {"entries", json::object()}};
      return Status::Ok();
    }
    auto text = ReadFile(path);
    if (!text.ok()) return text.status();
    try {
      manifest_ = json::parse(*text);
      if (!manifest_.contains("entries") || !manifest_["entries"].is_object()) {
        throw std::runtime_error("no 'entries' map");
      }
    } catch (const std::exception& e) {
      // The manifest is written atomically, so this means outside damage.
      // Nothing is lost by starting over: every stage simply reruns.
      spdlog::warn("{}: unreadable ({}); every stage will rerun", path, e.what());
      manifest_ = {{"format", 1}, {"entries", json::object()}};
    }
    return Status::Ok();
  }

  Status SaveManifest() { return WriteFileAtomic(ManifestPath(), manifest_.dump(2) + "\n"); }

  const json* Entry(const std::string& id) const {
    const json& entries = manifest_["entries"];
    auto it = entries.find(id);
    return it == entries.end() ? nullptr : &*it;
  }
  void SetEntry(const std::string& id, json value) { manifest_["entries"][id] = std::move(value); }
  void EraseEntry(const std::string& id) { manifest_["entries"].erase(id); }

  // Outputs of a manifest entry still match their recorded hashes.
  bool Verify(const json& entry) const {
    for (const json& a : entry.value("artifacts", json::array())) {
      auto h = HashPath(root_ + "/" + a.value("path", ""));
      if (!h.ok() || *h != a.value("hash", "")) return false;
    }
    return true;
  }

  const std::string& root() const { return root_; }
  std::string ManifestPath() const { return root_ + "/manifest.json"; }

 private:
  std::string root_;
  int lock_fd_ = -1;
  json manifest_;
};

Status Publish(const std::string& root, const std::string& id,
               const std::vector<std::pair<std::string, std::string>>& published) {
  for (const auto& [rel, dest] : published) {
    PERCEPT_RETURN_IF_ERROR(CopyAtomic(fs::path(root) / id / rel, fs::path(root) / dest));
  }
  return Status::Ok();
}

}  // namespace

void RequestCancel() { g_cancel = true; }
void ResetCancel() { g_cancel = false; }
const std::atomic<bool>* CancelFlag() { return &g_cancel; }

json RunReport::ToJson() const {
  json j;
  j["status"] = status.ok() ? "ok" : status.code() == StatusCode::kCancelled ? "cancelled" : "failed";
  if (!status.ok()) j["error"] = status.message();
  j["workspace"] = workspace;
  j["wall_s"] = wall_s;
  j["stages"] = json::array();
  for (const StageRecord& r : stages) {
    json s = {{"id", r.id},         {"type", r.type},       {"status", r.status},
              {"wall_s", r.wall_s}, {"cpu_s", r.cpu_s},     {"peak_rss_mb", r.peak_rss_mb},
              {"metrics", r.metrics}};
    s["outputs"] = json::array();
    for (const Artifact& a : r.outputs) s["outputs"].push_back(ArtifactJson(a));
    if (!r.error.empty()) s["error"] = r.error;
    j["stages"].push_back(s);
  }
  return j;
}

RunReport RunPipeline(const PipelineConfig& config, const StageRegistry& registry,
                      const RunOptions& options) {
  RunReport report;
  report.workspace = config.workspace;
  const auto t_start = std::chrono::steady_clock::now();
  const std::string started_at = NowUtc();

  for (const std::string* id : {&options.from, &options.only}) {
    if (!id->empty() && config.FindEntry(*id) == nullptr) {
      std::vector<std::string> ids;
      for (const auto& e : config.stages) ids.push_back(e.id);
      std::string msg = "no stage entry '" + *id + "' in " + config.path;
      const std::string near = ClosestMatch(*id, ids);
      if (!near.empty()) msg += "; did you mean '" + near + "'?";
      report.status = InvalidArgument(msg + " (entries: " + Join(ids, ", ") + ")");
      return report;
    }
  }

  Workspace ws(config.workspace);
  report.status = ws.Open();
  if (!report.status.ok()) return report;

  const int threads = config.threads > 0
                          ? config.threads
                          : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::map<std::string, std::vector<Artifact>> produced;  // entry id -> artifacts
  bool from_reached = false;

  auto finish = [&]() {
    report.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
    json j = report.ToJson();
    j["config"] = config.path;
    j["started_at"] = started_at;
    j["finished_at"] = NowUtc();
    j["threads"] = threads;
    Status s = WriteFileAtomic(config.workspace + "/report.json", j.dump(2) + "\n");
    if (!s.ok()) spdlog::error("{}", s.message());
    return report;
  };

  for (size_t i = 0; i < config.stages.size(); ++i) {
    const StageEntry& entry = config.stages[i];
    const StageDef* def = registry.Find(entry.type);
    StageRecord rec;
    rec.id = entry.id;
    rec.type = entry.type;
    if (g_cancel) {
      report.status = Cancelled("interrupted before stage '" + entry.id + "'");
      return finish();
    }
    if (entry.id == options.from) from_reached = true;
    const bool selected = options.only.empty() || options.only == entry.id;
    const json* cached = ws.Entry(entry.id);

    if (!selected) {
      if (cached != nullptr && ws.Verify(*cached)) {
        for (const json& a : cached->value("artifacts", json::array())) {
          produced[entry.id].push_back(ArtifactFromJson(a));
        }
      }
      rec.status = "skipped";
      report.stages.push_back(rec);
      continue;
    }

    // Inputs: the latest earlier entry producing each kind (or among `input:`).
    std::map<std::string, Artifact> inputs;
    for (const InputSpec& in : def->inputs) {
      const Artifact* found = nullptr;
      std::string missing_from;
      for (size_t j = i; j-- > 0 && found == nullptr;) {
        const StageEntry& other = config.stages[j];
        if (!MayFeed(in, entry.params, entry.input_ids, other.id)) continue;
        const StageDef* odef = registry.Find(other.type);
        bool declares = false;
        for (const OutputSpec& o : odef->outputs) declares |= o.kind == in.kind;
        if (!declares) continue;
        for (const Artifact& a : produced[other.id]) {
          if (a.kind == in.kind) found = &a;
        }
        if (found == nullptr && missing_from.empty()) missing_from = other.id;
      }
      if (found != nullptr) {
        inputs[in.slot()] = *found;
      } else if (in.required) {
        rec.status = "failed";
        rec.error = "stage '" + entry.id + "' needs the '" + in.kind + "' output of '" +
                    missing_from + "', which has not run in this workspace yet" +
                    (options.only.empty() ? "" : "; run without --only first");
        report.status = FailedPrecondition(rec.error);
        report.stages.push_back(rec);
        return finish();
      }
    }

    const std::string key = CacheKey(*def, entry, inputs);
    const bool force = options.force || from_reached || options.only == entry.id;
    if (!force && cached != nullptr && cached->value("cache_key", "") == key && ws.Verify(*cached)) {
      for (const json& a : cached->value("artifacts", json::array())) {
        rec.outputs.push_back(ArtifactFromJson(a));
      }
      std::vector<std::pair<std::string, std::string>> published;
      for (const json& p : cached->value("published", json::array())) {
        published.emplace_back(p[0].get<std::string>(), p[1].get<std::string>());
        std::error_code ec;
        if (!fs::exists(fs::path(ws.root()) / p[1].get<std::string>(), ec)) {
          Status s = Publish(ws.root(), entry.id, {published.back()});
          if (!s.ok()) spdlog::warn("{}", s.message());
        }
      }
      produced[entry.id] = rec.outputs;
      rec.status = "cached";
      rec.metrics = cached->value("metrics", json::object());
      spdlog::info("[{}/{}] {}: unchanged, skipped (cached)", i + 1, config.stages.size(), entry.id);
      report.stages.push_back(rec);
      continue;
    }

    // Run into a temporary folder.
    if (entry.id == entry.type) {
      spdlog::info("[{}/{}] {}", i + 1, config.stages.size(), entry.id);
    } else {
      spdlog::info("[{}/{}] {} ({})", i + 1, config.stages.size(), entry.id, entry.type);
    }
    const fs::path tmp = fs::path(ws.root()) / ".tmp" / (entry.id + "." + std::to_string(::getpid()));
    std::error_code ec;
    fs::remove_all(tmp, ec);
    Status s = MakeDirs(tmp.string());
    if (!s.ok()) {
      report.status = s;
      return finish();
    }
    StageContext ctx(entry.id, def, entry.params, ws.root(), tmp.string(), inputs, threads,
                     config.seed, &g_cancel);
    ResetPeakRss();
    const auto t0 = std::chrono::steady_clock::now();
    const double cpu0 = CpuSeconds();
    try {
      s = def->run(ctx);
    } catch (const std::exception& e) {
      s = Internal("stage '" + entry.id + "' threw: " + e.what());
    }
    rec.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    rec.cpu_s = CpuSeconds() - cpu0;
    rec.peak_rss_mb = PeakRssMb();
    rec.metrics = ctx.metrics();
    if (s.ok() && g_cancel) s = Cancelled("interrupted in stage '" + entry.id + "'");
    if (s.ok()) {
      for (const OutputSpec& o : def->outputs) {
        bool has = false;
        for (const auto& [kind, rel] : ctx.outputs()) has |= kind == o.kind;
        if (!has) s = Internal("stage '" + entry.type + "' finished without its '" + o.kind + "' output");
      }
    }
    if (!s.ok()) {
      fs::remove_all(tmp, ec);
      rec.status = s.code() == StatusCode::kCancelled ? "cancelled" : "failed";
      rec.error = s.message();
      report.status = s;
      report.stages.push_back(rec);
      return finish();
    }
    for (const auto& [kind, rel] : ctx.outputs()) {
      auto h = HashPath((tmp / rel).string());
      if (!h.ok()) {
        fs::remove_all(tmp, ec);
        report.status = h.status().WithContext("stage '" + entry.id + "' output '" + kind + "'");
        return finish();
      }
      rec.outputs.push_back(Artifact{kind, entry.id + "/" + rel, *h, entry.id});
    }

    // Commit: forget the old entry, swap folders, publish, record the new one.
    ws.EraseEntry(entry.id);
    s = ws.SaveManifest();
    const fs::path final_dir = fs::path(ws.root()) / entry.id;
    if (s.ok() && fs::exists(final_dir, ec)) {
      const fs::path old = fs::path(ws.root()) / ".tmp" / (entry.id + ".old." + std::to_string(::getpid()));
      fs::rename(final_dir, old, ec);
      if (ec) s = IoError("cannot replace " + final_dir.string() + ": " + ec.message());
      fs::remove_all(old, ec);
    }
    if (s.ok()) {
      fs::rename(tmp, final_dir, ec);
      if (ec) s = IoError("cannot move the outputs of '" + entry.id + "' into " + final_dir.string() + ": " + ec.message());
    }
    if (s.ok()) s = Publish(ws.root(), entry.id, ctx.published());
    if (s.ok()) {
      json m = {{"type", entry.type},       {"version", def->version}, {"cache_key", key},
                {"finished_at", NowUtc()},  {"metrics", rec.metrics},  {"artifacts", json::array()},
                {"published", json::array()}};
      for (const Artifact& a : rec.outputs) m["artifacts"].push_back(ArtifactJson(a));
      for (const auto& [rel, dest] : ctx.published()) m["published"].push_back({rel, dest});
      ws.SetEntry(entry.id, m);
      s = ws.SaveManifest();
    }
    if (!s.ok()) {
      rec.status = "failed";
      rec.error = s.message();
      report.status = s;
      report.stages.push_back(rec);
      return finish();
    }
    produced[entry.id] = rec.outputs;
    rec.status = "ran";
    report.stages.push_back(rec);
  }
  report.status = Status::Ok();
  return finish();
}

}  // namespace percept::pipeline
