// The PLY polygon file format (Greg Turk, "The PLY Polygon File Format", 1994): reader and writer.
#include "rmorph/io/ply.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <charconv>
#include <clocale>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <optional>
#include <string_view>
#include <string>
#include <system_error>
#include <type_traits>
#include <vector>
#include <version>

#include "rmorph/io/file.hpp"

// libc++ before LLVM 17 (Emscripten 3.1.6 among them) has no floating-point from_chars/to_chars; there the
// C library's strtod/snprintf are used, with the locale's decimal point swapped for '.'.
#if defined(__cpp_lib_to_chars) && __cpp_lib_to_chars >= 201611L && !defined(RMORPH_PLY_NO_FP_CHARCONV)
#define RMORPH_PLY_FP_CHARCONV 1
#else
#define RMORPH_PLY_FP_CHARCONV 0
#endif

namespace rmorph::io {

namespace {

// ---------------------------------------------------------------------------------------------------
// Types and the header

enum class Type : std::uint8_t { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

constexpr std::size_t type_size(Type t) {
  switch (t) {
    case Type::kInt8:
    case Type::kUint8: return 1;
    case Type::kInt16:
    case Type::kUint16: return 2;
    case Type::kInt32:
    case Type::kUint32:
    case Type::kFloat32: return 4;
    case Type::kFloat64: return 8;
  }
  return 1;
}

constexpr bool is_integer(Type t) { return t != Type::kFloat32 && t != Type::kFloat64; }

const char* type_name(Type t) {
  switch (t) {
    case Type::kInt8: return "char";
    case Type::kUint8: return "uchar";
    case Type::kInt16: return "short";
    case Type::kUint16: return "ushort";
    case Type::kInt32: return "int";
    case Type::kUint32: return "uint";
    case Type::kFloat32: return "float";
    case Type::kFloat64: return "double";
  }
  return "?";
}

std::optional<Type> parse_type(std::string_view s) {
  if (s == "char" || s == "int8") return Type::kInt8;
  if (s == "uchar" || s == "uint8") return Type::kUint8;
  if (s == "short" || s == "int16") return Type::kInt16;
  if (s == "ushort" || s == "uint16") return Type::kUint16;
  if (s == "int" || s == "int32") return Type::kInt32;
  if (s == "uint" || s == "uint32") return Type::kUint32;
  if (s == "float" || s == "float32") return Type::kFloat32;
  if (s == "double" || s == "float64") return Type::kFloat64;
  return std::nullopt;
}

/// What a property feeds in the mesh; everything else is skipped.
enum class Role : std::uint8_t { kSkip, kX, kY, kZ, kRed, kGreen, kBlue, kValid, kFaceIndices };

struct Property {
  std::string name;  ///< printable (see `printable`), used in messages and for matching
  bool is_list = false;
  Type count_type = Type::kUint8;  ///< lists only
  Type type = Type::kFloat32;      ///< the scalar's type, or the list items' type
  Role role = Role::kSkip;
};

struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::vector<Property> properties;
};

enum class Encoding { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct Header {
  Encoding encoding = Encoding::kAscii;
  std::vector<Element> elements;
  std::size_t body_offset = 0;  ///< first byte after the end_header line
  int vertex_element = -1;
  int face_element = -1;
};

/// Header words come from untrusted bytes: control and non-ASCII bytes become '?', long words are cut.
std::string printable(std::string_view s) {
  constexpr std::size_t kMax = 48;
  std::string out;
  for (std::size_t i = 0; i < s.size() && i < kMax; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    out += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (s.size() > kMax) out += "...";
  return out;
}

std::string quoted(std::string_view s) { return "'" + printable(s) + "'"; }

constexpr bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }
constexpr bool is_space(char c) { return is_blank(c) || c == '\n'; }

std::vector<std::string_view> split_words(std::string_view line) {
  std::vector<std::string_view> words;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_blank(line[i])) ++i;
    const std::size_t start = i;
    while (i < line.size() && !is_blank(line[i])) ++i;
    if (i > start) words.push_back(line.substr(start, i - start));
  }
  return words;
}

StatusOr<Header> parse_header(std::string_view text) {
  if (text.empty()) return invalid_data("empty file");
  if (text.substr(0, 3) != "ply") return invalid_data("not a PLY file (no 'ply' magic)");

  Header header;
  bool have_format = false;
  std::size_t pos = 0;
  int line_no = 0;
  for (;;) {
    if (pos >= text.size()) return invalid_data("the header has no end_header line");
    const std::size_t nl = text.find('\n', pos);
    const bool terminated = nl != std::string_view::npos;
    std::string_view line = text.substr(pos, terminated ? nl - pos : std::string_view::npos);
    pos = terminated ? nl + 1 : text.size();
    ++line_no;
    const std::vector<std::string_view> words = split_words(line);
    const std::string where = "header line " + std::to_string(line_no) + ": ";

    if (line_no == 1) {
      if (words.size() != 1 || words[0] != "ply") return invalid_data("not a PLY file (the first line is not 'ply')");
      continue;
    }
    if (words.empty()) continue;
    const std::string_view key = words[0];
    if (key == "end_header") {
      if (!have_format) return invalid_data("the header has no format line");
      header.body_offset = pos;
      break;
    }
    // A last line cut short by the end of the file is a truncated header, whatever it says.
    if (!terminated) return invalid_data("the header has no end_header line");

    if (key == "comment" || key == "obj_info") continue;
    if (key == "format") {
      if (have_format) return invalid_data(where + "a second format line");
      if (words.size() != 3) return invalid_data(where + "expected 'format <encoding> 1.0'");
      if (words[1] == "ascii") {
        header.encoding = Encoding::kAscii;
      } else if (words[1] == "binary_little_endian") {
        header.encoding = Encoding::kBinaryLittleEndian;
      } else if (words[1] == "binary_big_endian") {
        header.encoding = Encoding::kBinaryBigEndian;
      } else {
        return invalid_data(where + "unknown format " + quoted(words[1]) +
                            " (expected ascii, binary_little_endian or binary_big_endian)");
      }
      if (words[2] != "1.0") {
        return invalid_data(where + "unsupported PLY version " + quoted(words[2]) + " (expected 1.0)");
      }
      have_format = true;
    } else if (key == "element") {
      if (words.size() != 3) return invalid_data(where + "expected 'element <name> <count>'");
      Element e;
      e.name = printable(words[1]);
      const std::string_view c = words[2];
      const auto r = std::from_chars(c.data(), c.data() + c.size(), e.count);
      if (r.ec != std::errc() || r.ptr != c.data() + c.size()) {
        return invalid_data(where + "element " + e.name + " has a bad count " + quoted(c));
      }
      for (const Element& other : header.elements) {
        if (other.name == e.name) return invalid_data(where + "element " + e.name + " is declared twice");
      }
      header.elements.push_back(std::move(e));
    } else if (key == "property") {
      if (header.elements.empty()) return invalid_data(where + "a property before any element");
      Property p;
      if (words.size() >= 2 && words[1] == "list") {
        if (words.size() != 5) return invalid_data(where + "expected 'property list <count type> <type> <name>'");
        const auto ct = parse_type(words[2]);
        const auto it = parse_type(words[3]);
        if (!ct) return invalid_data(where + "unknown type " + quoted(words[2]));
        if (!it) return invalid_data(where + "unknown type " + quoted(words[3]));
        if (!is_integer(*ct)) {
          return invalid_data(where + "a list count must be an integer type, not " + type_name(*ct));
        }
        p.is_list = true;
        p.count_type = *ct;
        p.type = *it;
        p.name = printable(words[4]);
      } else {
        if (words.size() != 3) return invalid_data(where + "expected 'property <type> <name>'");
        const auto t = parse_type(words[1]);
        if (!t) return invalid_data(where + "unknown type " + quoted(words[1]));
        p.type = *t;
        p.name = printable(words[2]);
      }
      header.elements.back().properties.push_back(std::move(p));
    } else {
      return invalid_data(where + "unknown keyword " + quoted(key));
    }
  }
  return header;
}

/// Colours PLY files carry: uchar 0..255, ushort 0..65535, or float/double 0..1.
bool is_color_type(Type t) {
  return t == Type::kUint8 || t == Type::kUint16 || t == Type::kFloat32 || t == Type::kFloat64;
}

Status assign_roles(Header& header, const PlyReadOptions& options) {
  for (std::size_t k = 0; k < header.elements.size(); ++k) {
    const Element& e = header.elements[k];
    if (static_cast<std::int64_t>(std::min<std::uint64_t>(e.count, std::uint64_t{1} << 62)) > options.max_elements) {
      return invalid_data("the header declares " + std::to_string(e.count) + " " + e.name +
                          " elements, more than the limit of " + std::to_string(options.max_elements));
    }
    if (e.name == "vertex") header.vertex_element = static_cast<int>(k);
    if (e.name == "face") header.face_element = static_cast<int>(k);
  }
  if (header.vertex_element < 0) return invalid_data("the header declares no vertex element");

  Element& v = header.elements[static_cast<std::size_t>(header.vertex_element)];
  auto find = [](Element& e, std::string_view name) -> Property* {
    for (Property& p : e.properties) {
      if (p.name == name) return &p;
    }
    return nullptr;
  };
  auto scalar_role = [&](Element& e, std::string_view name, Role role, bool required) -> Status {
    Property* p = find(e, name);
    if (p == nullptr) {
      return required ? invalid_data("the vertex element has no '" + std::string(name) + "' property") : ok_status();
    }
    if (p->is_list) return invalid_data("vertex property '" + p->name + "' is a list; expected a scalar");
    p->role = role;
    return ok_status();
  };
  RMORPH_RETURN_IF_ERROR(scalar_role(v, "x", Role::kX, true));
  RMORPH_RETURN_IF_ERROR(scalar_role(v, "y", Role::kY, true));
  RMORPH_RETURN_IF_ERROR(scalar_role(v, "z", Role::kZ, true));
  RMORPH_RETURN_IF_ERROR(scalar_role(v, "valid", Role::kValid, false));
  for (const char* prefix : {"", "diffuse_"}) {
    const std::string r = std::string(prefix) + "red";
    const std::string g = std::string(prefix) + "green";
    const std::string b = std::string(prefix) + "blue";
    if (find(v, r) == nullptr || find(v, g) == nullptr || find(v, b) == nullptr) continue;
    RMORPH_RETURN_IF_ERROR(scalar_role(v, r, Role::kRed, true));
    RMORPH_RETURN_IF_ERROR(scalar_role(v, g, Role::kGreen, true));
    RMORPH_RETURN_IF_ERROR(scalar_role(v, b, Role::kBlue, true));
    for (const std::string& name : {r, g, b}) {
      const Property* p = find(v, name);
      if (!is_color_type(p->type)) {
        return invalid_data("vertex property '" + name + "' has type " + type_name(p->type) +
                            "; colours must be uchar, ushort, float or double");
      }
    }
    break;
  }

  // An empty face element (point clouds) needs no list.
  if (header.face_element >= 0 && header.elements[static_cast<std::size_t>(header.face_element)].count > 0) {
    Element& f = header.elements[static_cast<std::size_t>(header.face_element)];
    Property* p = find(f, "vertex_indices");
    if (p == nullptr) p = find(f, "vertex_index");
    if (p == nullptr) return invalid_data("the face element has no vertex_indices list");
    if (!p->is_list) return invalid_data("face property '" + p->name + "' is not a list");
    if (!is_integer(p->type)) {
      return invalid_data("face property '" + p->name + "' has index type " + type_name(p->type) +
                          "; indices must be integers");
    }
    p->role = Role::kFaceIndices;
  }
  return ok_status();
}

// ---------------------------------------------------------------------------------------------------
// Colour and number conversion

using mesh::srgb_to_linear;  // IEC 61966-2-1, on doubles
using mesh::linear_to_srgb;

/// A file colour (uchar, ushort, or float/double in [0, 1], sRGB-encoded) as linear RGB. Non-finite
/// float values pass through unchanged so that validation names them.
float decode_color(Type t, double v) {
  switch (t) {
    case Type::kUint8: return mesh::srgb8_to_linear(static_cast<std::uint8_t>(v));
    case Type::kUint16: return static_cast<float>(srgb_to_linear(v / 65535.0));
    default: return std::isfinite(v) ? static_cast<float>(srgb_to_linear(v)) : static_cast<float>(v);
  }
}

/// double -> float without undefined behaviour for values beyond float's range (they become ±inf).
float to_float(double v) {
  constexpr double kMax = std::numeric_limits<float>::max();
  if (v > kMax) return std::numeric_limits<float>::infinity();
  if (v < -kMax) return -std::numeric_limits<float>::infinity();
  return static_cast<float>(v);
}

std::uint8_t linear_to_uchar(float v) {
  const double s = linear_to_srgb(v);
  if (!(s > 0.0)) return 0;  // also NaN (a missing vertex's colour may be anything)
  return static_cast<std::uint8_t>(std::lround(std::min(s, 1.0) * 255.0));
}

std::string_view locale_decimal_point() {
  const char* dp = std::localeconv()->decimal_point;
  return (dp == nullptr || *dp == '\0') ? std::string_view(".") : std::string_view(dp);
}

/// strtod/strtof on a whole token with '.' as the decimal point whatever the C locale says.
template <typename F>
bool parse_float_c(std::string_view tok, F& out) {
  constexpr std::size_t kMaxToken = 128;
  if (tok.size() > kMaxToken) return false;
  for (char c : tok) {
    // ',' and blanks: strtod could accept them in some locales; 'x': from_chars reads no hex floats.
    if (c == ',' || c == 'x' || c == 'X' || is_space(c)) return false;
  }
  std::string copy;
  const std::string_view dp = locale_decimal_point();
  for (char c : tok) {
    if (c == '.') copy += dp;
    else copy += c;
  }
  char* end = nullptr;
  if constexpr (std::is_same_v<F, float>) out = std::strtof(copy.c_str(), &end);
  else out = std::strtod(copy.c_str(), &end);
  return end == copy.c_str() + copy.size();
}

/// Parses a whole token as a floating-point number (also "nan", "inf"). False if it is not one.
template <typename F>
bool parse_float(std::string_view tok, F& out) {
  if (!tok.empty() && tok[0] == '+') tok.remove_prefix(1);
  if (tok.empty() || tok[0] == '+' || (tok[0] == '-' && tok.size() > 1 && tok[1] == '+')) return false;
#if RMORPH_PLY_FP_CHARCONV
  const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), out);
  if (r.ptr != tok.data() + tok.size()) return false;
  // On overflow or underflow from_chars leaves `out` untouched; strtod's ±inf or 0 is the answer wanted.
  if (r.ec == std::errc::result_out_of_range) return parse_float_c(tok, out);
  return r.ec == std::errc();
