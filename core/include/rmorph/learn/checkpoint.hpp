// Checkpoint files of the learning loop (issue 7): `Learner::serialize()` bytes written atomically (temp
// file + rename, core/io), so a run killed at any moment leaves either the previous or the new
// checkpoint, never a torn one, and loses at most the iteration in progress.
#pragma once

#include <string>
#include <vector>

#include "rmorph/common/status.hpp"
#include "rmorph/learn/learn.hpp"

namespace rmorph::learn {

/// Writes the learner's state to `path` atomically. Errors: kIoError naming the path.
Status save_checkpoint(const std::string& path, const Learner& learner);

/// Reads `path` and restores a learner over `scans` / `names` (see Learner::restore). Errors: those of
/// io::read_file (kNotFound, kIoError naming the path) and of restore (kInvalidData naming the path).
StatusOr<Learner> load_checkpoint(const std::string& path, std::vector<mesh::Mesh> scans,
                                  std::vector<std::string> names, const LearnOptions& options = {});

}  // namespace rmorph::learn
