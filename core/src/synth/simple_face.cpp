// A procedural face on the cylindrical grid of the paper's sec. 2.1 (φ, h, r), which the procedural
// face class (face_class.cpp) linearises and the tests use directly.
// Random numbers: splitmix64 (Steele, Lea & Flood, "Fast splittable pseudorandom number generators",
// OOPSLA 2014) and the Box–Muller transform.
#include "rmorph/synth/simple_face.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

namespace rmorph::synth {

std::uint64_t Rng::next_u64() {
  std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

double Rng::uniform() { return static_cast<double>(next_u64() >> 11) * 0x1.0p-53; }

double Rng::gaussian() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  double u = uniform();
  while (u <= 0.0) u = uniform();
  const double v = uniform();
  const double radius = std::sqrt(-2.0 * std::log(u));
  spare_ = radius * std::sin(2.0 * std::numbers::pi * v);
  has_spare_ = true;
  return radius * std::cos(2.0 * std::numbers::pi * v);
}

namespace {

constexpr double kPhiMax = 0.55 * std::numbers::pi;  // ±99°: face, cheeks and the sides of the head
constexpr double kHalfHeight = 0.115;                 // metres: from under the chin to the upper forehead

double bump(double u, double v, double u0, double v0, double su, double sv) {
  const double a = (u - u0) / su;
  const double b = (v - v0) / sv;
  return std::exp(-0.5 * (a * a + b * b));
}

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

double coeff(const VectorXd& c, int i) { return i < c.size() ? c[i] : 0.0; }

/// The face's features as a radial offset (metres) at arc position u = φ·0.09 m and height v (metres).
double features(double u, double v, const VectorXd& s) {
  const double nose_len = 0.055 * (1.0 + 0.10 * coeff(s, 2));
  const double nose_out = 0.022 * (1.0 + 0.15 * coeff(s, 3));
  const double nose_wide = 0.010 * (1.0 + 0.12 * coeff(s, 4));
  const double eye_sep = 0.032 * (1.0 + 0.06 * coeff(s, 5));
  const double brow_h = 0.036 * (1.0 + 0.08 * coeff(s, 6));
  const double lips = 0.0055 * (1.0 + 0.25 * coeff(s, 7));
  const double chin = 0.007 * (1.0 + 0.30 * coeff(s, 8));
  const double cheek = 0.006 * (1.0 + 0.30 * coeff(s, 9));
  const double nose_top = 0.030;
  const double tip = nose_top - nose_len;

  double r = 0.0;
  // Nose: a ridge rising from the bridge to the tip, wider towards the tip, with alae and a nostril crease.
  const double t = std::clamp((nose_top - v) / nose_len, 0.0, 1.0);
  const double ridge_w = nose_wide * (0.55 + 0.6 * t);
  const double along = smoothstep(nose_top + 0.012, nose_top - 0.004, v) * smoothstep(tip - 0.012, tip + 0.002, v);
  r += nose_out * (0.25 + 0.75 * t * t) * along * std::exp(-0.5 * (u / ridge_w) * (u / ridge_w));
  r += 0.45 * nose_out * bump(u, v, 0.0, tip + 0.004, nose_wide * 0.9, 0.007);
  for (double side : {-1.0, 1.0}) {
    r += 0.30 * nose_out * bump(u, v, side * nose_wide * 1.45, tip + 0.006, 0.0065, 0.006);
    // Eye sockets and the eyeball inside them.
    r -= 0.014 * bump(u, v, side * eye_sep, 0.019, 0.015, 0.011);
    r += 0.005 * bump(u, v, side * eye_sep, 0.017, 0.008, 0.005);
    // Brow ridge, cheekbones, the hollow of the temple.
    r += 0.007 * bump(u, v, side * eye_sep, brow_h, 0.021, 0.007);
    r -= 0.006 * bump(u, v, side * 0.075, 0.030, 0.012, 0.025);
    r += cheek * bump(u, v, side * 0.047, -0.008, 0.016, 0.018);
  }
  // Lips with a mouth line, philtrum, chin and the hollow below the lower lip.
  const double mouth = tip - 0.022;
  r += lips * bump(u, v, 0.0, mouth + 0.006, 0.020, 0.005);
  r += lips * 1.05 * bump(u, v, 0.0, mouth - 0.007, 0.019, 0.005);
  r -= 0.0025 * bump(u, v, 0.0, mouth, 0.022, 0.0015);
  r -= 0.003 * bump(u, v, 0.0, mouth - 0.019, 0.018, 0.005);
  r += chin * bump(u, v, 0.0, mouth - 0.034, 0.018, 0.012);
  return r;
}

Vector3d skin_color(double u, double v, const VectorXd& c, const VectorXd& s) {
  const double tone = std::exp(0.25 * coeff(c, 0));  // lighter / darker skin
  const double red = 0.05 * coeff(c, 1);
  Vector3d rgb = Vector3d(0.62 + red, 0.40, 0.30) * tone;
  const double nose_len = 0.055 * (1.0 + 0.10 * coeff(s, 2));
  const double mouth = 0.030 - nose_len - 0.022;
  const double eye_sep = 0.032 * (1.0 + 0.06 * coeff(s, 5));
  const double brow_h = 0.036 * (1.0 + 0.08 * coeff(s, 6));
  const Vector3d lip(0.50 + 0.06 * coeff(c, 2), 0.16, 0.14);
  const double lip_w = std::max(bump(u, v, 0.0, mouth + 0.005, 0.017, 0.004), bump(u, v, 0.0, mouth - 0.006, 0.016, 0.0045));
  rgb = (1.0 - lip_w) * rgb + lip_w * lip * tone;
  const Vector3d brow = Vector3d(0.08, 0.05, 0.03) * std::exp(0.3 * coeff(c, 3));
  const Vector3d iris = Vector3d(0.10, 0.07, 0.05) * std::exp(0.4 * coeff(c, 4));
  for (double side : {-1.0, 1.0}) {
    const double b = 0.85 * bump(u, v, side * eye_sep, brow_h + 0.003, 0.017, 0.003);
    rgb = (1.0 - b) * rgb + b * brow;
    const double white = bump(u, v, side * eye_sep, 0.017, 0.009, 0.0035);
    rgb = (1.0 - white) * rgb + white * Vector3d(0.80, 0.78, 0.75);
    const double pupil = bump(u, v, side * eye_sep, 0.017, 0.0035, 0.0030);
    rgb = (1.0 - pupil) * rgb + pupil * iris;
    rgb += Vector3d(0.08, -0.01, -0.01) * (1.0 + 0.5 * coeff(c, 5)) * bump(u, v, side * 0.045, -0.012, 0.014, 0.012);
  }
  return rgb.cwiseMax(0.0).cwiseMin(1.0);
}

}  // namespace

Vector3d simple_face_color(double u, double v, const VectorXd& color, const VectorXd& shape) {
  return skin_color(u, v, color, shape);
}

mesh::Mesh simple_face(const VectorXd& shape, const VectorXd& color, const SimpleFaceOptions& options, Rng* rng) {
  const int nc = std::max(options.columns, 8);
  const int nr = std::max(options.rows, 8);
  mesh::Mesh face;
  face.positions.resize(3, static_cast<Eigen::Index>(nc) * nr);
  face.colors.resize(3, face.positions.cols());
  const double half_width = 0.075 * (1.0 + 0.05 * coeff(shape, 0));  // x semi-axis of the head section
  const double half_depth = 0.098 * (1.0 + 0.04 * coeff(shape, 1));  // z semi-axis
  const double jaw = 0.30 * (1.0 + 0.35 * coeff(shape, 10));         // how much the jaw narrows
  const double forehead = 1.0 + 0.5 * coeff(shape, 11);              // how far the forehead slopes back
  for (int j = 0; j < nr; ++j) {
    const double v = -kHalfHeight + 2.0 * kHalfHeight * j / (nr - 1);
    for (int i = 0; i < nc; ++i) {
      const double phi = -kPhiMax + 2.0 * kPhiMax * i / (nc - 1);
      const double u = phi * 0.09;
      // Head section: an ellipse, narrowing towards the jaw and chin, receding under the chin and above
      // the brows.
      const double narrow = 1.0 - jaw * smoothstep(-0.02, -0.10, v);
      const double a = half_width * narrow;
      const double b = half_depth * (1.0 - 0.18 * smoothstep(-0.075, -0.115, v) -
                                     0.06 * forehead * smoothstep(0.05, 0.115, v) * std::cos(phi));
      // The skull rounds off above the forehead.
      const double dome = 1.0 - 0.22 * std::pow(smoothstep(0.04, 0.115, v), 2.0);
      const double sp = std::sin(phi), cp = std::cos(phi);
      double r = dome / std::sqrt((sp / a) * (sp / a) + (cp / b) * (cp / b));
      r += features(u, v, shape) * smoothstep(0.0, 0.6, cp);
      if (rng != nullptr && options.noise_m > 0.0) r += options.noise_m * rng->gaussian();
      const Eigen::Index idx = static_cast<Eigen::Index>(j) * nc + i;
      face.positions.col(idx) = Vector3f(static_cast<float>(r * sp), static_cast<float>(v), static_cast<float>(r * cp));
      Vector3d rgb = skin_color(u, v, color, shape);
      if (rng != nullptr && options.color_noise > 0.0) {
        for (int c = 0; c < 3; ++c) rgb[c] += options.color_noise * rng->gaussian();
      }
      face.colors.col(idx) = rgb.cwiseMax(0.0).cwiseMin(1.0).cast<float>();
    }
  }
  // Quads (i, j)–(i+1, j+1) split in two; (∂p/∂φ × ∂p/∂h) points outwards, so (a, b, c) below is CCW
  // seen from outside.
  face.triangles.resize(3, 2 * static_cast<Eigen::Index>(nc - 1) * (nr - 1));
  Eigen::Index t = 0;
  for (int j = 0; j + 1 < nr; ++j) {
    for (int i = 0; i + 1 < nc; ++i) {
      const std::int32_t a = j * nc + i, b = a + 1, c = a + nc, d = c + 1;
      face.triangles.col(t++) = Eigen::Vector3i(a, b, c).cast<std::int32_t>();
      face.triangles.col(t++) = Eigen::Vector3i(b, d, c).cast<std::int32_t>();
    }
  }
  return face;
}

mesh::Mesh random_simple_face(std::uint64_t seed, const SimpleFaceOptions& options) {
  Rng rng(seed);
  VectorXd shape(kShapeModes), color(kColorModes);
  for (int i = 0; i < kShapeModes; ++i) shape[i] = rng.gaussian();
  for (int i = 0; i < kColorModes; ++i) color[i] = rng.gaussian();
  return simple_face(shape, color, options, &rng);
}

MaskX demo_hole_mask(const mesh::Mesh& face) {
  MaskX valid = MaskX::Ones(face.num_vertices());
  for (Eigen::Index i = 0; i < face.num_vertices(); ++i) {
    const Vector3f p = face.positions.col(i);
    const double phi = std::atan2(p.x(), p.z());
    const double u = phi * 0.09, v = p.y();
    const bool eye_cheek = std::hypot((u - 0.035) / 0.030, (v - 0.005) / 0.030) < 1.0;
    const bool forehead = v > 0.07;
    if (eye_cheek || forehead) valid[i] = 0;
  }
  return valid;
}

StatusOr<model::MorphableModel> make_simple_face_model(const SimpleFaceModelOptions& options,
                                                       ProgressSink* progress, const CancelToken* cancel) {
  if (options.examples < 2) return invalid_argument("a simple-face model needs at least 2 examples");
  if (options.heldout < 0) return invalid_argument("the number of held-out faces must be >= 0");
  const double total = options.examples + options.heldout + 1.0;
  std::vector<mesh::Mesh> faces;
  faces.reserve(static_cast<std::size_t>(options.examples));
  for (int i = 0; i < options.examples; ++i) {
    if (is_cancelled(cancel)) return cancelled();
    report_progress(progress, "simple-face-model", i / total, "generating faces");
    faces.push_back(random_simple_face(options.seed + i, options.face));
  }
  report_progress(progress, "simple-face-model", options.examples / total, "PCA");
  RMORPH_ASSIGN_OR_RETURN(model::MorphableModel model, model::build_model(faces));
  if (options.heldout > 0) {
    const Eigen::Index n = model.num_vertices();
    MatrixXf shapes(3 * n, options.heldout), colors(3 * n, options.heldout);
    for (int i = 0; i < options.heldout; ++i) {
      if (is_cancelled(cancel)) return cancelled();
      report_progress(progress, "simple-face-model", (options.examples + 1 + i) / total, "held-out faces");
      const mesh::Mesh f = random_simple_face(options.seed + options.examples + i, options.face);
      shapes.col(i) = model::flatten(f.positions);
      colors.col(i) = model::flatten(f.colors);
    }
    RMORPH_ASSIGN_OR_RETURN(model.shape.sigma2, model::estimate_sigma2_heldout(model.shape, shapes));
    RMORPH_ASSIGN_OR_RETURN(model.texture.sigma2, model::estimate_sigma2_heldout(model.texture, colors));
  }
  report_progress(progress, "simple-face-model", 1.0, "done");
  model.unit = "m";
  model.generator = "rmorph simple-face model (simple procedural faces, seed " + std::to_string(options.seed) + ")";
  return model;
}

}  // namespace rmorph::synth
