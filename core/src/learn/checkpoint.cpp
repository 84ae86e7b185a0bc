// The learning loop's state as bytes, so that a run killed at any moment resumes from its last completed
// iteration and gives the same model as an uninterrupted run (issue 7; the loop is the paper's sec. 4).
//
// Format "RMLEARN1", little-endian, every number in its in-memory width (float32 geometry and bases,
// float64 statistics: restored bitwise):
//   magic[8], u32 version (1)
//   u32 m, then per scan: string name, u64 vertex count
//   fingerprint: u8 plain, i32 method, i32 first method, i32 reference, i32 components, i32 σ² mode, f64 σ²_fixed,
//                f64 σ²_texture_fixed, u64 seed, i32 folds, u8 texture, i32 max_new
//   i32 iterations done, u8 done, f64 reference scale
//   model: string unit, i32 examples, string generator, triangles (i32 matrix), shape, texture
//          (each: f32 mean, f32 basis, f64 w, f64 σ²)
//   m example states, then u32 reports and the reports
// A string is u32 length + bytes; a matrix is u64 rows, u64 cols + column-major data.
#include <cstring>
#include <type_traits>

#include "rmorph/learn/learn.hpp"

namespace rmorph::learn {
namespace {

constexpr char kMagic[8] = {'R', 'M', 'L', 'E', 'A', 'R', 'N', '1'};
constexpr std::uint32_t kVersion = 1;

class Writer {
 public:
  template <class T>
  void put(T v) {
    static_assert(std::is_arithmetic_v<T>);
    const auto* p = reinterpret_cast<const std::uint8_t*>(&v);
    out.insert(out.end(), p, p + sizeof(T));
  }
  void str(const std::string& s) {
    put<std::uint32_t>(static_cast<std::uint32_t>(s.size()));
    out.insert(out.end(), s.begin(), s.end());
  }
  template <class M>
  void mat(const M& m) {
    put<std::uint64_t>(static_cast<std::uint64_t>(m.rows()));
    put<std::uint64_t>(static_cast<std::uint64_t>(m.cols()));
    const auto* p = reinterpret_cast<const std::uint8_t*>(m.data());
    out.insert(out.end(), p, p + sizeof(typename M::Scalar) * static_cast<std::size_t>(m.size()));
  }
  void ints(const std::vector<int>& v) {
    put<std::uint32_t>(static_cast<std::uint32_t>(v.size()));
    for (const int x : v) put<std::int32_t>(x);
  }
  std::vector<std::uint8_t> out;
};

class Reader {
 public:
  explicit Reader(std::span<const std::uint8_t> b) : bytes(b) {}
  template <class T>
  T get() {
    T v{};
    if (!need(sizeof(T))) return v;
    std::memcpy(&v, bytes.data() + pos, sizeof(T));
    pos += sizeof(T);
    return v;
  }
  std::string str() {
    const auto n = get<std::uint32_t>();
    if (!need(n)) return {};
    std::string s(reinterpret_cast<const char*>(bytes.data() + pos), n);
    pos += n;
    return s;
  }
  template <class M>
  void mat(M& m) {
    const auto r = get<std::uint64_t>(), c = get<std::uint64_t>();
    using S = typename M::Scalar;
    if (!ok || (M::RowsAtCompileTime != Eigen::Dynamic && r != static_cast<std::uint64_t>(M::RowsAtCompileTime)) ||
        (M::ColsAtCompileTime != Eigen::Dynamic && c != static_cast<std::uint64_t>(M::ColsAtCompileTime)) ||
        (c != 0 && r > (bytes.size() - pos) / sizeof(S) / c)) {
      ok = false;
      return;
    }
    m.resize(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c));
    if (!need(sizeof(S) * r * c)) return;
    std::memcpy(m.data(), bytes.data() + pos, sizeof(S) * r * c);
    pos += sizeof(S) * r * c;
  }
  std::vector<int> ints() {
    const auto n = get<std::uint32_t>();
    std::vector<int> v;
    if (!ok || n > (bytes.size() - pos) / 4) {
      ok = false;
      return v;
    }
    for (std::uint32_t i = 0; i < n; ++i) v.push_back(get<std::int32_t>());
    return v;
  }
  bool need(std::size_t n) {
    if (!ok || n > bytes.size() - pos) {
      ok = false;
      return false;
    }
    return true;
  }
  std::span<const std::uint8_t> bytes;
  std::size_t pos = 0;
  bool ok = true;
};

void put_model(Writer& w, const model::LinearModel& lm) {
  w.mat(lm.mean);
  w.mat(lm.basis);
  w.mat(lm.w);
  w.put<double>(lm.sigma2);
}

void get_model(Reader& r, model::LinearModel& lm) {
  r.mat(lm.mean);
  r.mat(lm.basis);
  r.mat(lm.w);
  lm.sigma2 = r.get<double>();
}

void put_pose(Writer& w, const fit::Pose& p) {
  w.put<double>(p.scale);
  w.mat(p.rotation);
  w.mat(p.translation);
}

void get_pose(Reader& r, fit::Pose& p) {
  p.scale = r.get<double>();
  r.mat(p.rotation);
  r.mat(p.translation);
}

void put_measures(Writer& w, const ArtefactMeasures& a) {
  w.put<double>(a.flipped);
  w.put<double>(a.edge_rms);
  w.put<double>(a.rough_rms);
  w.put<double>(a.spikes);
}

void get_measures(Reader& r, ArtefactMeasures& a) {
  a.flipped = r.get<double>();
  a.edge_rms = r.get<double>();
  a.rough_rms = r.get<double>();
  a.spikes = r.get<double>();
}

void put_fingerprint(Writer& w, const LearnOptions& o, int reference) {
  w.put<std::uint8_t>(o.plain ? 1 : 0);
  w.put<std::int32_t>(static_cast<std::int32_t>(o.method));
  w.put<std::int32_t>(static_cast<std::int32_t>(o.first_method));
  w.put<std::int32_t>(reference);
  w.put<std::int32_t>(o.components);
  w.put<std::int32_t>(static_cast<std::int32_t>(o.sigma2_mode));
  w.put<double>(o.sigma2_fixed);
  w.put<double>(o.sigma2_texture_fixed);
  w.put<std::uint64_t>(o.seed);
  w.put<std::int32_t>(o.cv_folds);
  w.put<std::uint8_t>(o.texture ? 1 : 0);
  w.put<std::int32_t>(o.max_new_per_iteration);
}

}  // namespace

