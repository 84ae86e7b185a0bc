// Helpers shared by the rmorph tests: paths to test data and a per-test temporary folder.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

namespace rmorph::test {

/// tests/data/<name>
inline std::string data_path(const std::string& name) { return std::string(RMORPH_TEST_DATA_DIR) + "/" + name; }

/// A fresh, empty folder under the build tree's tests/tmp, named after `tag` and this process. CTest runs
/// each test case in its own process, several at once: without the process id one process would empty
/// the folder another is writing to.
inline std::string temp_dir(const std::string& tag) {
  const std::filesystem::path dir =
      std::filesystem::path(RMORPH_TEST_TMP_DIR) / (tag + "-" + std::to_string(::getpid()));
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  std::filesystem::create_directories(dir);
  return dir.string();
}

}  // namespace rmorph::test
