// The face class of the ground-truth generator: a linear identity model with known true modes and
// variances (probabilistic PCA's generative model, Tipping & Bishop 1999, as used in the paper's sec. 3),
// built procedurally by linearising simple_face (central differences) and orthogonalising the Jacobian
// through the eigen-decomposition of JᵀJ, or read from the ICT-FaceKit identity model (Li et al.,
// "Learning Formation of Physically-Based Face Attributes", CVPR 2020), whose modes are already scaled
// principal components.
#include "rmorph/synth/face_class.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <vector>
#include <numbers>

#include "rmorph/synth/simple_face.hpp"

namespace rmorph::synth {

namespace {

constexpr double kArc = 0.09;  // metres per radian of φ in the uv domain (simple_face's u = φ·0.09)

/// Orthogonalises the columns of J (3n × k): J = U S Vᵀ, modes = J V = U S with variances S², descending.
void orthogonalise(const MatrixXd& jac, MatrixXf& modes, VectorXd& variances) {
  const MatrixXd gram = jac.transpose() * jac;
  Eigen::SelfAdjointEigenSolver<MatrixXd> eig(gram);
  const Eigen::Index k = jac.cols();
  MatrixXd v(k, k);
  variances.resize(k);
  for (Eigen::Index i = 0; i < k; ++i) {  // eigenvalues come ascending
    v.col(i) = eig.eigenvectors().col(k - 1 - i);
    variances[i] = std::max(0.0, eig.eigenvalues()[k - 1 - i]);
  }
  modes = (jac * v).cast<float>();
}

VectorXd flat(const Matrix3Xf& m) { return Eigen::Map<const Eigen::VectorXf>(m.data(), m.size()).cast<double>(); }

/// Colour modes by central differences of simple_face_color at the given (u, v) colour-frame points.
void color_model(const Eigen::Matrix2Xd& uvc, Matrix3Xf& mean, MatrixXf& modes, VectorXd& variances) {
  const Eigen::Index n = uvc.cols();
  const VectorXd zero_shape = VectorXd::Zero(kShapeModes);
  mean.resize(3, n);
  MatrixXd jac(3 * n, kColorModes);
  const double h = 0.25;
  for (Eigen::Index i = 0; i < n; ++i) {
    mean.col(i) = simple_face_color(uvc(0, i), uvc(1, i), VectorXd::Zero(kColorModes), zero_shape).cast<float>();
  }
  for (int c = 0; c < kColorModes; ++c) {
    VectorXd plus = VectorXd::Zero(kColorModes), minus = VectorXd::Zero(kColorModes);
    plus[c] = h;
    minus[c] = -h;
    for (Eigen::Index i = 0; i < n; ++i) {
      const Vector3d d = (simple_face_color(uvc(0, i), uvc(1, i), plus, zero_shape) -
                          simple_face_color(uvc(0, i), uvc(1, i), minus, zero_shape)) / (2.0 * h);
      jac.block<3, 1>(3 * i, c) = d;
    }
  }
  orthogonalise(jac, modes, variances);
}

/// Cylindrical uv of DESIGN.md §1 about the vertical axis through (0, ·, axis_z).
Eigen::Matrix2Xf cylinder_uv(const Matrix3Xf& p, double axis_z) {
  Eigen::Matrix2Xf uv(2, p.cols());
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    uv(0, i) = static_cast<float>(kArc * std::atan2(static_cast<double>(p(0, i)), p(2, i) - axis_z));
    uv(1, i) = p(1, i);
  }
  return uv;
}

}  // namespace

mesh::Mesh FaceClass::instance(const VectorXd& alpha, const VectorXd& beta) const {
  mesh::Mesh m = reference;
  Eigen::Map<Eigen::VectorXf> s(m.positions.data(), m.positions.size());
  for (Eigen::Index i = 0; i < std::min<Eigen::Index>(alpha.size(), shape_modes.cols()); ++i) {
    s += static_cast<float>(alpha[i]) * shape_modes.col(i);
  }
  Eigen::Map<Eigen::VectorXf> t(m.colors.data(), m.colors.size());
  for (Eigen::Index j = 0; j < std::min<Eigen::Index>(beta.size(), color_modes.cols()); ++j) {
    t += static_cast<float>(beta[j]) * color_modes.col(j);
  }
  m.colors = m.colors.cwiseMax(0.0f).cwiseMin(1.0f);
  return m;
}

