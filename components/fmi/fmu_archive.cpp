#include "components/fmi/fmu_archive.hpp"

#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zip.h>

#include <cerrno>
#include <charconv>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <fstream>
#include <memory>
#include <map>
#include <system_error>

#include "components/error.hpp"
#include "components/recorders.hpp"

namespace gpmpc::fmi {

namespace {

struct ZipCloser {
  void operator()(zip_t* z) const { zip_discard(z); }
};
struct ZipFileCloser {
  void operator()(zip_file_t* f) const { zip_fclose(f); }
};

std::string zip_message(int code) {
  zip_error_t error;
  zip_error_init_with_code(&error, code);
  std::string text = zip_error_strerror(&error);
  zip_error_fini(&error);
  return text;
}

// 2000-01-01 00:00:00 UTC: every entry gets the same timestamp, so the same export gives
// the same archive bytes.
constexpr time_t kEntryTime = 946684800;
constexpr zip_uint64_t kMaxTotalBytes = zip_uint64_t{2} << 30;

}  // namespace

void write_archive(const std::filesystem::path& path, const std::vector<ArchiveEntry>& entries) {
  // The archive is built in memory and written through the one output writer (a fresh
  // temporary file, renamed only once complete).
  zip_error_t error;
  zip_error_init(&error);
  zip_source_t* memory = zip_source_buffer_create(nullptr, 0, 0, &error);
  require(memory != nullptr, ErrorCode::io_error, "cannot write '" + path.string() + "': " + zip_error_strerror(&error));
  zip_source_keep(memory);  // outlives the archive: its bytes are read after zip_close
  std::unique_ptr<zip_source_t, void (*)(zip_source_t*)> source(memory, zip_source_free);
  std::unique_ptr<zip_t, ZipCloser> archive(zip_open_from_source(memory, ZIP_TRUNCATE, &error));
  require(archive != nullptr, ErrorCode::io_error, "cannot write '" + path.string() + "': " + zip_error_strerror(&error));
  auto fail = [&](const std::string& what) {
    throw Error(ErrorCode::io_error, "cannot write '" + path.string() + "': " + what + ": " + zip_strerror(archive.get()));
  };
  for (const auto& e : entries) {
    zip_source_t* data = zip_source_buffer(archive.get(), e.data.data(), e.data.size(), 0);
    if (data == nullptr) fail(e.name);
    const zip_int64_t index = zip_file_add(archive.get(), e.name.c_str(), data, ZIP_FL_ENC_UTF_8 | ZIP_FL_OVERWRITE);
    if (index < 0) {
      zip_source_free(data);
      fail(e.name);
    }
    const auto i = static_cast<zip_uint64_t>(index);
    if (zip_set_file_compression(archive.get(), i, ZIP_CM_DEFLATE, 6) != 0 ||
        zip_file_set_mtime(archive.get(), i, kEntryTime, 0) != 0 ||
        zip_file_set_external_attributes(archive.get(), i, 0, ZIP_OPSYS_UNIX, (S_IFREG | 0644u) << 16) != 0) {
      fail(e.name);
    }
  }
  // zip_close writes the archive into the memory source; the entries are still alive here.
  if (zip_close(archive.get()) != 0) fail("closing");
  (void)archive.release();  // zip_close succeeded, and freed it
  zip_stat_t st;
  zip_stat_init(&st);
  std::string bytes;
  if (zip_source_stat(memory, &st) != 0 || (st.valid & ZIP_STAT_SIZE) == 0 || zip_source_open(memory) != 0) {
    throw Error(ErrorCode::io_error, "cannot write '" + path.string() + "': reading the archive back from memory failed");
  }
  bytes.resize(static_cast<std::size_t>(st.size));
  const zip_int64_t got = zip_source_read(memory, bytes.data(), st.size);
  zip_source_close(memory);
  require(got == static_cast<zip_int64_t>(st.size), ErrorCode::io_error,
          "cannot write '" + path.string() + "': reading the archive back from memory failed");
  write_output_file(path, "FMU", bytes);
}

namespace {

/// The live temporary directories, for the signal handler: fixed buffers, so that the
/// handler reads no heap. A slot is claimed under the mutex; the handler reads without it.
constexpr std::size_t kMaxLive = 64;
char g_live[kMaxLive][4096];
std::mutex g_live_mutex;

char g_rm[] = "/bin/rm";
char g_rf[] = "-rf";
char g_dashes[] = "--";

/// SIGINT / SIGTERM: remove every live directory, then die of the signal as before.
/// Only async-signal-safe calls: fork, execve, waitpid, signal, raise.
extern "C" void remove_live_directories_and_die(int signal_number) {
  for (auto& slot : g_live) {
    if (slot[0] == '\0') continue;
    const pid_t child = ::fork();
    if (child == 0) {
      char* argv[] = {g_rm, g_rf, g_dashes, slot, nullptr};
      char* envp[] = {nullptr};
      ::execve(g_rm, argv, envp);
      ::_exit(127);
    }
    if (child > 0) {
      int status = 0;
      ::waitpid(child, &status, 0);
    }
  }
  std::signal(signal_number, SIG_DFL);
  std::raise(signal_number);
}

std::filesystem::path temporary_base() {
  const char* base = std::getenv("TMPDIR");
  return base != nullptr && *base != '\0' ? base : "/tmp";
}

/// Removes "<prefix><pid>-XXXXXX" directories of this user whose process is gone (a
/// gpmpc killed with SIGKILL, or before this cleanup existed).
void remove_stale(const std::filesystem::path& base, const std::string& prefix) {
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(base, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(prefix, 0) != 0) continue;
    const auto dash = name.find('-', prefix.size());
    if (dash == std::string::npos || dash == prefix.size()) continue;
    const std::string digits = name.substr(prefix.size(), dash - prefix.size());
    pid_t pid = 0;
    const auto [end, problem] = std::from_chars(digits.data(), digits.data() + digits.size(), pid);
    if (problem != std::errc() || end != digits.data() + digits.size() || pid <= 0) continue;
    struct stat st {};
    if (::lstat(entry.path().c_str(), &st) != 0 || !S_ISDIR(st.st_mode) || st.st_uid != ::getuid()) continue;
    if (::kill(pid, 0) == -1 && errno == ESRCH) {
      std::error_code ignored;
      std::filesystem::remove_all(entry.path(), ignored);
    }
  }
}

}  // namespace

