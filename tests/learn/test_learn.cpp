// The learning loop (core/learn, issue 7): the paper's sec. 4 on small synth data sets with ground truth.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "rmorph/eval/correspondence.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/learn/checkpoint.hpp"
#include "rmorph/learn/learn.hpp"
#include "rmorph/learn/selection.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "test_util.hpp"

using namespace rmorph;

namespace {

const synth::FaceClass& learn_class() {
  static const synth::FaceClass fc = [] {
    synth::ProceduralClassOptions o;
    o.columns = 40;
    o.rows = 40;
    return *synth::procedural_face_class(o);
  }();
  return fc;
}

/// Scans of [lo, hi] vertices with `missing` of the face gone, ±10°, in millimetres.
synth::ScanOptions scan_options(int lo, int hi, double missing) {
  synth::ScanOptions o;
  o.min_vertices = lo;
  o.max_vertices = hi;
  o.missing = missing;
  o.rotate_deg = 10;
  o.unit_factor = 1000;
  return o;
}

constexpr int kScans = 10;

/// 10 scans, 1500–2200 vertices, 20–35 % missing, ±10°, millimetres; scan 0 the most complete.
const std::vector<synth::Scan>& learn_scans() {
  static const std::vector<synth::Scan> scans = [] {
    std::vector<synth::Scan> out;
    for (int i = 0; i < kScans; ++i) {
      const auto o = scan_options(i == 0 ? 2200 : 1500, 2200, i == 0 ? 0.1 : 0.2 + 0.15 * (i % 2));
      out.push_back(*synth::make_scan(learn_class(), o, 500 + static_cast<std::uint64_t>(i)));
    }
    return out;
  }();
  return scans;
}

std::vector<mesh::Mesh> meshes(const std::vector<synth::Scan>& scans) {
  std::vector<mesh::Mesh> out;
  for (const auto& s : scans) out.push_back(s.mesh);
  return out;
}

learn::LearnOptions small_options() {
  learn::LearnOptions o;
  o.iterations = 2;
  o.reference = 0;
  o.correspond.frame.width = 128;
  o.correspond.frame.height = 128;
  o.correspond.fit.samples_last = 2000;
  o.cv_folds = 5;
#if defined(__SANITIZE_ADDRESS__)
  o.correspond.fit.iterations = 8;
#endif
  return o;
}

/// Correspondence error (mm) of example j's warp in its scan's frame against the truth: reference vertex
/// i truly is the point of face j at the class-reference point the reference scan's vertex i samples.
double mean_error(const learn::ExampleState& e, const synth::Scan& scan, const synth::Scan& reference) {
  const Matrix3Xf face_pts = synth::truth_points(scan.face, reference.ref_triangle, reference.barycentric);
  const Eigen::Matrix4d t = scan.transform();
  const Matrix3Xf truth =
      ((t.topLeftCorner<3, 3>() * face_pts.cast<double>()).colwise() + t.topRightCorner<3, 1>()).cast<float>();
  const mesh::Mesh in_scan = e.pose.apply(e.warped);
  const auto err = eval::correspondence_error(in_scan, truth);
  REQUIRE(err.ok());
  return err->mean * 1000.0 / scan.unit_factor;  // scan units → mm
}

}  // namespace

