#include "percept/core/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace percept {
namespace {

std::string Errno() { return std::strerror(errno); }

std::string ParentOf(const std::string& path) {
  const std::filesystem::path p(path);
  return p.has_parent_path() ? p.parent_path().string() : std::string(".");
}

}  // namespace

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)) {}

AtomicFile::~AtomicFile() {
  if (!committed_) Abort();
}

Status AtomicFile::Open() {
  static std::atomic<unsigned> counter{0};
  PERCEPT_RETURN_IF_ERROR(MakeDirs(ParentOf(path_)).WithContext(path_));
  std::ostringstream tmp;
  tmp << path_ << ".tmp." << ::getpid() << "." << counter++;
  temp_path_ = tmp.str();
  fd_ = ::open(temp_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) return IoError(path_ + ": cannot create temporary file: " + Errno());
  return Status::Ok();
}

Status AtomicFile::Write(std::string_view data) {
  if (fd_ < 0) return Internal(path_ + ": write before open");
  const char* p = data.data();
  size_t left = data.size();
  while (left > 0) {
    const ssize_t n = ::write(fd_, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      return IoError(path_ + ": write failed: " + Errno());
    }
    p += n;
    left -= static_cast<size_t>(n);
  }
  return Status::Ok();
}

Status AtomicFile::Commit() {
  if (fd_ < 0) return Internal(path_ + ": commit before open");
  if (::fsync(fd_) != 0) return IoError(path_ + ": fsync failed: " + Errno());
  if (::close(fd_) != 0) {
    fd_ = -1;
    return IoError(path_ + ": close failed: " + Errno());
  }
  fd_ = -1;
  if (::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    return IoError(path_ + ": cannot rename temporary file into place: " + Errno());
  }
  committed_ = true;
  // Make the rename durable.
  const int dfd = ::open(ParentOf(path_).c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return Status::Ok();
}

void AtomicFile::Abort() {
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
  if (!temp_path_.empty() && !committed_) ::unlink(temp_path_.c_str());
}

Status WriteFileAtomic(const std::string& path, std::string_view data) {
  AtomicFile file(path);
  PERCEPT_RETURN_IF_ERROR(file.Open());
  PERCEPT_RETURN_IF_ERROR(file.Write(data));
  return file.Commit();
}

StatusOr<std::string> ReadFile(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    return IoError(path + ": is a folder, expected a file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    if (!std::filesystem::exists(path, ec)) return NotFound(path + ": no such file");
    return IoError(path + ": cannot open for reading: " + Errno());
  }
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return IoError(path + ": read failed");
  return ss.str();
}

Status MakeDirs(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (dir.empty() || fs::is_directory(dir, ec)) return Status::Ok();
  fs::create_directories(dir, ec);
  if (ec) {
    return IoError("cannot create folder " + dir + ": " + ec.message());
  }
  return Status::Ok();
}

}  // namespace percept
