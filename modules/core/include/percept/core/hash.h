// SHA-256 for artifact content hashes and cache keys.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "percept/core/status.h"

namespace percept {

class Sha256 {
 public:
  Sha256();
  void Update(const void* data, size_t size);
  void Update(std::string_view s) { Update(s.data(), s.size()); }
  std::string HexDigest();  // finalizes; the object must not be reused

 private:
  void Block(const uint8_t* p);
  uint32_t h_[8];
  uint8_t buffer_[64];
  size_t buffered_ = 0;
  uint64_t length_ = 0;
};

std::string Sha256Hex(std::string_view data);
// Hash of a file's bytes.
StatusOr<std::string> HashFile(const std::string& path);
// Hash of a file, or of a folder: its sorted relative paths and file hashes.
StatusOr<std::string> HashPath(const std::string& path);

}  // namespace percept