std::vector<std::uint8_t> Learner::serialize() const {
  Writer w;
  w.out.insert(w.out.end(), kMagic, kMagic + 8);
  w.put<std::uint32_t>(kVersion);
  w.put<std::uint32_t>(static_cast<std::uint32_t>(scans_.size()));
  for (std::size_t i = 0; i < scans_.size(); ++i) {
    w.str(names_[i]);
    w.put<std::uint64_t>(static_cast<std::uint64_t>(scans_[i].num_vertices()));
  }
  put_fingerprint(w, options_, reference_);
  w.put<std::int32_t>(iteration_);
  w.put<std::uint8_t>(done_ ? 1 : 0);
  w.put<double>(reference_scale_);
  w.str(model_.unit);
  w.put<std::int32_t>(model_.num_examples);
  w.str(model_.generator);
  w.mat(model_.triangles);
  put_model(w, model_.shape);
  put_model(w, model_.texture);
  for (const ExampleState& e : examples_) {
    w.put<std::uint8_t>(e.processed ? 1 : 0);
    w.put<std::uint8_t>(e.accepted ? 1 : 0);
    w.put<std::int32_t>(e.accepted_iteration);
    w.mat(e.warped.positions);
    w.mat(e.warped.colors);
    w.mat(e.warped.valid);
    put_pose(w, e.pose);
    w.put<double>(e.found_fraction);
    put_measures(w, e.score.caricature);
    put_measures(w, e.score.antiface);
    w.put<double>(e.score.found);
    w.put<double>(e.score.score);
    w.str(e.score.reasons);
    w.str(e.reason);
  }
  w.put<std::uint32_t>(static_cast<std::uint32_t>(reports_.size()));
  for (const IterationReport& r : reports_) {
    w.put<std::int32_t>(r.iteration);
    w.str(r.method);
    w.ints(r.processed);
    w.ints(r.newly_accepted);
    w.ints(r.accepted);
    w.put<std::int32_t>(r.components);
    w.put<double>(r.sigma2_shape);
    w.put<double>(r.sigma2_texture);
    w.str(r.sigma2_source);
    w.put<double>(r.df_shape);
    w.put<double>(r.variance_sum_shape);
    w.put<double>(r.noise_cv);
    w.put<double>(r.df_at_noise_cv);
    w.put<std::int32_t>(r.em_iterations);
    w.put<std::uint8_t>(r.final ? 1 : 0);
    w.put<double>(r.seconds_correspond);
    w.put<double>(r.seconds_select);
    w.put<double>(r.seconds_build);
    w.put<double>(r.seconds_sigma2);
  }
  return std::move(w.out);
}