StatusOr<FaceClass> procedural_face_class(const ProceduralClassOptions& options) {
  if (options.columns < 8 || options.rows < 8) {
    return invalid_argument("the procedural face class needs a grid of at least 8 x 8");
  }
  SimpleFaceOptions fo;
  fo.columns = options.columns;
  fo.rows = options.rows;
  FaceClass fc;
  fc.source = "procedural";
  const VectorXd zs = VectorXd::Zero(kShapeModes), zc = VectorXd::Zero(kColorModes);
  fc.reference = simple_face(zs, zc, fo);
  const Eigen::Index n = fc.reference.num_vertices();
  // Shape: J = ∂S/∂s at s = 0 by central differences (step 0.5σ: the features are smooth in s).
  MatrixXd jac(3 * n, kShapeModes);
  const double h = 0.5;
  for (int c = 0; c < kShapeModes; ++c) {
    VectorXd plus = zs, minus = zs;
    plus[c] = h;
    minus[c] = -h;
    jac.col(c) = (flat(simple_face(plus, zc, fo).positions) - flat(simple_face(minus, zc, fo).positions)) / (2.0 * h);
  }
  orthogonalise(jac, fc.shape_modes, fc.shape_variances);
  // simple_face's grid is uniform in (φ, h), so its uv is exact (the axis is the y axis).
  fc.uv.resize(2, n);
  constexpr double kPhiMax = 0.55 * std::numbers::pi, kHalfHeight = 0.115;
  for (int j = 0; j < fo.rows; ++j) {
    for (int i = 0; i < fo.columns; ++i) {
      const Eigen::Index idx = static_cast<Eigen::Index>(j) * fo.columns + i;
      fc.uv(0, idx) = static_cast<float>(kArc * (-kPhiMax + 2.0 * kPhiMax * i / (fo.columns - 1)));
      fc.uv(1, idx) = static_cast<float>(-kHalfHeight + 2.0 * kHalfHeight * j / (fo.rows - 1));
    }
  }
  color_model(fc.uv.cast<double>(), fc.reference.colors, fc.color_modes, fc.color_variances);
  fc.scannable = MaskX::Ones(fc.reference.num_triangles());
  // simple_face's features at zero coefficients (see simple_face.cpp): eyes at (±0.032, 0.017), nose tip
  // at v = 0.030 − 0.055, mouth 0.022 below it, chin 0.034 below the mouth.
  FaceLandmarks& l = fc.landmarks;
  const double tip = 0.030 - 0.055, mouth = tip - 0.022;
  l.eye_left = {-0.032, 0.017};
  l.eye_right = {0.032, 0.017};
  l.nose_tip = {0.0, tip};
  l.nostril_left = {-0.0075, tip - 0.001};
  l.nostril_right = {0.0075, tip - 0.001};
  l.mouth = {0.0, mouth};
  l.chin = {0.0, mouth - 0.034};
  l.eye_radius = 0.014;
  return fc;
}

namespace {

// Multi-PIE 68 landmark vertices of the ICT topology (landmarks.json beside the data): 36/39 and 42/45
// eye corners, 30 nose tip, 31/35 alae, 33 subnasale, 48/54 mouth corners, 8 chin.
constexpr std::uint32_t kIctVertices = 11248, kIctFaceVertices = 9409;
constexpr std::uint32_t kEyeL0 = 1507, kEyeL1 = 1528, kEyeR0 = 3742, kEyeR1 = 3756, kNoseTip = 4857;
constexpr std::uint32_t kAlaL = 1140, kAlaR = 3360, kSubnasale = 1147, kMouthL = 5708, kMouthR = 6213, kChin = 966;

}  // namespace

namespace {

/// The ICT arrays in the file's centimetres: neutral 3×n, triangles 3×t, modes 3n×k.
struct IctArrays {
  Eigen::Matrix3Xf neutral;
  Matrix3Xi triangles;
  MatrixXf modes;
};

template <typename T>
T read_le(const std::uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof v);  // little-endian, as every platform rmorph targets
  return v;
}