#else
  return parse_float_c(tok, out);
#endif
}

/// "%.9g" of a float (max_digits10, so it reads back bit-exactly), independent of the locale.
void append_float(std::string& out, float v) {
  char buf[64];
#if RMORPH_PLY_FP_CHARCONV
  const auto r = std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::general,
                               std::numeric_limits<float>::max_digits10);
  out.append(buf, r.ptr);
#else
  const int n = std::snprintf(buf, sizeof(buf), "%.9g", static_cast<double>(v));
  std::string s(buf, static_cast<std::size_t>(std::max(n, 0)));
  const std::string_view dp = locale_decimal_point();
  if (dp != ".") {
    const auto at = s.find(dp);
    if (at != std::string::npos) s.replace(at, dp.size(), ".");
  }
  out += s;
#endif
}

// ---------------------------------------------------------------------------------------------------
// Cursors over the body: one reads binary values, the other ascii tokens, both from the byte span.

enum class Read : std::uint8_t {
  kOk,
  kEnd,         ///< the data ends inside the element
  kEol,         ///< ascii: the line ends before the element does
  kExtra,       ///< ascii: the line goes on after the element's last value
  kBadNumber,   ///< ascii: a token that is not a number of the property's type
  kOutOfRange,  ///< ascii: an integer outside the property's type
};

