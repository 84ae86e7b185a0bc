// Shared test data for core/fit: a procedural face class, a model learnt from some of its faces, and
// scans of other faces (unseen by the model) with known truth.
#pragma once

#include <cmath>
#include <vector>

#include "rmorph/model/morphable_model.hpp"
#include "rmorph/model/linear_model.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "rmorph/synth/simple_face.hpp"

namespace rmorph::test {

/// The procedural class on a 64×64 grid (4096 vertices, 12 true shape modes, 6 colour modes).
inline const synth::FaceClass& fit_class() {
  static const synth::FaceClass fc = [] {
    synth::ProceduralClassOptions o;
    o.columns = 64;
    o.rows = 64;
    return *synth::procedural_face_class(o);
  }();
  return fc;
}

/// A model learnt from `examples` random faces of the class, each with isotropic Gaussian noise of
/// `noise_m` metres per coordinate (registration noise of real training data: the components beyond the
/// class's 12 true modes then model noise, as a real model's trailing components do), σ² by eq. 9 on 6
/// more noisy faces. `bumps` smooth random bumps per face (Gaussian, 15 mm radius, amplitude
/// N(0, bump_m²), along the normal) stand for correspondence errors, which are smooth and local in real
/// training data: they give the model localised trailing components, the ones a partial observation
/// cannot pin down without regularization.
inline model::MorphableModel fit_model(int examples, double noise_m = 0.0, int bumps = 0, double bump_m = 0.0) {
  const synth::FaceClass& fc = fit_class();
  std::vector<mesh::Mesh> faces;
  synth::Rng rng(77);
  const auto draw = [&] {
    VectorXd a(fc.shape_components()), b(fc.color_components());
    for (auto& x : a) x = rng.gaussian();
    for (auto& x : b) x = rng.gaussian();
    mesh::Mesh f = fc.instance(a, b);
    const Matrix3Xf normals = mesh::vertex_normals(f);
    for (int k = 0; k < bumps; ++k) {
      const Eigen::Index c = static_cast<Eigen::Index>(rng.uniform() * static_cast<double>(f.num_vertices()));
      const Eigen::Vector3f centre = f.positions.col(c);
      const double amp = bump_m * rng.gaussian();
      for (Eigen::Index i = 0; i < f.num_vertices(); ++i) {
        const double d2 = (f.positions.col(i) - centre).squaredNorm();
        f.positions.col(i) += static_cast<float>(amp * std::exp(-d2 / (2 * 0.015 * 0.015))) * normals.col(i);
      }
    }
    for (Eigen::Index i = 0; i < f.positions.size(); ++i) f.positions.data()[i] += static_cast<float>(noise_m * rng.gaussian());
    return f;
  };
  for (int i = 0; i < examples; ++i) faces.push_back(draw());
  model::MorphableModel m = *model::build_model(faces);
  MatrixXf test(m.shape.dim(), 6);
  for (int i = 0; i < 6; ++i) test.col(i) = model::flatten(draw().positions);
  m.shape.sigma2 = *model::estimate_sigma2_heldout(m.shape, test);
  m.texture.sigma2 = 1e-4;
  return m;
}

inline synth::ScanOptions fit_scan_options(double missing, double rotate_deg, double unit_factor) {
  synth::ScanOptions o;
  o.min_vertices = 5000;
  o.max_vertices = 7000;
  o.missing = missing;
  o.rotate_deg = rotate_deg;
  o.unit_factor = unit_factor;
  return o;
}

}  // namespace rmorph::test
