// Statismo content → morphable model (see rmorph/io/statismo.hpp): validation and the conversion of
// each group to the orthogonal-column form of model::LinearModel (eq. 5). No HDF5 here.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <string>

#include <Eigen/Eigenvalues>
#include <nlohmann/json.hpp>

#include "rmorph/io/model_file.hpp"
#include "rmorph/io/statismo.hpp"

namespace rmorph::io {
namespace {

using json = nlohmann::json;

std::string dims_text(const std::vector<std::uint64_t>& dims) {
  if (dims.empty()) return "a scalar";
  std::string s;
  for (std::size_t i = 0; i < dims.size(); ++i) s += (i ? " × " : "") + std::to_string(dims[i]);
  return s;
}

Status all_finite(const std::vector<float>& v, const std::string& path) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) return invalid_data(path + "[" + std::to_string(i) + "] is not finite");
  }
  return ok_status();
}

/// The group's d = 3n and k, checked against each other.
struct GroupSize {
  std::uint64_t d = 0, k = 0;
};

StatusOr<GroupSize> check_group(const StatismoGroup& g, const std::string& name) {
  const std::string m = name + "/model/";
  GroupSize s;
  if (g.mean.dims.size() != 1 || g.mean.dims[0] == 0 || g.mean.dims[0] % 3 != 0) {
    return invalid_data(m + "mean is " + dims_text(g.mean.dims) + ", expected 3n values");
  }
  s.d = g.mean.dims[0];
  if (g.variance.dims.size() != 1) return invalid_data(m + "pcaVariance is " + dims_text(g.variance.dims) + ", expected k values");
  s.k = g.variance.dims[0];
  if (g.basis.dims.size() != 2 || g.basis.dims[0] != s.d || g.basis.dims[1] != s.k) {
    return invalid_data(m + "pcaBasis is " + dims_text(g.basis.dims) + ", expected " + std::to_string(s.d) + " × " +
                        std::to_string(s.k) + " (mean × pcaVariance)");
  }
  if (g.mean.values.size() != s.d || g.variance.values.size() != s.k || g.basis.values.size() != s.d * s.k) {
    return invalid_data(m + ": the values do not fill the datasets' dimensions");
  }
  RMORPH_RETURN_IF_ERROR(all_finite(g.mean.values, m + "mean"));
  RMORPH_RETURN_IF_ERROR(all_finite(g.basis.values, m + "pcaBasis"));
  RMORPH_RETURN_IF_ERROR(all_finite(g.variance.values, m + "pcaVariance"));
  for (std::size_t i = 0; i < g.variance.values.size(); ++i) {
    if (g.variance.values[i] < 0) {
      return invalid_data(m + "pcaVariance[" + std::to_string(i) + "] is " + std::to_string(g.variance.values[i]) +
                          ", a variance cannot be negative");
    }
  }
  if (!std::isfinite(g.noise_variance) || g.noise_variance < 0) {
    return invalid_data(m + "noiseVariance is " + std::to_string(g.noise_variance) + ", expected a finite number >= 0");
  }
  return s;
}

/// C (d × k, from U·√λ or the 0.8 basis) re-expressed with orthogonal columns sorted by norm: the Gram
/// CᵀC (a float product) = VΛVᵀ (solved in double), C' = CV, w = √Λ. Keeps CCᵀ, hence the model's
/// Gaussian, up to float rounding.
model::LinearModel to_linear_model(const StatismoGroup& g, const GroupSize& s, bool basis_is_orthonormal) {
  const auto d = static_cast<Eigen::Index>(s.d);
  const auto k = static_cast<Eigen::Index>(s.k);
  model::LinearModel lm;
  lm.mean = Eigen::Map<const VectorXf>(g.mean.values.data(), d);
  MatrixXf c = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      g.basis.values.data(), d, k);
  if (basis_is_orthonormal) {
    for (Eigen::Index j = 0; j < k; ++j) c.col(j) *= static_cast<float>(std::sqrt(static_cast<double>(g.variance.values[j])));
  }
  lm.sigma2 = g.noise_variance;
  if (k == 0) {
    lm.basis.resize(d, 0);
    return lm;
  }
  const MatrixXd gram = (c.transpose() * c).cast<double>();
  Eigen::SelfAdjointEigenSolver<MatrixXd> eig(gram);
  // Eigen sorts ascending; rmorph's columns descend.
  const MatrixXd v = eig.eigenvectors().rowwise().reverse();
  const VectorXd lambda = eig.eigenvalues().reverse().cwiseMax(0.0);
  lm.basis = c * v.cast<float>();
  lm.w = lambda.cwiseSqrt();
  return lm;
}