template <bool kSwap>
class BinaryCursor {
 public:
  BinaryCursor(const std::uint8_t* p, const std::uint8_t* end) : p_(p), end_(end) {}

  static std::uint64_t min_record_bytes(const Element& e) {
    std::uint64_t n = 0;
    for (const Property& p : e.properties) {
      n += p.is_list ? type_size(p.count_type) : type_size(p.type);
      if (p.role == Role::kFaceIndices) n += 3 * type_size(p.type);
    }
    return n;
  }
  /// True if `count` records of at least `min_bytes` each can fit in what is left.
  [[nodiscard]] bool can_hold(std::uint64_t count, std::uint64_t min_bytes) const {
    return min_bytes == 0 || count <= remaining() / min_bytes;
  }

  void begin_record() {}
  Read end_record() { return Read::kOk; }
  [[nodiscard]] std::string_view bad_token() const { return {}; }

  Read scalar(Type t, double& out) { return load_as(t, out); }
  Read integer(Type t, std::int64_t& out) { return load_as(t, out); }

  /// Reads one value of type `t` into `out`; a float type into an integer `Out` is kBadNumber (excluded
  /// by the header checks).
  template <typename Out>
  Read load_as(Type t, Out& out) {
    const std::size_t n = type_size(t);
    if (remaining() < n) return Read::kEnd;
    switch (t) {
      case Type::kInt8: out = static_cast<Out>(load<std::int8_t>()); break;
      case Type::kUint8: out = static_cast<Out>(load<std::uint8_t>()); break;
      case Type::kInt16: out = static_cast<Out>(load<std::int16_t>()); break;
      case Type::kUint16: out = static_cast<Out>(load<std::uint16_t>()); break;
      case Type::kInt32: out = static_cast<Out>(load<std::int32_t>()); break;
      case Type::kUint32: out = static_cast<Out>(load<std::uint32_t>()); break;
      case Type::kFloat32:
      case Type::kFloat64:
        if constexpr (std::is_floating_point_v<Out>) {
          out = t == Type::kFloat32 ? static_cast<Out>(load<float>()) : static_cast<Out>(load<double>());
          break;
        } else {
          return Read::kBadNumber;
        }
    }
    p_ += n;
    return Read::kOk;
  }