/// Both layouts: "ICTFACE1", the full head with float32 indices and modes (../shared/data/ict-face/README.md),
/// and "ICTFACEQ", the packed face part with uint16 indices and int16 modes with a float32 scale each (see
/// pack_ict_face). Counts, then neutral (float32, cm), triangles, modes.
StatusOr<IctArrays> parse_ict(std::span<const std::uint8_t> bytes, bool packed, int modes,
                              const std::function<Status(const std::string&)>& bad) {
  const std::uint64_t nv = read_le<std::uint32_t>(bytes.data() + 8), nt = read_le<std::uint32_t>(bytes.data() + 12),
                      nm = read_le<std::uint32_t>(bytes.data() + 16);
  const std::uint32_t expected = packed ? kIctFaceVertices : kIctVertices;
  if (nv != expected) return bad("expected " + std::to_string(expected) + " vertices, got " + std::to_string(nv));
  if (nt == 0 || nt > 10'000'000 || nm > 10'000) return bad("implausible triangle or mode count");
  const std::uint64_t index_bytes = packed ? 2 : 4, mode_bytes = packed ? 4 + nv * 6 : nv * 12;
  const std::uint64_t need = 20 + nv * 12 + nt * 3 * index_bytes + nm * mode_bytes;
  if (bytes.size() != need) {
    return bad("expected " + std::to_string(need) + " bytes for the counts in its header, got " +
               std::to_string(bytes.size()));
  }
  const int keep = modes <= 0 ? static_cast<int>(nm) : std::min<int>(modes, static_cast<int>(nm));
  IctArrays a;
  const std::uint8_t* p = bytes.data() + 20;
  a.neutral.resize(3, static_cast<Eigen::Index>(nv));
  std::memcpy(a.neutral.data(), p, nv * 12);
  p += nv * 12;
  a.triangles.resize(3, static_cast<Eigen::Index>(nt));
  for (std::uint64_t i = 0; i < nt * 3; ++i) {
    const std::uint32_t v = packed ? read_le<std::uint16_t>(p + 2 * i) : read_le<std::uint32_t>(p + 4 * i);
    if (v >= nv) return bad("triangle " + std::to_string(i / 3) + " refers to vertex " + std::to_string(v));
    a.triangles.data()[i] = static_cast<std::int32_t>(v);
  }
  p += nt * 3 * index_bytes;
  const Eigen::Index d = 3 * static_cast<Eigen::Index>(nv);
  a.modes.resize(d, keep);
  if (!packed) {
    std::memcpy(a.modes.data(), p, static_cast<std::size_t>(keep) * nv * 12);
    return a;
  }
  for (int j = 0; j < keep; ++j) {
    const float scale = read_le<float>(p);
    if (!std::isfinite(scale) || !(scale >= 0.0f)) return bad("mode " + std::to_string(j) + " has a bad scale");
    p += 4;
    for (Eigen::Index r = 0; r < d; ++r) a.modes(r, j) = scale * static_cast<float>(read_le<std::int16_t>(p + 2 * r));
    p += 2 * d;
  }
  return a;
}

}  // namespace

StatusOr<std::vector<std::uint8_t>> pack_ict_face(std::span<const std::uint8_t> bytes, const std::string& name,
                                                  int modes) {
  auto bad = [&](const std::string& what) { return invalid_data(name + ": " + what); };
  if (bytes.size() < 20 || std::memcmp(bytes.data(), "ICTFACE1", 8) != 0) return bad("not an ICTFACE1 file");
  RMORPH_ASSIGN_OR_RETURN(IctArrays a, parse_ict(bytes, false, modes, bad));
  if (!a.neutral.allFinite() || !a.modes.allFinite()) return bad("non-finite coordinates");
  const auto nv = static_cast<std::uint32_t>(kIctFaceVertices);
  std::vector<std::uint16_t> tri;
  for (Eigen::Index t = 0; t < a.triangles.cols(); ++t) {
    if (a.triangles.col(t).maxCoeff() >= static_cast<std::int32_t>(nv)) continue;
    for (int k = 0; k < 3; ++k) tri.push_back(static_cast<std::uint16_t>(a.triangles(k, t)));
  }
  std::vector<std::uint8_t> out;
  auto put = [&](const void* p, std::size_t size) {
    const auto* b = static_cast<const std::uint8_t*>(p);
    out.insert(out.end(), b, b + size);
  };
  const std::uint32_t header[3] = {nv, static_cast<std::uint32_t>(tri.size() / 3), static_cast<std::uint32_t>(a.modes.cols())};
  put("ICTFACEQ", 8);
  put(header, sizeof header);
  put(a.neutral.data(), static_cast<std::size_t>(nv) * 12);
  put(tri.data(), tri.size() * 2);
  const Eigen::Index d = 3 * static_cast<Eigen::Index>(nv);
  std::vector<std::int16_t> q(static_cast<std::size_t>(d));
  for (Eigen::Index j = 0; j < a.modes.cols(); ++j) {
    const float peak = a.modes.col(j).head(d).cwiseAbs().maxCoeff();
    const float scale = peak / 32767.0f;
    put(&scale, 4);
    for (Eigen::Index r = 0; r < d; ++r) {
      q[static_cast<std::size_t>(r)] =
          scale > 0.0f ? static_cast<std::int16_t>(std::lround(a.modes(r, j) / scale)) : std::int16_t{0};
    }
    put(q.data(), q.size() * 2);
  }
  return out;
}

