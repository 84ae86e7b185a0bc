// Locale-independent number parsing and printing for the text formats (OBJ, STL, MTL). Private to
// rmorph_io. libc++ before LLVM 17 (Emscripten 3.1.6 among them) has no floating-point from_chars or
// to_chars; there the C library's strtod/snprintf are used with the locale's decimal point swapped for
// '.', as ply.cpp does.
#pragma once

#include <charconv>
#include <clocale>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>
#include <string_view>
#include <system_error>
#include <version>

#if defined(__cpp_lib_to_chars) && __cpp_lib_to_chars >= 201611L && !defined(RMORPH_PLY_NO_FP_CHARCONV)
#define RMORPH_TEXT_FP_CHARCONV 1
#else
#define RMORPH_TEXT_FP_CHARCONV 0
#endif

namespace rmorph::io::text_detail {

inline std::string_view locale_decimal_point() {
  const char* dp = std::localeconv()->decimal_point;
  return (dp == nullptr || *dp == '\0') ? std::string_view(".") : std::string_view(dp);
}

inline bool parse_double_c(std::string_view tok, double& out) {
  constexpr std::size_t kMaxToken = 128;
  if (tok.size() > kMaxToken) return false;
  std::string copy;
  const std::string_view dp = locale_decimal_point();
  for (char c : tok) {
    // ',' and blanks: strtod could accept them in some locales; 'x': no hex floats.
    if (c == ',' || c == 'x' || c == 'X' || c == ' ' || c == '\t' || c == '\n' || c == '\r') return false;
    if (c == '.') copy += dp;
    else copy += c;
  }
  char* end = nullptr;
  out = std::strtod(copy.c_str(), &end);
  return end == copy.c_str() + copy.size();
}

/// A whole token as a double (also "nan", "inf"); false if it is not a number.
inline bool parse_double(std::string_view tok, double& out) {
  if (!tok.empty() && tok[0] == '+') tok.remove_prefix(1);
  if (tok.empty() || tok[0] == '+' || (tok[0] == '-' && tok.size() > 1 && tok[1] == '+')) return false;
#if RMORPH_TEXT_FP_CHARCONV
  const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), out);
  if (r.ptr != tok.data() + tok.size()) return false;
  if (r.ec == std::errc::result_out_of_range) return parse_double_c(tok, out);
  return r.ec == std::errc();
#else
  return parse_double_c(tok, out);
#endif
}

/// A double narrowed to float, out-of-range values becoming ±inf (so the caller's finiteness check sees them).
inline float to_float(double v) {
  constexpr double kMax = std::numeric_limits<float>::max();
  if (v > kMax) return std::numeric_limits<float>::infinity();
  if (v < -kMax) return -std::numeric_limits<float>::infinity();
  return static_cast<float>(v);
}

/// A whole token as a signed 64-bit integer ('+' allowed); false otherwise or on overflow.
inline bool parse_int(std::string_view tok, std::int64_t& out) {
  if (!tok.empty() && tok[0] == '+') tok.remove_prefix(1);
  if (tok.empty() || tok[0] == '+') return false;
  const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), out);
  return r.ec == std::errc() && r.ptr == tok.data() + tok.size();
}

/// "%.9g" of a float (max_digits10: it reads back bit-exactly), independent of the locale.
inline void append_float(std::string& out, float v) {
  char buf[64];
#if RMORPH_TEXT_FP_CHARCONV
  const auto r = std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::general,
                               std::numeric_limits<float>::max_digits10);
  out.append(buf, r.ptr);
#else
  const int n = std::snprintf(buf, sizeof(buf), "%.9g", static_cast<double>(v));
  std::string s(buf, static_cast<std::size_t>(n > 0 ? n : 0));
  const std::string_view dp = locale_decimal_point();
  if (dp != ".") {
    const auto at = s.find(dp);
    if (at != std::string::npos) s.replace(at, dp.size(), ".");
  }
  out += s;
#endif
}

/// Untrusted words for messages: control and non-ASCII bytes become '?', long words are cut.
inline std::string printable(std::string_view s) {
  constexpr std::size_t kMax = 48;
  std::string out;
  for (std::size_t i = 0; i < s.size() && i < kMax; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    out += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (s.size() > kMax) out += "...";
  return out;
}

}  // namespace rmorph::io::text_detail