  /// Checks that `n` list items of type `t` are there (so a huge count is refused before reading).
  Read expect_items(Type t, std::int64_t n) const {
    return static_cast<std::uint64_t>(n) <= remaining() / type_size(t) ? Read::kOk : Read::kEnd;
  }

  Read skip_items(Type t, std::int64_t n) {
    if (expect_items(t, n) != Read::kOk) return Read::kEnd;
    p_ += static_cast<std::size_t>(n) * type_size(t);
    return Read::kOk;
  }

 private:
  [[nodiscard]] std::size_t remaining() const { return static_cast<std::size_t>(end_ - p_); }

  template <typename T>
  T load() const {
    std::array<unsigned char, sizeof(T)> b{};
    std::memcpy(b.data(), p_, sizeof(T));
    if constexpr (kSwap && sizeof(T) > 1) std::reverse(b.begin(), b.end());
    T v;
    std::memcpy(&v, b.data(), sizeof(T));
    return v;
  }

  const std::uint8_t* p_;
  const std::uint8_t* end_;
};

/// Ascii records are one element per line (Turk's spec); blank lines between records are tolerated.
class AsciiCursor {
 public:
  AsciiCursor(const char* p, const char* end) : p_(p), end_(end) {}

  static std::uint64_t min_record_bytes(const Element& e) {
    // Each value is at least one character and one separator (space or the newline).
    std::uint64_t tokens = 0;
    for (const Property& p : e.properties) tokens += p.role == Role::kFaceIndices ? 4 : 1;
    return 2 * tokens;
  }
  [[nodiscard]] bool can_hold(std::uint64_t count, std::uint64_t min_bytes) const {
    // The last record may lack its newline, hence the + 1.
    return min_bytes == 0 || count <= (remaining() + 1) / min_bytes;
  }

