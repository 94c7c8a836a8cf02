// Writing files so that they survive a crash (fsync, rename, fsync of the folder): the recording
// writer, `capture recover` and the reconstruction's progress records all replace files this way,
// so their guarantees are the same. The int-returning helpers give 0 or an errno value, for
// callers that name the file in their own message; WriteFileAtomic throws.
#pragma once

#include <cstddef>
#include <string>

namespace tomofluid::capture::detail {

// Writes all n bytes (retrying short writes and EINTR). Returns 0 or an errno value.
int WriteAll(int fd, const void* data, size_t n);

// Creates/truncates path, writes the bytes and (sync) fsyncs. Returns 0 or an errno value.
int WriteFileDurable(const std::string& path, const void* data, size_t n, bool sync = true);

// fsync of a directory makes a rename or file creation in it durable. Returns 0 or errno.
int FsyncDir(const std::string& dir);

// Flushes the whole file system that holds `dir` (data and metadata, waiting for it). Returns 0
// or an errno value (Linux >= 5.8 reports write-back errors such as ENOSPC or EIO here).
int SyncFileSystemOf(const std::string& dir);

// Writes path atomically: a temporary file ".<name>.tmp" in the same folder, fsync, rename,
// fsync of the folder. A reader sees the old content or the new, never a part. Throws
// std::runtime_error "<path>: write failed (<strerror>)"; the temporary file is removed then.
void WriteFileAtomic(const std::string& path, const std::string& content);

}  // namespace tomofluid::capture::detail
