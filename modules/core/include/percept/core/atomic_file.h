// Crash-safe writes: data goes to a temporary file in the same folder, is
// fsync'ed, then renamed over the destination. A reader never sees a
// half-written file; an interrupted write leaves the old file intact.
#pragma once

#include <string>
#include <string_view>

#include "percept/core/status.h"

namespace percept {

class AtomicFile {
 public:
  explicit AtomicFile(std::string path);
  ~AtomicFile();  // discards the temporary file unless Commit() succeeded
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  Status Open();
  Status Write(std::string_view data);
  Status Commit();  // fsync, close, rename
  void Abort();
  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_path_; }

 private:
  std::string path_;
  std::string temp_path_;
  int fd_ = -1;
  bool committed_ = false;
};

// Writes `data` to `path` atomically; creates parent folders.
Status WriteFileAtomic(const std::string& path, std::string_view data);

// Reads a whole file; the error names the file and the OS reason.
StatusOr<std::string> ReadFile(const std::string& path);

// Creates `dir` and its parents; the error names `dir` and the OS reason.
Status MakeDirs(const std::string& dir);

}  // namespace percept
