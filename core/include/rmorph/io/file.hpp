// Whole-file reading and atomic writing. Every writer of rmorph goes through `write_file_atomic`, so a
// crash, a full disk or a Ctrl-C never leaves a half-written file in place of a good one.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "rmorph/common/status.hpp"

namespace rmorph::io {

/// Reads the whole file. Errors: kNotFound ("PATH: cannot open (No such file or directory)"),
/// kIoError on a read failure, kInvalidData when the file is larger than `max_bytes`
/// (default 4 GiB, refused before allocating).
StatusOr<std::vector<std::uint8_t>> read_file(const std::string& path,
                                              std::uint64_t max_bytes = (1ULL << 32));

/// Writes `bytes` to `path` atomically: to a temporary file beside it, flushed, then renamed over
/// `path`. On any failure the temporary is removed and an existing `path` is left untouched.
/// Errors: kIoError naming the path and the OS reason.
Status write_file_atomic(const std::string& path, std::span<const std::uint8_t> bytes);
Status write_file_atomic(const std::string& path, const std::string& text);

/// The last component of a path ("dir/scan.ply" -> "scan.ply"), used to name files in messages.
std::string file_name(const std::string& path);

}  // namespace rmorph::io
