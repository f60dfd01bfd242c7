// Helpers shared by the task commands that run a generated pipeline and then
// copy its results where the user asked (cloud_commands, recognition_commands).
#pragma once

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "percept/pipeline/runner.h"

namespace percept::app {

// `s` as a double-quoted YAML (JSON) string.
std::string Quote(const std::string& s);

// The record of the (last) stage of `type`; nullptr, after saying so as
// `who`, when the report has none (a bug of the generated pipeline).
const pipeline::StageRecord* FindStage(const pipeline::RunReport& report, const std::string& type,
                                       const char* who);

// Absolute path of the stage's output artifact of `kind`, or "".
std::string OutputPath(const pipeline::RunReport& report, const pipeline::StageRecord& stage,
                       const std::string& kind);

// Copies every file of `from` into `out` (created): each file is copied next
// to its destination, then renamed over it, so a reader never sees a
// half-written file, and other files in `out` stay.
bool CopyFolderFiles(const std::string& from, const std::filesystem::path& out, const char* who);

// "--flag PATH: no such file" for the first of `files` that is not a file.
std::string MissingFile(const std::vector<std::pair<const char*, std::string>>& files);

}  // namespace percept::app
