#include "percept/core/logging.h"

#include <unistd.h>

#include <spdlog/sinks/stdout_color_sinks.h>

namespace percept {

void InitLogging(const std::string& level) {
  auto logger = spdlog::stderr_color_mt("percept");
  logger->set_pattern(isatty(STDERR_FILENO) ? "[%^%l%$] %v" : "[%Y-%m-%d %H:%M:%S.%e] [%l] %v");
  logger->set_level(spdlog::level::from_str(level));
  spdlog::set_default_logger(logger);
}

}  // namespace percept
