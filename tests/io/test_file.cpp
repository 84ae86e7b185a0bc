// Whole-file reading and atomic writing.
#include <catch2/catch.hpp>

#include <filesystem>

#include "rmorph/io/file.hpp"
#include "test_util.hpp"

using namespace rmorph;

TEST_CASE("write_file_atomic replaces a file and leaves no temporary behind", "[io][file]") {
  const std::string dir = test::temp_dir("file");
  const std::string path = dir + "/a.bin";
  REQUIRE(io::write_file_atomic(path, std::string("first")).ok());
  REQUIRE(io::write_file_atomic(path, std::string("second")).ok());
  auto bytes = io::read_file(path);
  REQUIRE(bytes.ok());
  CHECK(std::string(bytes->begin(), bytes->end()) == "second");
  int entries = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) entries += e.is_regular_file() ? 1 : 0;
  CHECK(entries == 1);
}

TEST_CASE("file errors name the path", "[io][file]") {
  const std::string dir = test::temp_dir("file_errors");
  auto missing = io::read_file(dir + "/nope.ply");
  CHECK(missing.status().code() == StatusCode::kNotFound);
  CHECK(missing.status().message().find("nope.ply: cannot open") != std::string::npos);
  CHECK(io::read_file(dir).status().message().find("is a directory") != std::string::npos);
  const Status s = io::write_file_atomic(dir + "/no/such/dir/x.glb", std::string("x"));
  CHECK(s.code() == StatusCode::kIoError);
  CHECK(s.message().find("x.glb: cannot write") != std::string::npos);
  REQUIRE(io::write_file_atomic(dir + "/big", std::string(100, 'a')).ok());
  CHECK(io::read_file(dir + "/big", 10).status().code() == StatusCode::kInvalidData);
  CHECK(io::read_file(dir + "/big", 100).ok());
  CHECK(io::file_name("a/b/c.ply") == "c.ply");
  CHECK(io::file_name("c.ply") == "c.ply");
}