  void begin_record() {
    while (p_ != end_ && is_space(*p_)) ++p_;
  }

  Read end_record() {
    while (p_ != end_ && is_blank(*p_)) ++p_;
    if (p_ == end_) return Read::kOk;
    if (*p_ == '\n') {
      ++p_;
      return Read::kOk;
    }
    return Read::kExtra;
  }

  [[nodiscard]] std::string_view bad_token() const { return bad_; }

  Read scalar(Type t, double& out) {
    std::string_view tok;
    const Read r = token(tok);
    if (r != Read::kOk) return r;
    if (is_integer(t)) {
      std::int64_t i = 0;
      const Read ri = to_integer(t, tok, i);
      out = static_cast<double>(i);
      return ri;
    }
    bool good = false;
    if (t == Type::kFloat32) {
      float f = 0;
      good = parse_float(tok, f);
      out = f;
    } else {
      good = parse_float(tok, out);
    }
    if (!good) {
      bad_ = tok;
      return at_end(tok) ? Read::kEnd : Read::kBadNumber;
    }
    return Read::kOk;
  }

  Read integer(Type t, std::int64_t& out) {
    std::string_view tok;
    const Read r = token(tok);
    if (r != Read::kOk) return r;
    return to_integer(t, tok, out);
  }

  Read expect_items(Type /*t*/, std::int64_t /*n*/) const { return Read::kOk; }

  Read skip_items(Type t, std::int64_t n) {
    double ignored = 0;
    for (std::int64_t k = 0; k < n; ++k) {
      const Read r = scalar(t, ignored);
      if (r != Read::kOk) return r;
    }
    return Read::kOk;
  }

 private:
  [[nodiscard]] std::size_t remaining() const { return static_cast<std::size_t>(end_ - p_); }

  Read token(std::string_view& tok) {
    while (p_ != end_ && is_blank(*p_)) ++p_;
    if (p_ == end_) return Read::kEnd;
    if (*p_ == '\n') {
      // A line cut short where nothing but white space follows is a truncated file.
      const char* q = p_;
      while (q != end_ && is_space(*q)) ++q;
      return q == end_ ? Read::kEnd : Read::kEol;
    }
    const char* start = p_;
    while (p_ != end_ && !is_space(*p_)) ++p_;
    tok = std::string_view(start, static_cast<std::size_t>(p_ - start));
    return Read::kOk;
  }

  /// A malformed last token that the end of the file cuts is a truncation ("1.5e-" of "1.5e-3").
  [[nodiscard]] bool at_end(std::string_view tok) const { return tok.data() + tok.size() == end_; }

