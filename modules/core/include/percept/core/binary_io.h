// Little-endian binary records with checked reads: every read names the file,
// the byte offset and what was expected, so corrupt or truncated artifacts
// give clear errors and never an unchecked allocation.
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>

#include "percept/core/status.h"

namespace percept {

class BinaryWriter {
 public:
  template <typename T>
  void Put(T v) {
    static_assert(std::is_trivially_copyable_v<T>);
    char buf[sizeof(T)];
    std::memcpy(buf, &v, sizeof(T));  // the supported targets are little endian
    data_.append(buf, sizeof(T));
  }
  void PutBytes(const void* p, size_t n) { data_.append(static_cast<const char*>(p), n); }
  void PutString(const std::string& s) {
    Put<uint32_t>(static_cast<uint32_t>(s.size()));
    data_ += s;
  }
  const std::string& data() const { return data_; }

 private:
  std::string data_;
};

class BinaryReader {
 public:
  BinaryReader(std::string path, const std::string& data) : path_(std::move(path)), data_(data) {}

  size_t offset() const { return offset_; }
  size_t remaining() const { return data_.size() - offset_; }
  bool AtEnd() const { return offset_ == data_.size(); }

  template <typename T>
  Status Get(T* v, const char* what) {
    static_assert(std::is_trivially_copyable_v<T>);
    if (remaining() < sizeof(T)) return Truncated(sizeof(T), what);
    std::memcpy(v, data_.data() + offset_, sizeof(T));
    offset_ += sizeof(T);
    return Status::Ok();
  }
  Status GetBytes(void* p, size_t n, const char* what) {
    if (remaining() < n) return Truncated(n, what);
    std::memcpy(p, data_.data() + offset_, n);
    offset_ += n;
    return Status::Ok();
  }
  Status GetString(std::string* s, const char* what) {
    uint32_t n = 0;
    PERCEPT_RETURN_IF_ERROR(Get(&n, what));
    if (remaining() < n) return Truncated(n, what);
    s->assign(data_.data() + offset_, n);
    offset_ += n;
    return Status::Ok();
  }
  // An int32 index in [0, bound); out of range, an error at its offset:
  // "expected <what> below <bound_text>, got <value>".
  Status GetIndex(int32_t* v, uint64_t bound, const char* what, const std::string& bound_text) {
    const size_t at = offset_;
    PERCEPT_RETURN_IF_ERROR(Get(v, what));
    if (*v < 0 || static_cast<uint64_t>(*v) >= bound) {
      return Error(at, std::string("expected ") + what + " below " + bound_text + ", got " + std::to_string(*v));
    }
    return Status::Ok();
  }
  // Checks that `count` records of at least `min_record_bytes` can follow.
  Status CheckCount(uint64_t count, size_t min_record_bytes, const char* what) const {
    if (min_record_bytes > 0 && count > remaining() / min_record_bytes) {
      return Error(offset_, std::string("expected a count of ") + what + " that fits in the " +
                                std::to_string(remaining()) + " bytes that follow, got " +
                                std::to_string(count));
    }
    return Status::Ok();
  }
  Status ExpectEnd() const {
    if (AtEnd()) return Status::Ok();
    return Error(offset_, "expected the end of the file, found " + std::to_string(remaining()) +
                              " more bytes");
  }
  Status Error(size_t at, const std::string& what) const {
    return ParseError(path_ + ": byte " + std::to_string(at) + ": " + what + " (file has " +
                      std::to_string(data_.size()) + " bytes)");
  }

 private:
  Status Truncated(size_t n, const char* what) const {
    return Error(offset_, "expected " + std::to_string(n) + " bytes for " + what +
                              ", the file ends first");
  }
  std::string path_;
  const std::string& data_;
  size_t offset_ = 0;
};

}  // namespace percept