StatusOr<FaceClass> ict_face_class(std::span<const std::uint8_t> bytes, const std::string& name,
                                   const IctClassOptions& options) {
  auto bad = [&](const std::string& what) { return invalid_data(name + ": " + what); };
  const bool full = bytes.size() >= 20 && std::memcmp(bytes.data(), "ICTFACE1", 8) == 0;
  const bool packed = bytes.size() >= 20 && std::memcmp(bytes.data(), "ICTFACEQ", 8) == 0;
  if (!full && !packed) return bad("not an ICTFACE1 or ICTFACEQ file");
  RMORPH_ASSIGN_OR_RETURN(IctArrays a, parse_ict(bytes, packed, options.modes, bad));
  FaceClass fc;
  fc.source = "ict";
  const Eigen::Matrix3Xf& neutral = a.neutral;
  const auto nv = static_cast<std::uint64_t>(neutral.cols());
  const auto nt = static_cast<std::uint64_t>(a.triangles.cols());
  fc.reference.triangles = std::move(a.triangles);
  fc.shape_modes = std::move(a.modes);
  if (!neutral.allFinite() || !fc.shape_modes.allFinite()) return bad("non-finite coordinates");
  fc.reference.positions = neutral * 0.01f;  // cm → m
  fc.shape_modes *= 0.01f;
  if (packed && fc.shape_modes.cols() > 0) {
    // ICT's modes are orthogonal over the whole head, not over its face part (cosines up to 0.4 between
    // the first ten): rotate them to the principal axes of the face part's own distribution, C ← C V with
    // CᵀC = V Λ Vᵀ (descending). The faces drawn are the same in distribution (α' = Vᵀα is N(0, I) too),
    // and the modes are orthogonal with ‖Cᵢ‖² = λᵢ, the face part's true variances.
    const MatrixXd c = fc.shape_modes.cast<double>();
    const Eigen::SelfAdjointEigenSolver<MatrixXd> eig(c.transpose() * c);
    if (eig.info() != Eigen::Success) return bad("the modes' eigen-decomposition failed");
    fc.shape_modes = (c * eig.eigenvectors().rowwise().reverse()).cast<float>();
  }
  fc.shape_variances = fc.shape_modes.cast<double>().colwise().squaredNorm().transpose();
  // The cylinder axis behind the nose tip by a head's half depth, as simple_face's.
  const double axis_z = fc.reference.positions(2, kNoseTip) - 0.115;
  fc.uv = cylinder_uv(fc.reference.positions, axis_z);
  fc.axis_z = axis_z;
  auto at = [&](std::uint32_t i) { return Eigen::Vector2d(fc.uv(0, i), fc.uv(1, i)); };
  FaceLandmarks& l = fc.landmarks;
  l.eye_left = 0.5 * (at(kEyeL0) + at(kEyeL1));
  l.eye_right = 0.5 * (at(kEyeR0) + at(kEyeR1));
  if (l.eye_left.x() > l.eye_right.x()) std::swap(l.eye_left, l.eye_right);
  l.nose_tip = at(kNoseTip);
  l.nostril_left = 0.5 * (at(kAlaL) + at(kSubnasale));
  l.nostril_right = 0.5 * (at(kAlaR) + at(kSubnasale));
  l.mouth = 0.5 * (at(kMouthL) + at(kMouthR));
  l.chin = at(kChin);
  // Colour: simple_face's colour after mapping the ICT eyes to (±0.032, 0.017) and the mouth to its mouth.
  const double half_sep = 0.5 * std::abs(l.eye_right.x() - l.eye_left.x());
  const double eye_v = 0.5 * (l.eye_left.y() + l.eye_right.y());
  const double su = 0.032 / std::max(half_sep, 1e-6);
  l.eye_radius = 0.44 * half_sep;  // simple_face's 0.014 m for a 0.032 m half separation
  const double sv = (0.017 - (0.030 - 0.055 - 0.022)) / std::max(eye_v - l.mouth.y(), 1e-6);
  const double cu = 0.5 * (l.eye_left.x() + l.eye_right.x());
  Eigen::Matrix2Xd uvc(2, static_cast<Eigen::Index>(nv));
  for (Eigen::Index i = 0; i < uvc.cols(); ++i) {
    uvc(0, i) = (fc.uv(0, i) - cu) * su;
    uvc(1, i) = 0.017 + (fc.uv(1, i) - eye_v) * sv;
  }
  color_model(uvc, fc.reference.colors, fc.color_modes, fc.color_variances);
  fc.scannable = MaskX::Zero(static_cast<Eigen::Index>(nt));
  for (Eigen::Index t = 0; t < fc.reference.num_triangles(); ++t) {
    const auto c = fc.reference.triangles.col(t);
    const bool face = c.maxCoeff() < static_cast<std::int32_t>(kIctFaceVertices);
    const bool front = std::abs(fc.uv(0, c[0])) < kArc * 0.6 * std::numbers::pi;
    fc.scannable[t] = (face && front) ? 1 : 0;
  }
  return fc;
}

}  // namespace rmorph::synth