StatusOr<Learner> Learner::restore(std::span<const std::uint8_t> bytes, const std::string& name,
                                   std::vector<mesh::Mesh> scans, std::vector<std::string> names,
                                   const LearnOptions& options) {
  RMORPH_RETURN_IF_ERROR(validate(options));
  const auto bad = [&name](const std::string& what) { return invalid_data(name + ": " + what); };
  if (bytes.size() < 12 || std::memcmp(bytes.data(), kMagic, 8) != 0) return bad("not an rmorph learning checkpoint");
  Reader r(bytes.subspan(8));
  const auto version = r.get<std::uint32_t>();
  if (version != kVersion) return bad("checkpoint version " + std::to_string(version) + ", this rmorph reads " + std::to_string(kVersion));
  const auto m = r.get<std::uint32_t>();
  if (names.empty()) {
    for (std::size_t i = 0; i < scans.size(); ++i) names.push_back("scan " + std::to_string(i));
  }
  if (!r.ok) return bad("truncated checkpoint");
  if (m != scans.size() || names.size() != scans.size()) {
    return bad("the checkpoint is of " + std::to_string(m) + " scans, this run has " + std::to_string(scans.size()));
  }
  for (std::uint32_t i = 0; i < m; ++i) {
    const std::string n = r.str();
    const auto nv = r.get<std::uint64_t>();
    if (!r.ok) return bad("truncated checkpoint");
    if (n != names[i] || nv != static_cast<std::uint64_t>(scans[i].num_vertices())) {
      return bad("scan " + std::to_string(i) + " of the checkpoint is " + n + " (" + std::to_string(nv) +
                 " vertices), this run's is " + names[i] + " (" + std::to_string(scans[i].num_vertices()) + ")");
    }
  }
  Learner l;
  // The fingerprint must equal the one these options give with the saved reference.
  const std::size_t fp_start = r.pos;
  r.get<std::uint8_t>();
  r.get<std::int32_t>();
  r.get<std::int32_t>();
  const auto reference = r.get<std::int32_t>();
  if (!r.ok || reference < 0 || reference >= static_cast<std::int32_t>(m)) return bad("truncated or corrupt checkpoint");
  r.pos = fp_start;
  {
    Writer fw;
    put_fingerprint(fw, options, reference);
    if (!r.need(fw.out.size()) || std::memcmp(r.bytes.data() + r.pos, fw.out.data(), fw.out.size()) != 0) {
      return bad("the checkpoint was made with other options (plain, methods, reference, components, sigma2, "
                 "seed, folds, texture or max-new differ)");
    }
    r.pos += fw.out.size();
  }
  if (options.reference != -1 && options.reference != reference) return bad("the checkpoint has another reference");
  l.options_ = options;
  l.options_.reference = reference;
  l.reference_ = reference;
  l.iteration_ = r.get<std::int32_t>();
  l.done_ = r.get<std::uint8_t>() != 0;
  l.reference_scale_ = r.get<double>();
  model::MorphableModel& mm = l.model_;
  mm.unit = r.str();
  mm.num_examples = r.get<std::int32_t>();
  mm.generator = r.str();
  r.mat(mm.triangles);
  get_model(r, mm.shape);
  get_model(r, mm.texture);
  if (!r.ok) return bad("truncated checkpoint");
  if (const Status s = mm.check(); !s.ok()) return bad("the saved model is inconsistent: " + s.message());
  l.examples_.resize(m);
  for (ExampleState& e : l.examples_) {
    e.processed = r.get<std::uint8_t>() != 0;
    e.accepted = r.get<std::uint8_t>() != 0;
    e.accepted_iteration = r.get<std::int32_t>();
    r.mat(e.warped.positions);
    r.mat(e.warped.colors);
    r.mat(e.warped.valid);
    if (e.processed) e.warped.triangles = mm.triangles;
    get_pose(r, e.pose);
    e.found_fraction = r.get<double>();
    get_measures(r, e.score.caricature);
    get_measures(r, e.score.antiface);
    e.score.found = r.get<double>();
    e.score.score = r.get<double>();
    e.score.reasons = r.str();
    e.reason = r.str();
    if (!r.ok) return bad("truncated checkpoint");
    if (e.processed && (e.warped.num_vertices() != mm.num_vertices() || e.warped.valid.size() != mm.num_vertices())) {
      return bad("a saved example does not match the saved model's vertex count");
    }
  }
  const auto reports = r.get<std::uint32_t>();
  if (!r.ok || reports > static_cast<std::uint32_t>(l.iteration_)) return bad("truncated or corrupt checkpoint");
  for (std::uint32_t i = 0; i < reports; ++i) {
    IterationReport rep;
    rep.iteration = r.get<std::int32_t>();
    rep.method = r.str();
    rep.processed = r.ints();
    rep.newly_accepted = r.ints();
    rep.accepted = r.ints();
    rep.components = r.get<std::int32_t>();
    rep.sigma2_shape = r.get<double>();
    rep.sigma2_texture = r.get<double>();
    rep.sigma2_source = r.str();
    rep.df_shape = r.get<double>();
    rep.variance_sum_shape = r.get<double>();
    rep.noise_cv = r.get<double>();
    rep.df_at_noise_cv = r.get<double>();
    rep.em_iterations = r.get<std::int32_t>();
    rep.final = r.get<std::uint8_t>() != 0;
    rep.seconds_correspond = r.get<double>();
    rep.seconds_select = r.get<double>();
    rep.seconds_build = r.get<double>();
    rep.seconds_sigma2 = r.get<double>();
    if (!r.ok) return bad("truncated checkpoint");
    l.reports_.push_back(std::move(rep));
  }
  if (r.pos != r.bytes.size()) return bad("trailing bytes after the checkpoint");
  // More iterations asked for than the saved run had: the loop goes on unless every example is in.
  if (l.done_ && l.iteration_ < options.iterations && !options.plain) {
    bool all = true;
    for (const ExampleState& e : l.examples_) all = all && e.accepted;
    l.done_ = all;
  }
  l.scans_ = std::move(scans);
  l.names_ = std::move(names);
  return l;
}

}  // namespace rmorph::learn