  Read to_integer(Type t, std::string_view tok, std::int64_t& out) {
    bad_ = tok;
    std::string_view digits = tok;
    if (!digits.empty() && digits[0] == '+') digits.remove_prefix(1);
    if (digits.empty() || digits[0] == '+') return Read::kBadNumber;
    const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), out);
    if (r.ptr != digits.data() + digits.size()) return at_end(tok) ? Read::kEnd : Read::kBadNumber;
    if (r.ec == std::errc::result_out_of_range) return Read::kOutOfRange;
    if (r.ec != std::errc()) return Read::kBadNumber;
    std::int64_t lo = 0;
    std::int64_t hi = 0;
    switch (t) {
      case Type::kInt8: lo = -128; hi = 127; break;
      case Type::kUint8: hi = 255; break;
      case Type::kInt16: lo = -32768; hi = 32767; break;
      case Type::kUint16: hi = 65535; break;
      case Type::kInt32:
        lo = std::numeric_limits<std::int32_t>::min();
        hi = std::numeric_limits<std::int32_t>::max();
        break;
      case Type::kUint32: hi = std::numeric_limits<std::uint32_t>::max(); break;
      default: return Read::kBadNumber;
    }
    return (out < lo || out > hi) ? Read::kOutOfRange : Read::kOk;
  }

  const char* p_;
  const char* end_;
  std::string_view bad_;
};

// ---------------------------------------------------------------------------------------------------
// The body

/// Where the parsed values go; all null in a dry run (which only looks for the first error).
struct Sinks {
  float* positions = nullptr;  ///< 3 per vertex
  float* colors = nullptr;     ///< 3 per vertex
  std::uint8_t* valid = nullptr;
  std::vector<std::int32_t>* triangles = nullptr;
};

Status read_error(Read r, std::string_view bad, const Element& e, std::uint64_t i, const Property* p, Type t) {
  const std::string label = e.name + " " + std::to_string(i);
  const std::string prop = p != nullptr ? "property '" + p->name + "'" : std::string("a property");
  switch (r) {
    case Read::kEnd:
      return invalid_data("truncated: " + label + " of " + std::to_string(e.count) + " ends past the end of the file");
    case Read::kEol: return invalid_data(label + ": the line ends before " + prop);
    case Read::kExtra: return invalid_data(label + ": the line has more values than the header declares");
    case Read::kBadNumber:
      return invalid_data(label + ": " + prop + ": " + quoted(bad) + " is not a valid " + type_name(t));
    case Read::kOutOfRange:
      return invalid_data(label + ": " + prop + ": " + quoted(bad) + " is out of range for " + type_name(t));
    case Read::kOk: break;
  }
  return internal_error("read_error called without an error");
}

template <class Cursor>
Status parse_element(Cursor& cur, const Element& e, std::int64_t num_vertices, const Sinks& out) {
  std::vector<std::int32_t> polygon;
  for (std::uint64_t i = 0; i < e.count; ++i) {
    cur.begin_record();
    for (const Property& p : e.properties) {
      if (!p.is_list) {
        double v = 0;
        const Read r = cur.scalar(p.type, v);
        if (r != Read::kOk) return read_error(r, cur.bad_token(), e, i, &p, p.type);
        switch (p.role) {
          case Role::kX:
          case Role::kY:
          case Role::kZ:
            if (out.positions != nullptr) {
              const auto axis = static_cast<std::size_t>(p.role) - static_cast<std::size_t>(Role::kX);
              out.positions[3 * i + axis] = to_float(v);
            }
            break;
          case Role::kRed:
          case Role::kGreen:
          case Role::kBlue:
            if (out.colors != nullptr) {
              const auto channel = static_cast<std::size_t>(p.role) - static_cast<std::size_t>(Role::kRed);
              out.colors[3 * i + channel] = decode_color(p.type, v);
            }
            break;
          case Role::kValid:
            if (out.valid != nullptr) out.valid[i] = v != 0.0 ? 1 : 0;
            break;
          default: break;
        }
        continue;
      }
      std::int64_t n = 0;
      Read r = cur.integer(p.count_type, n);
      if (r != Read::kOk) return read_error(r, cur.bad_token(), e, i, &p, p.count_type);
      if (n < 0) {
        return invalid_data(e.name + " " + std::to_string(i) + ": property '" + p.name + "' has a negative length (" +
                            std::to_string(n) + ")");
      }
      if (p.role != Role::kFaceIndices) {
        r = cur.skip_items(p.type, n);
        if (r != Read::kOk) return read_error(r, cur.bad_token(), e, i, &p, p.type);
        continue;
      }
      if (n < 3) {
        return invalid_data(e.name + " " + std::to_string(i) + " has " + std::to_string(n) +
                            " vertices (a face needs at least 3)");
      }
      r = cur.expect_items(p.type, n);
      if (r != Read::kOk) return read_error(r, cur.bad_token(), e, i, &p, p.type);
      polygon.clear();
      for (std::int64_t k = 0; k < n; ++k) {
        std::int64_t index = 0;
        r = cur.integer(p.type, index);
        if (r != Read::kOk) return read_error(r, cur.bad_token(), e, i, &p, p.type);
        if (index < 0 || index >= num_vertices) {
          return invalid_data(e.name + " " + std::to_string(i) + " refers to vertex " + std::to_string(index) +
                              " but there are " + std::to_string(num_vertices) + " vertices");
        }
        polygon.push_back(static_cast<std::int32_t>(index));
      }
      if (out.triangles != nullptr) {
        // Fan triangulation: (v0, v_k, v_k+1) keeps the polygon's winding.
        for (std::size_t k = 1; k + 1 < polygon.size(); ++k) {
          out.triangles->push_back(polygon[0]);
          out.triangles->push_back(polygon[k]);
          out.triangles->push_back(polygon[k + 1]);
        }
      }
    }
    const Read r = cur.end_record();
    if (r != Read::kOk) return read_error(r, cur.bad_token(), e, i, nullptr, Type::kUint8);
  }
  return ok_status();
}