/// "name x y z" or "name visible x y z" per line (blank lines skipped).
Status parse_landmarks_text(const std::string& text, std::vector<model::Landmark>* out) {
  std::istringstream lines(text);
  std::string line;
  int number = 0;
  while (std::getline(lines, line)) {
    ++number;
    std::istringstream in(line);
    std::string name;
    if (!(in >> name)) continue;
    std::vector<double> v;
    std::string token;
    while (in >> token) {
      char* end = nullptr;
      const double x = std::strtod(token.c_str(), &end);
      if (end == token.c_str() || *end != '\0' || !std::isfinite(x)) {
        return invalid_data("metadata/landmarks/text line " + std::to_string(number) + ": \"" + token +
                            "\" is not a finite number");
      }
      v.push_back(x);
    }
    if (v.size() != 3 && v.size() != 4) {
      return invalid_data("metadata/landmarks/text line " + std::to_string(number) +
                          ": expected \"name [visible] x y z\"");
    }
    const std::size_t o = v.size() - 3;
    out->push_back({name, Vector3d(v[o], v[o + 1], v[o + 2])});
  }
  return ok_status();
}

Status parse_landmarks_json(const std::string& text, std::vector<model::Landmark>* out) {
  const json doc = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded() || !doc.is_array()) return invalid_data("metadata/landmarks/json is not a JSON array");
  for (std::size_t i = 0; i < doc.size(); ++i) {
    const std::string at = "metadata/landmarks/json[" + std::to_string(i) + "]";
    const json& e = doc[i];
    if (!e.is_object() || !e.contains("id") || !e["id"].is_string() || e["id"].get<std::string>().empty()) {
      return invalid_data(at + " has no \"id\" string");
    }
    const json* c = e.contains("coordinates") ? &e["coordinates"] : nullptr;
    if (c == nullptr || !c->is_array() || c->size() != 3) return invalid_data(at + ".coordinates must be 3 numbers");
    Vector3d p;
    for (std::size_t j = 0; j < 3; ++j) {
      if (!(*c)[j].is_number() || !std::isfinite((*c)[j].get<double>())) {
        return invalid_data(at + ".coordinates[" + std::to_string(j) + "] is not a finite number");
      }
      p[static_cast<Eigen::Index>(j)] = (*c)[j].get<double>();
    }
    out->push_back({e["id"].get<std::string>(), p});
  }
  return ok_status();
}

}  // namespace

