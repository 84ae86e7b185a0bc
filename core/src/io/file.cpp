// Whole-file reading and atomic writing (write to "<path>.tmp-<pid>-<n>", fsync, rename).
#include "rmorph/io/file.hpp"

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <system_error>

#if defined(__unix__) || defined(__APPLE__) || defined(__EMSCRIPTEN__)
#include <fcntl.h>
#include <unistd.h>
#define RMORPH_HAVE_POSIX_IO 1
#endif

namespace rmorph::io {

namespace {
std::string errno_text() { return std::strerror(errno); }
}  // namespace

std::string file_name(const std::string& path) {
  const auto slash = path.find_last_of("/\\");
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

StatusOr<std::vector<std::uint8_t>> read_file(const std::string& path, std::uint64_t max_bytes) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return not_found(path + ": is a directory, not a file");
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    const bool missing = errno == ENOENT;
    Status s{missing ? StatusCode::kNotFound : StatusCode::kIoError, path + ": cannot open (" + errno_text() + ")"};
    return s;
  }
  std::vector<std::uint8_t> bytes;
  const auto size = std::filesystem::file_size(path, ec);
  if (!ec) {
    if (size > max_bytes) {
      std::fclose(f);
      return invalid_data(path + ": file is " + std::to_string(size) + " bytes, more than the limit of " +
                          std::to_string(max_bytes));
    }
    bytes.reserve(static_cast<std::size_t>(size));
  }
  std::uint8_t chunk[1 << 16];
  for (;;) {
    const std::size_t got = std::fread(chunk, 1, sizeof(chunk), f);
    bytes.insert(bytes.end(), chunk, chunk + got);
    if (bytes.size() > max_bytes) {
      std::fclose(f);
      return invalid_data(path + ": file is larger than the limit of " + std::to_string(max_bytes) + " bytes");
    }
    if (got < sizeof(chunk)) break;
  }
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return io_error(path + ": read failed");
  return bytes;
}

Status write_file_atomic(const std::string& path, std::span<const std::uint8_t> bytes) {
  static std::atomic<unsigned> counter{0};
#ifdef RMORPH_HAVE_POSIX_IO
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
#else
  const std::string tmp = path + ".tmp-" + std::to_string(counter++);
#endif
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (f == nullptr) return io_error(path + ": cannot write (" + errno_text() + ")");
  bool ok = bytes.empty() || std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  ok = std::fflush(f) == 0 && ok;
#ifdef RMORPH_HAVE_POSIX_IO
  ok = ok && ::fsync(::fileno(f)) == 0;
#endif
  const std::string reason = ok ? std::string() : errno_text();
  ok = std::fclose(f) == 0 && ok;
  std::error_code ec;
  if (!ok) {
    std::filesystem::remove(tmp, ec);
    return io_error(path + ": write failed (" + (reason.empty() ? errno_text() : reason) + ")");
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    return io_error(path + ": cannot replace the file (" + ec.message() + ")");
  }
  return ok_status();
}

Status write_file_atomic(const std::string& path, const std::string& text) {
  return write_file_atomic(
      path, std::span<const std::uint8_t>(reinterpret_cast<const std::uint8_t*>(text.data()), text.size()));
}

}  // namespace rmorph::io