template <class Cursor>
Status parse_body(Cursor& cur, const Header& header, mesh::Mesh& mesh) {
  const Element& vertices = header.elements[static_cast<std::size_t>(header.vertex_element)];
  const auto num_vertices = static_cast<std::int64_t>(vertices.count);
  std::vector<std::int32_t> triangles;
  for (std::size_t k = 0; k < header.elements.size(); ++k) {
    const Element& e = header.elements[k];
    if (e.count == 0 || e.properties.empty()) continue;
    const bool is_vertex = static_cast<int>(k) == header.vertex_element;
    const bool is_face = static_cast<int>(k) == header.face_element;
    if (!cur.can_hold(e.count, Cursor::min_record_bytes(e))) {
      // The data cannot hold what the header declares: find the first error without allocating.
      RMORPH_RETURN_IF_ERROR(parse_element(cur, e, num_vertices, Sinks{}));
      return invalid_data("truncated: the data is too short for " + std::to_string(e.count) + " " + e.name +
                          " elements");
    }
    Sinks sinks;
    if (is_vertex) {
      // Eigen::Index is 32-bit under wasm32; 3·n floats must be addressable.
      if (e.count > static_cast<std::uint64_t>(std::numeric_limits<Eigen::Index>::max() / 3)) {
        return invalid_data("the header declares " + std::to_string(e.count) + " vertices, too many for this build");
      }
      const auto n = static_cast<Eigen::Index>(e.count);
      mesh.positions.resize(3, n);
      sinks.positions = mesh.positions.data();
      bool has_color = false;
      bool has_valid = false;
      for (const Property& p : e.properties) {
        has_color = has_color || p.role == Role::kRed;
        has_valid = has_valid || p.role == Role::kValid;
      }
      if (has_color) {
        mesh.colors.resize(3, n);
        sinks.colors = mesh.colors.data();
      }
      if (has_valid) {
        mesh.valid.resize(n);
        sinks.valid = mesh.valid.data();
      }
    } else if (is_face) {
      triangles.reserve(3 * static_cast<std::size_t>(e.count));
      sinks.triangles = &triangles;
    }
    RMORPH_RETURN_IF_ERROR(parse_element(cur, e, num_vertices, sinks));
  }
  const auto num_triangles = static_cast<Eigen::Index>(triangles.size() / 3);
  mesh.triangles = Eigen::Map<const Matrix3Xi>(triangles.data(), 3, num_triangles);
  return ok_status();
}

Status parse(std::span<const std::uint8_t> bytes, const PlyReadOptions& options, mesh::Mesh& mesh) {
  const std::string_view text(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  RMORPH_ASSIGN_OR_RETURN(Header header, parse_header(text));
  RMORPH_RETURN_IF_ERROR(assign_roles(header, options));
  const std::uint8_t* begin = bytes.data() + header.body_offset;
  const std::uint8_t* end = bytes.data() + bytes.size();
  constexpr bool kLittleHost = std::endian::native == std::endian::little;
  switch (header.encoding) {
    case Encoding::kAscii: {
      AsciiCursor cur(text.data() + header.body_offset, text.data() + text.size());
      return parse_body(cur, header, mesh);
    }
    case Encoding::kBinaryLittleEndian: {
      BinaryCursor<!kLittleHost> cur(begin, end);
      return parse_body(cur, header, mesh);
    }
    case Encoding::kBinaryBigEndian: {
      BinaryCursor<kLittleHost> cur(begin, end);
      return parse_body(cur, header, mesh);
    }
  }
  return internal_error("unknown PLY encoding");
}

// ---------------------------------------------------------------------------------------------------
// Writing

class LittleEndianWriter {
 public:
  explicit LittleEndianWriter(std::vector<std::uint8_t>& out) : out_(out) {}
  void u8(std::uint8_t v) { out_.push_back(v); }
  void f32(float v) {
    std::uint32_t bits = 0;
    std::memcpy(&bits, &v, sizeof(bits));
    put(bits);
  }
  void i32(std::int32_t v) { put(static_cast<std::uint32_t>(v)); }

 private:
  void put(std::uint32_t v) {
    for (int k = 0; k < 4; ++k) out_.push_back(static_cast<std::uint8_t>(v >> (8 * k)));
  }
  std::vector<std::uint8_t>& out_;
};

}  // namespace

