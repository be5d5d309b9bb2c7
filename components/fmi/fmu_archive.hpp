#pragma once
/// @file
/// FMU archives: writing one (store/deflate, '/' separators, fixed timestamps, through a
/// .partial file renamed on success) and unpacking one safely into a private
/// temporary directory.

#include <filesystem>
#include <string>
#include <vector>

namespace gpmpc::fmi {

struct ArchiveEntry {
  std::string name;  ///< path inside the archive, '/'-separated, relative
  std::string data;
};

/// Writes `entries` to `path`; throws Error(io_error) naming the path on failure, and
/// leaves no file at `path` then.
void write_archive(const std::filesystem::path& path, const std::vector<ArchiveEntry>& entries);

/// A directory created with mkdtemp and removed, with its contents, on destruction.
/// A fresh directory "$TMPDIR/<prefix><pid>-XXXXXX" (mkdtemp), removed with its contents
/// on destruction, and by remove_temporary_directories_on_signals' handler when the
/// process is interrupted. Creating one first removes this user's directories of the
/// same prefix whose process is gone (killed with SIGKILL, say).
class TemporaryDirectory {
 public:
  explicit TemporaryDirectory(const std::string& prefix);
  ~TemporaryDirectory();
  TemporaryDirectory(const TemporaryDirectory&) = delete;
  TemporaryDirectory& operator=(const TemporaryDirectory&) = delete;
  [[nodiscard]] const std::filesystem::path& path() const noexcept { return path_; }

 private:
  std::filesystem::path path_;
  int slot_ = -1;  ///< its entry among the live directories the signal handler removes
};

/// Installs SIGINT and SIGTERM handlers that remove every live TemporaryDirectory and
/// then end the process by the signal, as it would have ended. For executables (the
/// gpmpc command line), not for FMU binaries, whose host owns the signals.
void remove_temporary_directories_on_signals();

/// Extracts the zip `archive` into `directory` (which must exist). Rejects, naming the
/// entry: absolute paths, '..' components, backslashes, symbolic links and other
/// non-regular entries, and more than 2 GiB in total. Throws Error(fmi_error).
void unpack_archive(const std::filesystem::path& archive, const std::filesystem::path& directory);

}  // namespace gpmpc::fmi
