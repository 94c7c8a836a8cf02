#include "tomofluid/capture/durable_file.hpp"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include <fcntl.h>
#include <unistd.h>

#include <fmt/format.h>

namespace tomofluid::capture::detail {

int WriteAll(int fd, const void* data, size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    if (w == 0) return EIO;
    p += w;
    n -= size_t(w);
  }
  return 0;
}

int WriteFileDurable(const std::string& path, const void* data, size_t n, bool sync) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return errno;
  int err = WriteAll(fd, data, n);
  if (sync && err == 0 && ::fsync(fd) != 0) err = errno;
  if (::close(fd) != 0 && err == 0) err = errno;
  return err;
}

namespace {

// Opens the folder `dir`, applies `call` (fsync, syncfs) to it and closes it; 0 or an errno value.
int CallOnDir(const std::string& dir, int (*call)(int)) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return errno;
  int err = 0;
  if (call(fd) != 0) err = errno;
  ::close(fd);
  return err;
}

}  // namespace

int FsyncDir(const std::string& dir) { return CallOnDir(dir, ::fsync); }

int SyncFileSystemOf(const std::string& dir) { return CallOnDir(dir, ::syncfs); }

void WriteFileAtomic(const std::string& path, const std::string& content) {
  namespace fs = std::filesystem;
  const fs::path p(path);
  const std::string tmp = (p.parent_path() / ("." + p.filename().string() + ".tmp")).string();
  int err = WriteFileDurable(tmp, content.data(), content.size());
  if (err == 0 && ::rename(tmp.c_str(), path.c_str()) != 0) err = errno;
  if (err != 0) {
    ::unlink(tmp.c_str());
    throw std::runtime_error(fmt::format("{}: write failed ({})", path, std::strerror(err)));
  }
  const std::string parent = p.parent_path().empty() ? "." : p.parent_path().string();
  err = FsyncDir(parent);
  if (err != 0)
    throw std::runtime_error(fmt::format("{}: write failed ({})", path, std::strerror(err)));
}

}  // namespace tomofluid::capture::detail
