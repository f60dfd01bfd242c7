#include "command_util.h"

#include <iostream>

#include <nlohmann/json.hpp>

namespace percept::app {

namespace fs = std::filesystem;

std::string Quote(const std::string& s) { return nlohmann::json(s).dump(); }

// The record of the (last) stage of `type`; nullptr, after saying so as
// `who`, when the report has none (a bug of the generated pipeline).
const pipeline::StageRecord* FindStage(const pipeline::RunReport& report, const std::string& type,
                                       const char* who) {
  const pipeline::StageRecord* found = nullptr;
  for (const auto& s : report.stages) {
    if (s.type == type) found = &s;
  }
  if (found == nullptr) std::cerr << who << ": internal error: no " << type << " stage in the report\n";
  return found;
}

std::string OutputPath(const pipeline::RunReport& report, const pipeline::StageRecord& stage,
                       const std::string& kind) {
  for (const auto& a : stage.outputs) {
    if (a.kind == kind) return report.workspace + "/" + a.path;
  }
  return "";
}

// Copies every file of `from` into `out` (created): each file is copied next
// to its destination, then renamed over it, so a reader never sees a
// half-written file, and other files in `out` stay.
bool CopyFolderFiles(const std::string& from, const fs::path& out, const char* who) {
  std::error_code ec;
  fs::create_directories(out, ec);
  for (const auto& e : fs::directory_iterator(from, ec)) {
    const fs::path dest = out / e.path().filename();
    const fs::path tmp = dest.string() + ".tmp-percept";
    fs::copy_file(e.path(), tmp, fs::copy_options::overwrite_existing, ec);
    if (!ec) fs::rename(tmp, dest, ec);
    if (ec) {
      fs::remove(tmp, ec);
      std::cerr << who << ": cannot write " << dest.string() << "\n";
      return false;
    }
  }
  if (ec) {
    std::cerr << who << ": cannot write into " << out.string() << ": " << ec.message() << "\n";
    return false;
  }
  return true;
}

// "--flag PATH: no such file" for the first of `files` that is not a file.
std::string MissingFile(const std::vector<std::pair<const char*, std::string>>& files) {
  std::error_code ec;
  for (const auto& [flag, path] : files) {
    if (!fs::is_regular_file(path, ec)) return std::string(flag) + " " + path + ": no such file";
  }
  return "";
}

}  // namespace percept::app
