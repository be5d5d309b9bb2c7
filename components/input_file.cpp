#include "components/input_file.hpp"

#include <sys/stat.h>

#include <cerrno>
#include <cstring>
#include <fstream>

namespace gpmpc {

std::string read_input_file(const std::filesystem::path& path, const std::string& what, std::uintmax_t max_bytes,
                            ErrorCode code) {
  const std::string name = what + " '" + path.string() + "'";
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) throw Error(code, "cannot read " + name + ": " + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) {
    throw Error(code, "cannot read " + name + ": " +
                          (S_ISDIR(st.st_mode) ? std::string("it is a directory")
                                               : std::string("it is not a regular file (a device, FIFO or socket)")) +
                          "; gpmpc reads only regular files");
  }
  const auto size = static_cast<std::uintmax_t>(st.st_size);
  if (size > max_bytes) {
    throw Error(code, "cannot read " + name + ": it has " + std::to_string(size) + " bytes, more than the " +
                          std::to_string(max_bytes >> 20) + " MiB a " + what + " may have");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(code, "cannot read " + name + ": " + std::strerror(errno));
  std::string bytes(static_cast<std::size_t>(size), '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(size));
  if (static_cast<std::uintmax_t>(in.gcount()) != size) throw Error(code, "cannot read " + name + ": it changed while read");
  return bytes;
}

}  // namespace gpmpc
