// Reading a model file as JSON, with the error every model reader gives for
// a truncated or corrupt file (file and byte offset). Private to the module.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "percept/core/atomic_file.h"
#include "percept/core/status.h"

namespace percept::recognition2d::internal {

// `text` is the content of `path` (named in the error).
inline StatusOr<nlohmann::json> ParseJsonText(const std::string& text, const std::string& path) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    return ParseError(path + ": byte " + std::to_string(e.byte) +
                      ": not valid JSON (truncated or corrupt model file?): " + e.what());
  }
}

inline StatusOr<nlohmann::json> ReadJsonFile(const std::string& path) {
  StatusOr<std::string> text = ReadFile(path);
  if (!text.ok()) return text.status();
  return ParseJsonText(*text, path);
}

// Float arrays inside JSON: little-endian IEEE float32, base64 (RFC 4648).
std::string EncodeFloats(const float* data, size_t n);
// False when `text` is not base64 or does not hold exactly `n` floats.
bool DecodeFloats(const std::string& text, size_t n, float* out);

}  // namespace percept::recognition2d::internal