StatusOr<model::MorphableModel> model_from_statismo(const StatismoContent& content, const StatismoOptions& options) {
  const std::string unit = !options.unit.empty() ? options.unit : !content.unit.empty() ? content.unit : "mm";
  if (meters_per_unit(unit) == 0.0) {
    return !options.unit.empty()
        ? invalid_argument("unit \"" + unit + "\" is not one of \"m\", \"cm\", \"mm\"")
        : invalid_data("metadata/rmorph/unit is \"" + unit + "\", not one of \"m\", \"cm\", \"mm\"");
  }
  if (!content.shape) return invalid_data("no shape/model group: not a statismo shape model");
  // The version: the file's, else the shape group's. 0.9 and later store U with λ apart, 0.8 U·√λ.
  int major = content.major_version, minor = content.minor_version;
  if (major < 0) major = content.shape->major_version, minor = content.shape->minor_version;
  if (major < 0 || minor < 0) return invalid_data("no version/majorVersion and minorVersion: not a statismo file");
  if (major > 0 && major != 1) {
    return unsupported("statismo version " + std::to_string(major) + "." + std::to_string(minor) +
                       " is not one rmorph reads (0.8, 0.9, 1.x)");
  }
  const bool orthonormal = major >= 1 || minor >= 9;

  RMORPH_ASSIGN_OR_RETURN(const GroupSize ss, check_group(*content.shape, "shape"));
  const std::uint64_t n = ss.d / 3;
  const StatismoGroup& sg = *content.shape;
  if (!sg.points.dims.empty() && (sg.points.dims.size() != 2 || sg.points.dims[0] != 3 || sg.points.dims[1] != n)) {
    return invalid_data("shape/representer/points is " + dims_text(sg.points.dims) + ", expected 3 × " +
                        std::to_string(n) + " (the mean's vertices)");
  }
  if (sg.cell_dims.size() != 2 || sg.cell_dims[0] != 3 || sg.cell_dims[1] == 0 || sg.cells.size() != 3 * sg.cell_dims[1]) {
    return invalid_data("shape/representer/cells is " + dims_text(sg.cell_dims) + ", expected 3 × t triangles");
  }
  const std::uint64_t t = sg.cell_dims[1];
  if (t > static_cast<std::uint64_t>(std::numeric_limits<int>::max())) return invalid_data("shape/representer/cells: too many triangles");

  model::MorphableModel m;
  m.unit = unit;
  m.generator = "statismo " + std::to_string(major) + "." + std::to_string(minor) + " file (rmorph import)";
  m.triangles.resize(3, static_cast<Eigen::Index>(t));
  for (std::uint64_t r = 0; r < 3; ++r) {
    for (std::uint64_t j = 0; j < t; ++j) {
      const std::int64_t v = sg.cells[r * t + j];
      if (v < 0 || static_cast<std::uint64_t>(v) >= n) {
        return invalid_data("shape/representer/cells[" + std::to_string(r) + "][" + std::to_string(j) +
                            "] refers to vertex " + std::to_string(v) + " of " + std::to_string(n));
      }
      m.triangles(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(j)) = static_cast<std::int32_t>(v);
    }
  }
  m.shape = to_linear_model(sg, ss, orthonormal);

  const auto other = [&](const std::optional<StatismoGroup>& g, const char* name,
                         model::LinearModel* out) -> Status {
    if (!g) return ok_status();
    RMORPH_ASSIGN_OR_RETURN(const GroupSize gs, check_group(*g, name));
    if (gs.d != ss.d) {
      return invalid_data(std::string(name) + "/model/mean has " + std::to_string(gs.d / 3) + " vertices, shape " +
                          std::to_string(n));
    }
    *out = to_linear_model(*g, gs, orthonormal);
    return ok_status();
  };
  RMORPH_RETURN_IF_ERROR(other(content.color, "color", &m.texture));
  RMORPH_RETURN_IF_ERROR(other(content.expression, "expression", &m.expression));
  if (m.has_expression()) m.shape.mean += m.expression.mean;  // the mean face: s̄ + ē

  if (!content.landmarks_json.empty()) {
    RMORPH_RETURN_IF_ERROR(parse_landmarks_json(content.landmarks_json, &m.landmarks));
  } else if (!content.landmarks_text.empty()) {
    RMORPH_RETURN_IF_ERROR(parse_landmarks_text(content.landmarks_text, &m.landmarks));
  }
  const Status valid = m.check();
  if (!valid.ok()) return invalid_data(valid.message());
  return m;
}

}  // namespace rmorph::io