TEST_CASE("selection: smooth caricatures pass, folds and spikes are flagged with a reason", "[learn]") {
  // A flat 20×20 grid of 1 mm spacing as the mean.
  mesh::Mesh mean;
  const int g = 20;
  mean.positions.resize(3, g * g);
  for (int y = 0; y < g; ++y)
    for (int x = 0; x < g; ++x) mean.positions.col(y * g + x) = Eigen::Vector3f(x, y, 0);
  std::vector<Eigen::Vector3i> tris;
  for (int y = 0; y + 1 < g; ++y)
    for (int x = 0; x + 1 < g; ++x) {
      const int a = y * g + x;
      tris.emplace_back(a, a + 1, a + g + 1);
      tris.emplace_back(a, a + g + 1, a + g);
    }
  mean.triangles.resize(3, static_cast<Eigen::Index>(tris.size()));
  for (std::size_t t = 0; t < tris.size(); ++t) mean.triangles.col(static_cast<Eigen::Index>(t)) = tris[t];

  // A smooth bump along z: no flips, edge ratios near 1, roughness small.
  mesh::Mesh smooth = mean;
  for (Eigen::Index v = 0; v < smooth.num_vertices(); ++v) {
    const double dx = smooth.positions(0, v) - 10, dy = smooth.positions(1, v) - 10;
    smooth.positions(2, v) = static_cast<float>(2.0 * std::exp(-(dx * dx + dy * dy) / 50.0));
  }
  learn::SelectionOptions raw;  // no smoothing: the measures of the vertices as they are
  raw.smooth_mm = 0.0;
  const auto s = learn::score_example(smooth, mean, raw);
  REQUIRE(s.ok());
  CHECK(s->caricature.flipped == 0.0);
  CHECK(s->antiface.flipped == 0.0);
  CHECK(s->acceptable(learn::SelectionOptions{}));
  CHECK(s->reasons.empty());

  // Identical to the mean: every measure exactly 0.
  const auto same = learn::measure_caricature(mean, mean, 2.0);
  REQUIRE(same.ok());
  CHECK(same->flipped == 0.0);
  CHECK(same->edge_rms == Approx(0.0).margin(1e-12));
  CHECK(same->rough_rms == 0.0);

  // A fold: three interior vertices of a column moved 1.5 mm in x, past their neighbours in the
  // caricature (3 mm): some of the triangles of their fans turn over, of 722.
  mesh::Mesh folded = mean;
  for (int y = 9; y <= 11; ++y) folded.positions(0, y * g + 10) += 1.5f;
  const auto f = learn::score_example(folded, mean, raw);
  REQUIRE(f.ok());
  CHECK(f->caricature.flipped > 0.0);
  CHECK(f->caricature.flipped < 0.05);
  CHECK_FALSE(f->acceptable(learn::SelectionOptions{}));
  CHECK(f->reasons.find("flipped") != std::string::npos);

  // Spikes: 2 % of the vertices moved 3 mm along z (3 edge lengths): Laplacian above 1 edge length.
  mesh::Mesh spiky = mean;
  for (Eigen::Index v = 21; v < spiky.num_vertices(); v += 50) spiky.positions(2, v) += 3.0f;
  const auto k = learn::score_example(spiky, mean, raw);
  REQUIRE(k.ok());
  CHECK(k->caricature.spikes > 0.005);
  CHECK(k->reasons.find("spikes") != std::string::npos);

  // Scanner noise: every vertex jittered in the plane by up to ±0.4 mm. The raw caricature folds; low-passed
  // at 2 mm (3 umbrella steps: the mean edge, diagonals included, is (2 + √2)/3 mm) it is acceptable. A
  // fold 8 mm wide survives the smoothing.
  CHECK(learn::smoothing_iterations(mean, 2.0, 1.0) == 3);
  CHECK(learn::smoothing_iterations(mean, 2.0, 0.001) == 0);  // a metre-unit mesh of 1 m edges
  mesh::Mesh noisy = mean;
  std::uint64_t state = 12345;
  const auto uniform = [&state] {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<double>(state >> 11) / 9007199254740992.0 * 2.0 - 1.0;
  };
  for (Eigen::Index v = 0; v < noisy.num_vertices(); ++v) {
    noisy.positions(0, v) += static_cast<float>(0.4 * uniform());
    noisy.positions(1, v) += static_cast<float>(0.4 * uniform());
  }
  const auto nr = learn::score_example(noisy, mean, raw);
  const auto ns = learn::score_example(noisy, mean);
  REQUIRE(nr.ok());
  REQUIRE(ns.ok());
  CHECK_FALSE(nr->acceptable(raw));
  CHECK(ns->acceptable(learn::SelectionOptions{}));
  CHECK(ns->caricature.flipped < nr->caricature.flipped);
  mesh::Mesh wide = mean;  // columns 6..14 pushed 6 mm in x: their caricature overtakes the columns beyond
  for (Eigen::Index v = 0; v < wide.num_vertices(); ++v) {
    const float x = mean.positions(0, v);
    if (x >= 6 && x <= 14) wide.positions(0, v) += 6.0f * std::sin(3.14159f * (x - 6) / 8);
  }
  const auto w = learn::score_example(wide, mean);
  REQUIRE(w.ok());
  CHECK_FALSE(w->acceptable(learn::SelectionOptions{}));

  // Found fraction below the limit.
  mesh::Mesh sparse = smooth;
  sparse.valid = MaskX::Zero(sparse.num_vertices());
  for (Eigen::Index v = 0; v < 80; ++v) sparse.valid[v] = 1;  // 20 %
  const auto p = learn::score_example(sparse, mean, raw);
  REQUIRE(p.ok());
  CHECK(p->found == Approx(0.2));
  CHECK(p->reasons.find("found") != std::string::npos);

  mesh::Mesh wrong = mean;
  wrong.positions.conservativeResize(3, 10);
  CHECK(learn::score_example(wrong, mean).status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("learn: the loop lowers the correspondence error of the reference-flow start", "[learn]") {
  const auto& scans = learn_scans();
  auto l = learn::Learner::create(meshes(scans), {}, small_options());
  REQUIRE(l.ok());
  CHECK(l->reference() == 0);
  const auto r1 = l->step();
  REQUIRE(r1.ok());
  CHECK(r1->method == "fit+refine");
  CHECK(r1->processed.size() == kScans);
  for (int i = 0; i < kScans; ++i) {
    const auto& e = l->examples()[i];
    std::printf("learn iteration 1, example %d: found %.2f, score %.2f (caricature flipped %.4f edges %.3f rough %.3f "
                "spikes %.4f; anti-face flipped %.4f edges %.3f rough %.3f spikes %.4f) %s\n", i, e.found_fraction,
                e.score.score, e.score.caricature.flipped, e.score.caricature.edge_rms, e.score.caricature.rough_rms,
                e.score.caricature.spikes, e.score.antiface.flipped, e.score.antiface.edge_rms, e.score.antiface.rough_rms,
                e.score.antiface.spikes, e.reason.c_str());
  }
  // The reference and at most ceil(9 / 2) = 5 more.
  CHECK(r1->accepted.size() >= 2);
  CHECK(r1->newly_accepted.size() <= 6);
  CHECK(r1->components == static_cast<int>(r1->accepted.size()) - 1);
  CHECK(r1->sigma2_source == "heldout");
  CHECK(r1->sigma2_shape > 0.0);
  // The paper's start: every example flowed against the reference alone (what plain mode does).
  std::vector<double> before(kScans, 0.0);
  {
    learn::LearnOptions po = small_options();
    po.plain = true;
    auto plain = learn::learn(meshes(scans), {}, po);
    REQUIRE(plain.ok());
    for (int i = 1; i < kScans; ++i) before[i] = mean_error(plain->examples[i], scans[i], scans[0]);
  }
  const auto r2 = l->step();
  REQUIRE(r2.ok());
  CHECK(l->done());
  CHECK(r2->final);
  CHECK(r2->method == "fit+refine");
  CHECK(r2->sigma2_source == "cv");
  double sum_before = 0, sum_after = 0;
  int count = 0;
  for (int i = 1; i < kScans; ++i) {
    const double after = mean_error(l->examples()[i], scans[i], scans[0]);
    std::printf("learn example %d: reference-flow %.3f mm, learnt (iteration %d in) %.3f mm, score %.2f %s\n", i, before[i],
                l->examples()[i].accepted_iteration, after, l->examples()[i].score.score, l->examples()[i].reason.c_str());
    sum_before += before[i];
    sum_after += after;
    ++count;
  }
  REQUIRE(count > 0);
  std::printf("learn: mean over the %d examples %.3f (reference flow) -> %.3f mm; df %.2f, sigma2 %.4g mm^2\n", count,
              sum_before / count, sum_after / count, r2->df_shape, r2->sigma2_shape);
  CHECK(sum_after < 0.7 * sum_before);
  // Accepted examples are never dropped (A_j ⊂ A_{j+1}); the model is the size of A.
  for (const int i : r1->accepted)
    CHECK(std::find(r2->accepted.begin(), r2->accepted.end(), i) != r2->accepted.end());
  CHECK(l->model().num_examples == static_cast<int>(r2->accepted.size()));
  CHECK(l->model().shape.components() == static_cast<Eigen::Index>(r2->accepted.size()) - 1);
  CHECK(r2->df_shape < static_cast<double>(l->model().shape.components()));
  CHECK(l->step().status().code() == StatusCode::kInvalidArgument);  // done
}

TEST_CASE("learn: on ICT-class faces fit+refine grows the training set where closest points fold", "[learn][ict]") {
  // tools/default-model/ict_face.bin (ICT-FaceKit's face part, packed): in every clone. Real faces' shape
  // variation (100 modes), scans of 2,500–3,500 vertices, 20 % missing, ±10°, mm.
  const auto bytes = io::read_file(RMORPH_DEFAULT_ASSET);
  REQUIRE(bytes.ok());
  const auto fc = synth::ict_face_class(*bytes, "ict_face.bin");
  REQUIRE(fc.ok());
  constexpr int n = 8;
  std::vector<synth::Scan> scans;
  for (int i = 0; i < n; ++i) {
    auto s = synth::make_scan(*fc, scan_options(2500, 3500, 0.2), 700 + static_cast<std::uint64_t>(i));
    REQUIRE(s.ok());
    scans.push_back(std::move(*s));
  }
  learn::LearnOptions o = small_options();
  // The baseline: closest points from the reference scan in its true pose (10 mm gate), per example.
  double baseline = 0;
  for (int i = 1; i < n; ++i) {
    const auto c = synth::closest_in_true_pose(scans[0].mesh, scans[0].transform(), scans[i].mesh, scans[i].transform(), 10.0);
    REQUIRE(c.ok());
    const Matrix3Xf truth = synth::true_positions_in_scan(scans[i].face, scans[i].transform(), scans[0].ref_triangle,
                                                          scans[0].barycentric);
    const auto err = eval::correspondence_error(*c, truth);
    REQUIRE(err.ok());
    baseline += err->mean / (n - 1);
  }
  const auto run = [&](fit::CorrespondMethod first, fit::CorrespondMethod later) {
    learn::LearnOptions lo = o;
    lo.first_method = first;
    lo.method = later;
    auto r = learn::learn(meshes(scans), {}, lo);
    REQUIRE(r.ok());
    double err = 0;
    for (int i = 1; i < n; ++i) err += mean_error(r->examples[i], scans[i], scans[0]) / (n - 1);
    return std::make_pair(std::move(*r), err);
  };
  const auto [closest, closest_err] = run(fit::CorrespondMethod::kClosestMean, fit::CorrespondMethod::kFitOnly);
  const auto [refined, refined_err] = run(o.first_method, o.method);
  const auto& rc = closest.reports.back();
  const auto& rr = refined.reports.back();
  std::printf("learn, ICT class: closest points %zu of %d in, df %.2f, %.2f mm; fit+refine %zu in, df %.2f of %lld "
              "components, %.2f mm; closest points in the true pose %.2f mm\n", rc.accepted.size(), n, rc.df_shape,
              closest_err, rr.accepted.size(), rr.df_shape, static_cast<long long>(refined.model.shape.components()),
              refined_err, baseline);
  for (int i = 0; i < n; ++i)
    std::printf("  example %d: closest-point score %.2f (%s), fit+refine score %.2f (%s)\n", i,
                closest.examples[i].score.score, closest.examples[i].reason.c_str(), refined.examples[i].score.score,
                refined.examples[i].reason.c_str());
  // Closest points fold the caricature, so nearly every example is refused; a smooth deformation does not.
  CHECK(rr.accepted.size() >= rc.accepted.size() + 2);
  CHECK(rr.df_shape > 1.5);
  CHECK(rr.df_shape < static_cast<double>(refined.model.shape.components()));
  CHECK(refined_err < closest_err);
  CHECK(refined_err < 0.9 * baseline);
}

TEST_CASE("learn: a broken example is rejected with a reason — accept and reject lists override", "[learn]") {
  std::vector<mesh::Mesh> ms = meshes(learn_scans());
  // Scan 3 broken: every 3rd vertex thrown 20 mm along z (a scanner gone wrong). Sparser spikes (every
  // 7th) no longer score as an artefact after fit+refine (score 0.67 against the threshold 1).
  for (Eigen::Index v = 0; v < ms[3].num_vertices(); v += 3) ms[3].positions(2, v) += 20.0f;
  learn::LearnOptions o = small_options();
  o.iterations = 1;
  // The fit's default iterations even under sanitizers: with small_options' 8 there the broken scan's
  // pose settles elsewhere and it scores 0.89, under the threshold.
  o.correspond.fit.iterations = learn::LearnOptions::default_correspond_options().fit.iterations;
  o.reject = {5};
  auto r = learn::learn(ms, {}, o);
  REQUIRE(r.ok());
  const auto& e = r->examples;
  CHECK_FALSE(e[3].accepted);
  CHECK_FALSE(e[3].reason.empty());
  std::printf("learn: broken scan 3 rejected: %s (score %.2f)\n", e[3].reason.c_str(), e[3].score.score);
  CHECK_FALSE(e[5].accepted);
  CHECK(e[5].reason == "rejected by the supervisor");
  CHECK(e[0].accepted);
  // Forced in: the broken scan is accepted when the supervisor says so.
  o.reject = {};
  o.accept = {3};
  auto forced = learn::learn(ms, {}, o);
  REQUIRE(forced.ok());
  CHECK(forced->examples[3].accepted);
  CHECK(forced->examples[3].score.score > o.selection.threshold);
}

TEST_CASE("learn: a resumed run equals an uninterrupted one, on any thread count", "[learn]") {
  const auto ms = meshes(learn_scans());
  learn::LearnOptions o = small_options();
  o.threads = 2;
  auto full = learn::learn(ms, {}, o);
  REQUIRE(full.ok());

  // Interrupted after iteration 1: checkpoint to a file, a new process (a new learner) resumes, 1 thread.
  const std::string dir = test::temp_dir("learn-resume");
  const std::string path = dir + "/train.ckpt";
  {
    auto first = learn::Learner::create(ms, {}, o);
    REQUIRE(first.ok());
    REQUIRE(first->step().ok());
    REQUIRE(learn::save_checkpoint(path, *first).ok());
  }
  learn::LearnOptions o1 = o;
  o1.threads = 1;
  auto resumed = learn::load_checkpoint(path, ms, {}, o1);
  REQUIRE(resumed.ok());
  CHECK(resumed->iteration() == 1);
  while (!resumed->done()) REQUIRE(resumed->step().ok());
  const auto& a = full->model;
  const auto& b = resumed->model();
  REQUIRE(a.shape.basis.cols() == b.shape.basis.cols());
  CHECK(a.shape.mean == b.shape.mean);  // bitwise
  CHECK(a.shape.basis == b.shape.basis);
  CHECK(a.shape.w == b.shape.w);
  CHECK(a.shape.sigma2 == b.shape.sigma2);
  CHECK(a.texture.basis == b.texture.basis);
  CHECK(a.texture.sigma2 == b.texture.sigma2);
  for (int i = 0; i < kScans; ++i) {
    CHECK(full->examples[i].accepted == resumed->examples()[i].accepted);
    CHECK(full->examples[i].warped.positions == resumed->examples()[i].warped.positions);
  }
  // A checkpoint of a finished run restores to a finished learner with the same bytes.
  const auto bytes = resumed->serialize();
  auto again = learn::Learner::restore(bytes, "ckpt", ms, {}, o1);
  REQUIRE(again.ok());
  CHECK(again->done());
  CHECK(again->serialize() == bytes);
}

TEST_CASE("choose_reference: the same choice on any thread count — cancellation stops it", "[learn]") {
  // Five scans of about the same completeness, so that three are candidates and each is aligned to four
  // others (the threaded part).
  std::vector<mesh::Mesh> scans;
  for (int i = 0; i < 5; ++i)
    scans.push_back(synth::make_scan(learn_class(), scan_options(1500, 2000, 0.1), 900 + static_cast<std::uint64_t>(i))->mesh);
  int candidates = 0;
  CallbackProgress count([&](std::string_view, double, std::string_view message) { candidates += message == "typicality"; });
  const auto one = learn::choose_reference(scans, &count, nullptr, 1);
  CHECK(candidates >= 2);
  const auto two = learn::choose_reference(scans, nullptr, nullptr, 2);
  REQUIRE(one.ok());
  REQUIRE(two.ok());
  CHECK(*one == *two);
  CHECK(*one >= 0);
  CHECK(*one < 5);
  CancelToken cancel;
  cancel.cancel();
  const auto stopped = learn::choose_reference(scans, nullptr, &cancel, 2);
  CHECK(stopped.status().code() == StatusCode::kCancelled);
}

TEST_CASE("learn: bad input gives a clear Status", "[learn]") {
  const auto ms = meshes(learn_scans());
  auto none = learn::Learner::create({}, {}, {});
  CHECK(none.status().code() == StatusCode::kInvalidArgument);
  CHECK(none.status().message().find("at least 2 scans") != std::string::npos);
  learn::LearnOptions o = small_options();
  o.reference = 99;
  auto ref = learn::Learner::create(ms, {}, o);
  CHECK(ref.status().code() == StatusCode::kInvalidArgument);
  CHECK(ref.status().message().find("reference index 99") != std::string::npos);
  o = small_options();
  o.accept = {1};
  o.reject = {1};
  CHECK(learn::Learner::create(ms, {}, o).status().message().find("both accepted and rejected") != std::string::npos);
  o = small_options();
  o.reject = {0};
  CHECK(learn::Learner::create(ms, {}, o).status().message().find("cannot be rejected") != std::string::npos);
  o = small_options();
  o.iterations = 0;
  CHECK(learn::Learner::create(ms, {}, o).status().message().find("iterations") != std::string::npos);
  auto names = learn::Learner::create(ms, {"a", "b"}, small_options());
  CHECK(names.status().code() == StatusCode::kInvalidArgument);

  // Checkpoints: garbage, truncated, another scan set, other options, a missing file.
  const std::vector<std::uint8_t> garbage = {'h', 'e', 'l', 'l', 'o', 0, 1, 2, 3, 4, 5, 6, 7};
  auto g = learn::Learner::restore(garbage, "bad.ckpt", ms, {}, small_options());
  CHECK(g.status().code() == StatusCode::kInvalidData);
  CHECK(g.status().message() == "bad.ckpt: not an rmorph learning checkpoint");
  auto l = learn::Learner::create(ms, {}, small_options());
  REQUIRE(l.ok());
  const auto bytes = l->serialize();
  const std::vector<std::uint8_t> cut(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(bytes.size() / 2));
  auto t = learn::Learner::restore(cut, "cut.ckpt", ms, {}, small_options());
  CHECK(t.status().code() == StatusCode::kInvalidData);
  CHECK(t.status().message().find("cut.ckpt: truncated") == 0);
  std::vector<mesh::Mesh> fewer(ms.begin(), ms.end() - 1);
  CHECK(learn::Learner::restore(bytes, "x", fewer, {}, small_options()).status().message().find("scans") != std::string::npos);
  learn::LearnOptions plain = small_options();
  plain.plain = true;
  CHECK(learn::Learner::restore(bytes, "x", ms, {}, plain).status().message().find("other options") != std::string::npos);
  auto missing = learn::load_checkpoint(test::temp_dir("learn-bad") + "/none.ckpt", ms, {}, small_options());
  CHECK(missing.status().code() == StatusCode::kNotFound);
}

TEST_CASE("learn: plain mode flows against the reference once, PCA with sigma2 0 and a CV noise estimate", "[learn]") {
  learn::LearnOptions o = small_options();
  o.plain = true;
  o.iterations = 5;  // plain mode is one pass whatever the count
  auto r = learn::learn(meshes(learn_scans()), {}, o);
  REQUIRE(r.ok());
  REQUIRE(r->reports.size() == 1);
  const auto& rep = r->reports[0];
  CHECK(rep.method == "reference-flow");
  CHECK(rep.sigma2_source == "plain");
  CHECK(r->model.shape.sigma2 == 0.0);
  CHECK(rep.df_shape == Approx(static_cast<double>(r->model.shape.components())));
  CHECK(rep.noise_cv > 0.0);
  CHECK(rep.df_at_noise_cv < rep.df_shape);
  for (const auto& e : r->examples) CHECK(e.accepted);
  CHECK(r->model.shape.components() == kScans - 1);
}
