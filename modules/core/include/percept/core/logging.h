// Logging through spdlog: one stderr logger, levels set from the CLI.
#pragma once

#include <string>

#include <spdlog/spdlog.h>

namespace percept {

// Sets up the default logger on stderr ("[percept] [warn] ..."), with colour
// on a TTY. `level` is one of trace, debug, info, warn, error, off.
void InitLogging(const std::string& level = "info");

}  // namespace percept
