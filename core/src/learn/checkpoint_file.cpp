// Checkpoint files of the learning loop (the paper's sec. 4 loop, issue 7): atomic writes through core/io.
#include "rmorph/learn/checkpoint.hpp"

#include "rmorph/io/file.hpp"

namespace rmorph::learn {

Status save_checkpoint(const std::string& path, const Learner& learner) {
  const std::vector<std::uint8_t> bytes = learner.serialize();
  return io::write_file_atomic(path, bytes);
}

StatusOr<Learner> load_checkpoint(const std::string& path, std::vector<mesh::Mesh> scans,
                                  std::vector<std::string> names, const LearnOptions& options) {
  RMORPH_ASSIGN_OR_RETURN(const std::vector<std::uint8_t> bytes, io::read_file(path));
  return Learner::restore(bytes, path, std::move(scans), std::move(names), options);
}

}  // namespace rmorph::learn
