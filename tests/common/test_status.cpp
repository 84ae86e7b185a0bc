// Status / StatusOr / progress and cancellation contracts.
#include <catch2/catch.hpp>

#include "rmorph/common/progress.hpp"
#include "rmorph/common/status.hpp"

using namespace rmorph;

namespace {
StatusOr<int> parse_positive(int v) {
  if (v <= 0) return invalid_argument("value " + std::to_string(v) + " is not positive");
  return v;
}
Status twice(int v, int* out) {
  RMORPH_ASSIGN_OR_RETURN(const int x, parse_positive(v));
  RMORPH_RETURN_IF_ERROR(parse_positive(x - 1));
  *out = 2 * x;
  return ok_status();
}
}  // namespace

TEST_CASE("StatusOr carries a value or an error", "[common]") {
  auto good = parse_positive(3);
  REQUIRE(good.ok());
  CHECK(*good == 3);
  auto bad = parse_positive(-1);
  REQUIRE_FALSE(bad.ok());
  CHECK(bad.status().code() == StatusCode::kInvalidArgument);
  CHECK(bad.status().message() == "value -1 is not positive");
}

TEST_CASE("return-if-error macros propagate the first error", "[common]") {
  int out = 0;
  CHECK(twice(5, &out).ok());
  CHECK(out == 10);
  const Status s = twice(1, &out);  // passes the first check, fails the second
  CHECK(s.message() == "value 0 is not positive");
  CHECK(out == 10);
  CHECK(twice(-2, &out).message() == "value -2 is not positive");
}

TEST_CASE("with_context prefixes the message and keeps the code", "[common]") {
  const Status s = invalid_data("vertex 3 has a NaN coordinate").with_context("scan.ply");
  CHECK(s.code() == StatusCode::kInvalidData);
  CHECK(s.message() == "scan.ply: vertex 3 has a NaN coordinate");
  CHECK(ok_status().with_context("x").ok());
  CHECK(std::string(status_code_name(StatusCode::kUnsupported)) == "unsupported");
}

TEST_CASE("progress reports are clamped and a cancel token is sticky", "[common]") {
  std::vector<double> seen;
  CallbackProgress sink([&](std::string_view phase, double f, std::string_view) {
    CHECK(phase == "pca");
    seen.push_back(f);
  });
  report_progress(&sink, "pca", -0.5);
  report_progress(&sink, "pca", 0.25);
  report_progress(&sink, "pca", 7.0);
  report_progress(nullptr, "pca", 0.5);  // a null sink is allowed
  CHECK(seen == std::vector<double>{0.0, 0.25, 1.0});

  CancelToken token;
  CHECK_FALSE(is_cancelled(&token));
  CHECK_FALSE(is_cancelled(nullptr));
  token.cancel();
  CHECK(is_cancelled(&token));
  CHECK(token.cancelled());
}