void remove_temporary_directories_on_signals() {
  struct sigaction action {};
  action.sa_handler = remove_live_directories_and_die;
  sigemptyset(&action.sa_mask);
  ::sigaction(SIGINT, &action, nullptr);
  ::sigaction(SIGTERM, &action, nullptr);
}

TemporaryDirectory::TemporaryDirectory(const std::string& prefix) {
  const auto base = temporary_base();
  remove_stale(base, prefix);
  std::string pattern = (base / (prefix + std::to_string(::getpid()) + "-XXXXXX")).string();
  require(mkdtemp(pattern.data()) != nullptr, ErrorCode::io_error,
          "cannot create a temporary directory '" + pattern + "'");
  path_ = pattern;
  const std::lock_guard lock(g_live_mutex);
  for (std::size_t i = 0; i < kMaxLive; ++i) {
    if (g_live[i][0] == '\0' && pattern.size() < sizeof g_live[i]) {
      std::memcpy(g_live[i], pattern.c_str(), pattern.size() + 1);
      slot_ = static_cast<int>(i);
      break;
    }
  }
}

TemporaryDirectory::~TemporaryDirectory() {
  if (slot_ >= 0) {
    const std::lock_guard lock(g_live_mutex);
    g_live[slot_][0] = '\0';
  }
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

void unpack_archive(const std::filesystem::path& archive_path, const std::filesystem::path& directory) {
  const std::string name = archive_path.string();
  int code = 0;
  // No ZIP_CHECKCONS: Debian's libzip then refuses local headers that set the
  // data-descriptor bit and also carry the sizes, as libarchive (and so `cmake -E tar
  // --format=zip`, which packs the FMI standard's own examples) writes them, while every
  // other unzip accepts them. What that check guarded is checked below instead: names
  // and types from the central directory (which is what libzip reads by), at most one
  // entry per name, the sizes as stated, and libzip's CRC check on every read.
  std::unique_ptr<zip_t, ZipCloser> archive(zip_open(archive_path.c_str(), ZIP_RDONLY, &code));
  require(archive != nullptr, ErrorCode::fmi_error,
          name + ": not a readable zip archive (" + zip_message(code) + ")");
  const zip_int64_t count = zip_get_num_entries(archive.get(), 0);
  zip_uint64_t total = 0;
  std::map<std::string, std::pair<zip_uint64_t, zip_uint32_t>> contents;  // name -> size, CRC
  for (zip_int64_t k = 0; k < count; ++k) {
    const auto i = static_cast<zip_uint64_t>(k);
    const char* raw = zip_get_name(archive.get(), i, ZIP_FL_ENC_GUESS);
    require(raw != nullptr, ErrorCode::fmi_error, name + ": entry " + std::to_string(k) + " has no readable name");
    const std::string entry = raw;
    auto reject = [&](const std::string& why) {
      throw Error(ErrorCode::fmi_error, name + ": entry '" + entry + "' rejected: " + why);
    };
    if (entry.empty()) reject("empty name");
    if (entry.front() == '/' || (entry.size() > 1 && entry[1] == ':')) reject("absolute path");
    if (entry.find('\\') != std::string::npos) reject("backslash in the name (zip names use '/')");
    const bool is_directory = entry.back() == '/';
    for (const auto& part : std::filesystem::path(entry)) {
      if (part == "..") reject("'..' leaves the FMU directory");
    }
    zip_uint8_t opsys = 0;
    zip_uint32_t attributes = 0;
    if (zip_file_get_external_attributes(archive.get(), i, 0, &opsys, &attributes) == 0 && opsys == ZIP_OPSYS_UNIX) {
      // Unix mode bits. An entry without file-type bits (Python's zipfile.writestr
      // stores 0600 alone) is a plain file, or a directory when its name ends in '/'.
      const auto mode = static_cast<mode_t>(attributes >> 16);
      const auto type = mode & S_IFMT;
      if (type == S_IFLNK) reject("symbolic link");
      if (type != 0 && type != S_IFREG && type != S_IFDIR) reject("not a regular file or directory");
    }
    const auto target = directory / entry;
    std::error_code ec;
    if (is_directory) {
      std::filesystem::create_directories(target, ec);
      if (ec) reject("cannot create the directory: " + ec.message());
      continue;
    }
    zip_stat_t stat;
    zip_stat_init(&stat);
    if (zip_stat_index(archive.get(), i, 0, &stat) != 0 || (stat.valid & ZIP_STAT_SIZE) == 0) reject("no size");
    // A name twice: the same contents again (the FMI standard's own Roberts.fmu repeats
    // its extra/ files) is skipped; other contents would make the unpacked file a guess.
    const auto known = contents.try_emplace(std::filesystem::path(entry).lexically_normal().string(), stat.size, stat.crc);
    if (!known.second) {
      if (known.first->second != std::pair<zip_uint64_t, zip_uint32_t>{stat.size, stat.crc} || (stat.valid & ZIP_STAT_CRC) == 0) {
        reject("a second entry of that name with other contents (which one unpacks would be a guess)");
      }
      continue;
    }
    total += stat.size;
    if (total > kMaxTotalBytes) reject("the archive unpacks to more than 2 GiB");
    std::filesystem::create_directories(target.parent_path(), ec);
    if (ec) reject("cannot create its directory: " + ec.message());
    std::unique_ptr<zip_file_t, ZipFileCloser> file(zip_fopen_index(archive.get(), i, 0));
    if (!file) reject(std::string("cannot read: ") + zip_strerror(archive.get()));
    std::ofstream out(target, std::ios::binary | std::ios::trunc);
    if (!out) reject("cannot write '" + target.string() + "'");
    char buffer[65536];
    zip_uint64_t written = 0;
    for (;;) {
      const zip_int64_t n = zip_fread(file.get(), buffer, sizeof buffer);
      if (n < 0) reject(std::string("corrupt data: ") + zip_file_strerror(file.get()));
      if (n == 0) break;
      written += static_cast<zip_uint64_t>(n);
      if (written > stat.size) reject("more data than its stated size (corrupt archive)");
      out.write(buffer, static_cast<std::streamsize>(n));
    }
    if (written != stat.size) reject("size mismatch (corrupt archive)");
    if (!out) reject("cannot write '" + target.string() + "'");
  }
}

}  // namespace gpmpc::fmi