float srgb_to_linear(float v) { return static_cast<float>(mesh::srgb_to_linear(static_cast<double>(v))); }
float linear_to_srgb(float v) { return static_cast<float>(mesh::linear_to_srgb(static_cast<double>(v))); }

StatusOr<mesh::Mesh> read_ply_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                    const PlyReadOptions& options) {
  mesh::Mesh mesh;
  const Status parsed = parse(bytes, options, mesh);
  if (!parsed.ok()) return parsed.with_context(name);
  const Status valid = mesh::validate(mesh, options.validate);
  if (!valid.ok()) return valid.with_context(name);
  return mesh;
}

StatusOr<mesh::Mesh> read_ply(const std::string& path, const PlyReadOptions& options) {
  RMORPH_ASSIGN_OR_RETURN(const std::vector<std::uint8_t> bytes, read_file(path));
  return read_ply_bytes(bytes, file_name(path), options);
}

StatusOr<std::vector<std::uint8_t>> write_ply_bytes(const mesh::Mesh& mesh, const PlyWriteOptions& options) {
  RMORPH_RETURN_IF_ERROR(mesh::validate(mesh));
  const bool ascii = options.format == PlyFormat::kAscii;
  const Eigen::Index n = mesh.num_vertices();
  const Eigen::Index f = mesh.num_triangles();

  std::string head = "ply\nformat ";
  head += ascii ? "ascii 1.0\n" : "binary_little_endian 1.0\n";
  head += "comment generated by rmorph\n";
  head += "element vertex " + std::to_string(n) + "\n";
  head += "property float x\nproperty float y\nproperty float z\n";
  if (mesh.has_colors()) head += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (mesh.has_mask()) head += "property uchar valid\n";
  head += "element face " + std::to_string(f) + "\n";
  head += "property list uchar int vertex_indices\n";
  head += "end_header\n";

  std::vector<std::uint8_t> out(head.begin(), head.end());
  if (ascii) {
    std::string body;
    for (Eigen::Index i = 0; i < n; ++i) {
      for (int c = 0; c < 3; ++c) {
        if (c > 0) body += ' ';
        append_float(body, mesh.positions(c, i));
      }
      if (mesh.has_colors()) {
        for (int c = 0; c < 3; ++c) body += ' ' + std::to_string(linear_to_uchar(mesh.colors(c, i)));
      }
      if (mesh.has_mask()) body += mesh.valid[i] != 0 ? " 1" : " 0";
      body += '\n';
    }
    for (Eigen::Index t = 0; t < f; ++t) {
      body += "3 " + std::to_string(mesh.triangles(0, t)) + ' ' + std::to_string(mesh.triangles(1, t)) + ' ' +
              std::to_string(mesh.triangles(2, t)) + '\n';
    }
    out.insert(out.end(), body.begin(), body.end());
    return out;
  }
  const std::size_t vertex_bytes = 12 + (mesh.has_colors() ? 3 : 0) + (mesh.has_mask() ? 1 : 0);
  out.reserve(out.size() + static_cast<std::size_t>(n) * vertex_bytes + static_cast<std::size_t>(f) * 13);
  LittleEndianWriter w(out);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) w.f32(mesh.positions(c, i));
    if (mesh.has_colors()) {
      for (int c = 0; c < 3; ++c) w.u8(linear_to_uchar(mesh.colors(c, i)));
    }
    if (mesh.has_mask()) w.u8(mesh.valid[i] != 0 ? 1 : 0);
  }
  for (Eigen::Index t = 0; t < f; ++t) {
    w.u8(3);
    for (int c = 0; c < 3; ++c) w.i32(mesh.triangles(c, t));
  }
  return out;
}

Status write_ply(const std::string& path, const mesh::Mesh& mesh, const PlyWriteOptions& options) {
  const StatusOr<std::vector<std::uint8_t>> bytes = write_ply_bytes(mesh, options);
  if (!bytes.ok()) return bytes.status().with_context(file_name(path));
  return write_file_atomic(path, *bytes);
}

}  // namespace rmorph::io
