#include "hybridmap/scene/synthetic_scene.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

#include "hybridmap/util/threading.h"

namespace hybridmap {
namespace {

constexpr double kPi = 3.14159265358979323846;

// splitmix64: seeds and hashes.
uint64_t SplitMix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

// xoshiro256** with helpers; fast and independent per stream.
class Rng {
 public:
  Rng(uint64_t seed, uint64_t stream) {
    uint64_t x = SplitMix(seed ^ SplitMix(stream + 0x1234567ULL));
    for (uint64_t& s : s_) {
      x = SplitMix(x);
      s = x;
    }
  }
  uint64_t Next() {
    const uint64_t result = Rotl(s_[1] * 5, 7) * 9;
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = Rotl(s_[3], 45);
    return result;
  }
  double Uniform() { return (Next() >> 11) * (1.0 / 9007199254740992.0); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  int64_t Index(int64_t n) { return static_cast<int64_t>(Next() % static_cast<uint64_t>(n)); }
  // Approximately standard normal: Irwin-Hall sum of 4 uniforms, rescaled.
  // Four 16-bit uniforms from one draw; cheap enough for 1e9 samples.
  float FastNormal() {
    const uint64_t r = Next();
    const float sum =
        static_cast<float>((r & 0xFFFF) + ((r >> 16) & 0xFFFF) + ((r >> 32) & 0xFFFF) + (r >> 48));
    return (sum * (1.0f / 65536.0f) - 2.0f) * 1.7320508f;
  }
  double Normal() {  // Box-Muller, for the few geometric draws
    const double u1 = std::max(Uniform(), 1e-300);
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
  }

 private:
  static uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  uint64_t s_[4];
};

// Streams: distinct purposes never share random numbers.
enum Stream : uint64_t {
  kCameraStream = 1ULL << 40,
  kPrototypeStream = 2ULL << 40,
  kGeometryStream = 3ULL << 40,
  kDescriptorStream = 4ULL << 40,
  kQueryCameraStream = 5ULL << 40,
  kQueryFeatureStream = 6ULL << 40,
};

// SIFT-style normalisation: unit L2, clip at 0.2, unit L2 again, x512.
void SiftNormalize(float* v) {
  for (int pass = 0; pass < 2; ++pass) {
    double norm2 = 0;
    for (int k = 0; k < kDescriptorDim; ++k) norm2 += double(v[k]) * v[k];
    const float inv = norm2 > 0 ? static_cast<float>(1.0 / std::sqrt(norm2)) : 0.f;
    for (int k = 0; k < kDescriptorDim; ++k) {
      v[k] *= inv;
      if (pass == 0) v[k] = std::min(v[k], 0.2f);
    }
  }
  for (int k = 0; k < kDescriptorDim; ++k) v[k] *= 512.f;
}

void Quantize(const float* v, uint8_t* out) {
  for (int k = 0; k < kDescriptorDim; ++k) {
    out[k] = static_cast<uint8_t>(std::min(255.f, std::max(0.f, std::round(v[k]))));
  }
}

struct Camera {
  Eigen::Matrix3d R;  // cam_from_world
  Eigen::Vector3d t;
  double f, cx, cy;
  int width, height;
};

bool Project(const Camera& cam, const Eigen::Vector3d& X, Eigen::Vector2d* uv) {
  const Eigen::Vector3d x = cam.R * X + cam.t;
  if (x.z() < 0.1) return false;
  const double u = cam.f * x.x() / x.z() + cam.cx;
  const double v = cam.f * x.y() / x.z() + cam.cy;
  if (u < 0 || v < 0 || u > cam.width || v > cam.height) return false;
  *uv = Eigen::Vector2d(u, v);
  return true;
}

// Per-thread chunk of generated tracks.
struct Chunk {
  std::vector<int64_t> lengths;
  std::vector<int32_t> image_index;
  std::vector<float> keypoint;  // x, y
  std::vector<double> xyz;
  std::vector<double> error;
};

}  // namespace

SyntheticSceneOptions SyntheticSceneOptions::Small(int64_t num_points, int num_images) {
  SyntheticSceneOptions o;
  o.num_points = num_points;
  o.num_images = num_images;
  o.max_track_length = std::min(o.max_track_length, num_images);
  o.num_appearance_clusters = static_cast<int>(std::max<int64_t>(1, num_points / 10));
  return o;
}

void SyntheticSceneOptions::Check() const {
  auto fail = [](const std::string& field, const std::string& what) {
    throw std::invalid_argument("SyntheticSceneOptions." + field + " " + what);
  };
  if (num_points < 0) fail("num_points", "must be >= 0");
  if (num_points > std::numeric_limits<int32_t>::max()) fail("num_points", "must be < 2^31");
  if (num_images < 2) fail("num_images", "must be >= 2");
  if (min_track_length < 1) fail("min_track_length", "must be >= 1");
  if (min_track_length > num_images) fail("min_track_length", "must be <= num_images");
  if (max_track_length < min_track_length) fail("max_track_length", "must be >= min_track_length");
  const int max_len = std::min(max_track_length, num_images);
  if (!(mean_track_length >= min_track_length && mean_track_length <= max_len)) {
    fail("mean_track_length",
         "must be within [min_track_length, min(max_track_length, "
         "num_images)], got " +
             std::to_string(mean_track_length));
  }
  if (num_appearance_clusters < 1) fail("num_appearance_clusters", "must be >= 1");
  if (!(point_noise >= 0)) fail("point_noise", "must be >= 0");
  if (!(observation_noise >= 0)) fail("observation_noise", "must be >= 0");
  if (!(keypoint_noise >= 0)) fail("keypoint_noise", "must be >= 0");
  if (!(ring_radius > 0)) fail("ring_radius", "must be > 0");
  if (!(min_depth > 0 && max_depth > min_depth)) fail("min_depth/max_depth", "need 0 < min < max");
}

double SolveTrackLengthExponent(double mean, int min_length, int max_length) {
  auto mean_for = [&](double alpha) {
    double num = 0, den = 0;
    for (int L = min_length; L <= max_length; ++L) {
      const double w = std::pow(static_cast<double>(L), -alpha);
      num += L * w;
      den += w;
    }
    return num / den;
  };
  double lo = -5.0, hi = 20.0;  // mean_for is decreasing in alpha
  for (int it = 0; it < 200; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (mean_for(mid) > mean) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return 0.5 * (lo + hi);
}

namespace {

// A camera at ring position `ring_index` +- `jitter` (in image steps of the
// ring of num_images), looking inwards at a random target, with a photo size
// and focal drawn as for every image.
Camera DrawRingCamera(const SyntheticSceneOptions& options, double ring_index, double jitter,
                      Rng* rng) {
  static const int kSizes[][2] = {{1024, 768}, {768, 1024}, {1600, 1200}, {1200, 1600},
                                  {800, 600},  {600, 800},  {1280, 960},  {500, 375}};
  Camera cam;
  const int* size = kSizes[rng->Index(8)];
  cam.width = size[0];
  cam.height = size[1];
  cam.f = 1.2 * std::max(cam.width, cam.height) * rng->Uniform(0.7, 1.3);
  cam.cx = 0.5 * cam.width;
  cam.cy = 0.5 * cam.height;
  const double angle = 2 * kPi * (ring_index + rng->Uniform(-jitter, jitter)) / options.num_images;
  const double radius = options.ring_radius * rng->Uniform(0.85, 1.15);
  const Eigen::Vector3d centre(radius * std::cos(angle), radius * std::sin(angle),
                               1.6 + 0.5 * rng->Normal());
  const Eigen::Vector3d target(0.3 * options.ring_radius * rng->Normal(),
                               0.3 * options.ring_radius * rng->Normal(),
                               0.1 * options.ring_radius * rng->Uniform());
  // Camera axes: z forward, x right, y down (COLMAP).
  const Eigen::Vector3d z = (target - centre).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ());
  if (x.norm() < 1e-6) x = Eigen::Vector3d::UnitX();
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  cam.R.row(0) = x.transpose();
  cam.R.row(1) = y.transpose();
  cam.R.row(2) = z.transpose();
  cam.t = -cam.R * centre;
  return cam;
}

// The ring of cameras (one per image): intrinsics, poses and the image table.
std::vector<Camera> MakeCameras(const SyntheticSceneOptions& options, Scene* scene_out) {
  const int I = options.num_images;
  Scene& scene = *scene_out;
  std::vector<Camera> cameras(I);
  Rng rng(options.seed, kCameraStream);
  scene.cameras.model.assign(I, "SIMPLE_PINHOLE");
  scene.cameras.width.resize(I);
  scene.cameras.height.resize(I);
  scene.cameras.num_params.assign(I, 3);
  scene.cameras.params.setConstant(I, kMaxCameraParams, std::numeric_limits<double>::quiet_NaN());
  scene.images.name.resize(I);
  scene.images.camera_index.resize(I);
  scene.images.qvec.resize(I, 4);
  scene.images.tvec.resize(I, 3);
  scene.images.image_id.resize(I);
  for (int i = 0; i < I; ++i) {
    Camera& cam = cameras[i];
    cam = DrawRingCamera(options, i, 0.3, &rng);
    const Eigen::Quaterniond q(cam.R);
    scene.cameras.width[i] = cam.width;
    scene.cameras.height[i] = cam.height;
    scene.cameras.params(i, 0) = cam.f;
    scene.cameras.params(i, 1) = cam.cx;
    scene.cameras.params(i, 2) = cam.cy;
    char name[64];
    std::snprintf(name, sizeof(name), "synthetic/img_%05d.jpg", i);
    scene.images.name[i] = name;
    scene.images.camera_index[i] = i;
    scene.images.qvec.row(i) << q.w(), q.x(), q.y(), q.z();
    scene.images.tvec.row(i) = cam.t.transpose();
    scene.images.image_id[i] = i + 1;
  }
  return cameras;
}

// Track lengths from a truncated power law whose mean is mean_track_length.
class TrackLengthSampler {
 public:
  TrackLengthSampler(const SyntheticSceneOptions& options, int max_len)
      : min_length_(options.min_track_length),
        alpha_(SolveTrackLengthExponent(options.mean_track_length, min_length_, max_len)) {
    double total = 0;
    for (int L = min_length_; L <= max_len; ++L) {
      total += std::pow(static_cast<double>(L), -alpha_);
      cdf_.push_back(total);
    }
    for (double& c : cdf_) c /= total;
  }
  double alpha() const { return alpha_; }
  int operator()(Rng* rng) const {
    const double u = rng->Uniform();
    const auto it = std::lower_bound(cdf_.begin(), cdf_.end(), u);
    return min_length_ + static_cast<int>(std::min<ptrdiff_t>(it - cdf_.begin(), cdf_.size() - 1));
  }

 private:
  int min_length_;
  double alpha_;
  std::vector<double> cdf_;
};

// Points placed in front of a seed image and observed by neighbouring ring
// images, with noisy keypoints; one chunk of consecutive points per thread.
std::vector<Chunk> PlacePoints(const SyntheticSceneOptions& options,
                               const std::vector<Camera>& cameras,
                               const TrackLengthSampler& sample_length, int num_threads) {
  const int I = options.num_images;
  const int64_t P = options.num_points;
  std::vector<Chunk> chunks(num_threads);
  ParallelFor(0, P, num_threads, [&](int64_t begin, int64_t end, int t) {
    Chunk& chunk = chunks[t];
    chunk.lengths.reserve(end - begin);
    chunk.xyz.reserve(3 * (end - begin));
    std::vector<std::pair<int32_t, Eigen::Vector2d>> obs;
    std::vector<int32_t> tried;
    for (int64_t p = begin; p < end; ++p) {
      Rng rng(options.seed, kGeometryStream + static_cast<uint64_t>(p));
      const int length = sample_length(&rng);
      Eigen::Vector3d X;
      for (int attempt = 0;; ++attempt) {
        obs.clear();
        const int seed_image = static_cast<int>(rng.Index(I));
        const Camera& cam = cameras[seed_image];
        const Eigen::Vector2d uv(rng.Uniform(0, cam.width), rng.Uniform(0, cam.height));
        const double depth = rng.Uniform(options.min_depth, options.max_depth);
        const Eigen::Vector3d x_cam((uv.x() - cam.cx) / cam.f * depth,
                                    (uv.y() - cam.cy) / cam.f * depth, depth);
        X = cam.R.transpose() * (x_cam - cam.t);
        obs.emplace_back(seed_image, uv);
        tried.assign(1, seed_image);
        // Neighbouring ring images; the window widens as attempts fail.
        int window = std::max(3, length);
        for (int a = 0; a < 24 * length && static_cast<int>(obs.size()) < length; ++a) {
          if (a > 0 && a % (3 * length) == 0) window = std::min(I, window * 2);
          const int offset = static_cast<int>(rng.Index(2 * window + 1)) - window;
          const int j = ((seed_image + offset) % I + I) % I;
          if (std::find(tried.begin(), tried.end(), j) != tried.end()) continue;
          tried.push_back(j);
          Eigen::Vector2d uvj;
          if (Project(cameras[j], X, &uvj)) obs.emplace_back(j, uvj);
        }
        if (static_cast<int>(obs.size()) >= options.min_track_length || attempt >= 50) break;
      }
      if (static_cast<int>(obs.size()) < options.min_track_length) {
        throw std::runtime_error("GenerateSyntheticScene: cannot place point " + std::to_string(p) +
                                 " in min_track_length images");
      }
      std::sort(obs.begin(), obs.end(),
                [](const auto& a, const auto& b) { return a.first < b.first; });
      double error = 0;
      for (const auto& [image, uv] : obs) {
        const Camera& cam = cameras[image];
        Eigen::Vector2d noisy(uv.x() + options.keypoint_noise * rng.Normal(),
                              uv.y() + options.keypoint_noise * rng.Normal());
        noisy.x() = std::min<double>(std::max(noisy.x(), 0.0), cam.width);
        noisy.y() = std::min<double>(std::max(noisy.y(), 0.0), cam.height);
        error += (noisy - uv).norm();
        chunk.image_index.push_back(image);
        chunk.keypoint.push_back(static_cast<float>(noisy.x()));
        chunk.keypoint.push_back(static_cast<float>(noisy.y()));
      }
      chunk.lengths.push_back(static_cast<int64_t>(obs.size()));
      chunk.xyz.insert(chunk.xyz.end(), {X.x(), X.y(), X.z()});
      chunk.error.push_back(error / obs.size());
    }
  });
  return chunks;
}

// Concatenates the chunks in point order; keypoint indices, ids and colours.
void AssembleTracks(const SyntheticSceneOptions& options, std::vector<Chunk>* chunks_in,
                    Scene* scene_out) {
  const int I = options.num_images;
  const int64_t P = options.num_points;
  std::vector<Chunk>& chunks = *chunks_in;
  Scene& scene = *scene_out;
  // Concatenate chunks in point order.
  int64_t O = 0;
  for (const Chunk& c : chunks) O += static_cast<int64_t>(c.image_index.size());
  SceneTracks& tracks = scene.tracks;
  tracks.offsets.assign(1, 0);
  tracks.offsets.reserve(P + 1);
  tracks.image_index.reserve(O);
  tracks.keypoint.resize(O, 2);
  scene.points.xyz.resize(P, 3);
  scene.points.error.reserve(P);
  {
    int64_t o = 0, p = 0;
    for (Chunk& c : chunks) {
      for (int64_t len : c.lengths) tracks.offsets.push_back(tracks.offsets.back() + len);
      tracks.image_index.insert(tracks.image_index.end(), c.image_index.begin(),
                                c.image_index.end());
      std::copy(c.keypoint.begin(), c.keypoint.end(), tracks.keypoint.data() + 2 * o);
      std::copy(c.xyz.begin(), c.xyz.end(), scene.points.xyz.data() + 3 * p);
      scene.points.error.insert(scene.points.error.end(), c.error.begin(), c.error.end());
      o += static_cast<int64_t>(c.image_index.size());
      p += static_cast<int64_t>(c.lengths.size());
      c = Chunk();
    }
  }
  // Keypoint indices: observations numbered per image in point order.
  tracks.point2D_index.resize(O);
  {
    std::vector<int32_t> counter(I, 0);
    for (int64_t o = 0; o < O; ++o) tracks.point2D_index[o] = counter[tracks.image_index[o]]++;
  }
  scene.points.point3D_id.resize(P);
  scene.points.color.resize(P, 3);
  for (int64_t p = 0; p < P; ++p) {
    scene.points.point3D_id[p] = p + 1;
    const uint64_t h = SplitMix(options.seed ^ (static_cast<uint64_t>(p) * 0x9E37ULL));
    scene.points.color.row(p) << static_cast<uint8_t>(h), static_cast<uint8_t>(h >> 8),
        static_cast<uint8_t>(h >> 16);
  }
}

// The appearance-cluster prototypes, SIFT-normalised.
std::vector<float> MakePrototypes(const SyntheticSceneOptions& options, int num_threads) {
  const int C = options.num_appearance_clusters;
  std::vector<float> prototypes(static_cast<size_t>(C) * kDescriptorDim);
  ParallelFor(0, C, num_threads, [&](int64_t begin, int64_t end, int) {
    for (int64_t c = begin; c < end; ++c) {
      Rng rng(options.seed, kPrototypeStream + static_cast<uint64_t>(c));
      float* v = prototypes.data() + c * kDescriptorDim;
      // Sparse-ish positive entries with a heavy tail, like SIFT histograms.
      for (int k = 0; k < kDescriptorDim; ++k) {
        const double e = -std::log(std::max(rng.Uniform(), 1e-12));
        v[k] = static_cast<float>(std::pow(e, 1.4));
      }
      SiftNormalize(v);
    }
  });
  return prototypes;
}

// A point's descriptor: a random prototype plus point_noise (the first draws
// of the point's descriptor stream, so queries can replay them).
void DrawPointDescriptor(const SyntheticSceneOptions& options, const std::vector<float>& prototypes,
                         Rng* rng, float* point) {
  const int C = options.num_appearance_clusters;
  const float* proto = prototypes.data() + rng->Index(C) * kDescriptorDim;
  const float point_sigma = static_cast<float>(options.point_noise);
  for (int k = 0; k < kDescriptorDim; ++k) {
    point[k] = std::max(0.f, proto[k] + point_sigma * rng->FastNormal());
  }
  SiftNormalize(point);
}

// One observation of a point: its descriptor plus observation_noise, quantized.
void DrawObservationDescriptor(const SyntheticSceneOptions& options, const float* point, Rng* rng,
                               uint8_t* out) {
  float obs[kDescriptorDim];
  const float obs_sigma = static_cast<float>(options.observation_noise);
  for (int k = 0; k < kDescriptorDim; ++k) {
    obs[k] = std::max(0.f, point[k] + obs_sigma * rng->FastNormal());
  }
  SiftNormalize(obs);
  Quantize(obs, out);
}

// Descriptors: appearance-cluster prototypes, a noisy copy per point, a noisy
// copy of that per observation, SIFT-normalised and quantized.
void GenerateDescriptors(const SyntheticSceneOptions& options, int num_threads,
                         SceneTracks* tracks_out) {
  const int64_t P = options.num_points;
  const int64_t O = tracks_out->image_index.size();
  SceneTracks& tracks = *tracks_out;
  // ------------------------------------------------------------- descriptors
  const std::vector<float> prototypes = MakePrototypes(options, num_threads);
  tracks.descriptor.resize(O, kDescriptorDim);
  ParallelFor(0, P, num_threads, [&](int64_t begin, int64_t end, int) {
    float point[kDescriptorDim];
    for (int64_t p = begin; p < end; ++p) {
      Rng rng(options.seed, kDescriptorStream + static_cast<uint64_t>(p));
      DrawPointDescriptor(options, prototypes, &rng, point);
      for (int64_t o = tracks.offsets[p]; o < tracks.offsets[p + 1]; ++o) {
        DrawObservationDescriptor(options, point, &rng, tracks.descriptor.row(o).data());
      }
    }
  });
}

}  // namespace

void SyntheticQueryOptions::Check() const {
  auto fail = [](const std::string& field, const std::string& what) {
    throw std::invalid_argument("SyntheticQueryOptions." + field + " " + what);
  };
  if (num_queries < 0) fail("num_queries", "must be >= 0");
  if (query_arc < 0) fail("query_arc", "must be >= 0");
  if (visibility_window < 1) fail("visibility_window", "must be >= 1");
  if (min_features < 1) fail("min_features", "must be >= 1");
  if (max_features < min_features) fail("max_features", "must be >= min_features");
  if (!(clutter_fraction >= 0 && clutter_fraction <= 1))
    fail("clutter_fraction", "must be in [0, 1]");
  if (camera_source != "exif" && camera_source != "known" && camera_source != "guessed")
    fail("camera_source", "must be known, exif or guessed, got '" + camera_source + "'");
}

namespace {

// Ring distance between image positions i and j of a ring of n.
int RingDistance(int i, int j, int n) {
  const int d = std::abs(i - j) % n;
  return std::min(d, n - d);
}

}  // namespace

SyntheticQueries GenerateSyntheticQueries(const Scene& scene,
                                          const SyntheticSceneOptions& scene_options,
                                          const SyntheticQueryOptions& options) {
  scene_options.Check();
  options.Check();
  const int I = scene_options.num_images;
  if (scene.images.size() != I || scene.points.size() != scene_options.num_points)
    throw std::invalid_argument("GenerateSyntheticQueries: the scene has " +
                                std::to_string(scene.images.size()) + " images and " +
                                std::to_string(scene.points.size()) +
                                " points, not those of its SyntheticSceneOptions");
  if (2 * (options.query_arc + options.visibility_window) + 1 > I)
    throw std::invalid_argument("SyntheticQueryOptions.query_arc + visibility_window (" +
                                std::to_string(options.query_arc + options.visibility_window) +
                                ") do not fit in half the ring of " + std::to_string(I) +
                                " images");
  const int Q = options.num_queries;
  const int centre_image = I / 2;
  const SceneTracks& tracks = scene.tracks;
  const int64_t P = scene.points.size();
  const int num_threads = static_cast<int>(
      std::max<int64_t>(1, std::min<int64_t>(ResolveNumThreads(options.threads), std::max(Q, 1))));

  // Observations of the images near the queries (a ring arc), as (image, point).
  std::vector<std::pair<int32_t, int32_t>> near;
  const int reach = options.query_arc + options.visibility_window + 1;
  for (int64_t p = 0; p < P; ++p) {
    for (int64_t o = tracks.offsets[p]; o < tracks.offsets[p + 1]; ++o) {
      const int32_t i = tracks.image_index[o];
      if (RingDistance(i, centre_image, I) <= reach) near.emplace_back(i, static_cast<int32_t>(p));
    }
  }
  std::sort(near.begin(), near.end());

  const std::vector<float> prototypes = MakePrototypes(scene_options, num_threads);
  struct PerQuery {
    Camera camera;
    std::vector<int64_t> visible;
    int64_t candidates = 0;
    RowMatrix<float, 2> keypoint;
    DescriptorMatrix descriptor;
  };
  std::vector<PerQuery> per_query(Q);
  ParallelFor(0, Q, num_threads, [&](int64_t begin, int64_t end, int) {
    std::vector<std::pair<int32_t, int32_t>> window_points;  // (point, observations)
    for (int64_t q = begin; q < end; ++q) {
      PerQuery& out = per_query[q];
      Rng rng(scene_options.seed ^ SplitMix(options.seed), kQueryCameraStream + q);
      const double position = centre_image + rng.Uniform(-options.query_arc, options.query_arc);
      out.camera = DrawRingCamera(scene_options, position, 0.0, &rng);
      const int anchor = static_cast<int>(std::lround(position));
      const int num_features =
          options.min_features +
          static_cast<int>(rng.Index(options.max_features - options.min_features + 1));
      // Candidates: points observed twice or more within the window, projecting into the query.
      window_points.clear();
      const auto lo = std::lower_bound(
          near.begin(), near.end(),
          std::make_pair(static_cast<int32_t>(anchor - options.visibility_window), int32_t{-1}));
      for (auto it = lo; it != near.end() && it->first <= anchor + options.visibility_window; ++it)
        window_points.emplace_back(it->second, 1);
      std::sort(window_points.begin(), window_points.end());
      std::vector<std::pair<double, int64_t>> keyed;  // Efraimidis-Spirakis keys
      std::vector<Eigen::Vector2d> projection;
      for (size_t a = 0; a < window_points.size();) {
        size_t b = a;
        while (b < window_points.size() && window_points[b].first == window_points[a].first) ++b;
        const int32_t p = window_points[a].first;
        const int count = static_cast<int>(b - a);
        a = b;
        if (count < 2) continue;
        Eigen::Vector2d uv;
        if (!Project(out.camera, scene.points.xyz.row(p).transpose(), &uv)) continue;
        const double u = std::max(rng.Uniform(), 1e-300);
        keyed.emplace_back(std::log(u) / count, p);
      }
      out.candidates = static_cast<int64_t>(keyed.size());
      const int64_t wanted = std::llround(num_features * (1.0 - options.clutter_fraction));
      const int64_t take = std::min<int64_t>(wanted, static_cast<int64_t>(keyed.size()));
      std::partial_sort(keyed.begin(), keyed.begin() + take, keyed.end(),
                        [](const auto& x, const auto& y) {
                          return x.first > y.first || (x.first == y.first && x.second < y.second);
                        });
      for (int64_t k = 0; k < take; ++k) out.visible.push_back(keyed[k].second);
      std::sort(out.visible.begin(), out.visible.end());
      // Features: visible points then clutter, shuffled.
      out.keypoint.resize(num_features, 2);
      out.descriptor.resize(num_features, kDescriptorDim);
      std::vector<int32_t> order(num_features);
      std::iota(order.begin(), order.end(), 0);
      for (int k = num_features - 1; k > 0; --k) std::swap(order[k], order[rng.Index(k + 1)]);
      float point[kDescriptorDim];
      for (int k = 0; k < num_features; ++k) {
        const int row = order[k];
        if (k < take) {
          const int64_t p = out.visible[k];
          Rng point_rng(scene_options.seed, kDescriptorStream + static_cast<uint64_t>(p));
          DrawPointDescriptor(scene_options, prototypes, &point_rng, point);
          Eigen::Vector2d uv;
          Project(out.camera, scene.points.xyz.row(p).transpose(), &uv);
          uv.x() += scene_options.keypoint_noise * rng.Normal();
          uv.y() += scene_options.keypoint_noise * rng.Normal();
          out.keypoint(row, 0) =
              static_cast<float>(std::clamp<double>(uv.x(), 0, out.camera.width));
          out.keypoint(row, 1) =
              static_cast<float>(std::clamp<double>(uv.y(), 0, out.camera.height));
        } else {
          DrawPointDescriptor(scene_options, prototypes, &rng, point);
          out.keypoint(row, 0) = static_cast<float>(rng.Uniform(0, out.camera.width));
          out.keypoint(row, 1) = static_cast<float>(rng.Uniform(0, out.camera.height));
        }
        DrawObservationDescriptor(scene_options, point, &rng, out.descriptor.row(row).data());
      }
    }
  });

  SyntheticQueries result;
  QuerySet& set = result.queries;
  SceneImages& truth = result.ground_truth;
  set.scene = scene.name;
  set.camera_params.setConstant(Q, kMaxCameraParams, std::numeric_limits<double>::quiet_NaN());
  truth.qvec.resize(Q, 4);
  truth.tvec.resize(Q, 3);
  set.feature_offsets.assign(1, 0);
  result.visible_offsets.assign(1, 0);
  int64_t F = 0;
  for (const PerQuery& pq : per_query) F += pq.keypoint.rows();
  set.keypoint.resize(F, 2);
  set.descriptor.resize(F, kDescriptorDim);
  set.scale.assign(F, 0.f);
  set.orientation.assign(F, 0.f);
  for (int q = 0; q < Q; ++q) {
    PerQuery& pq = per_query[q];
    char name[64];
    std::snprintf(name, sizeof(name), "synthetic/query_%04d.jpg", q);
    set.name.push_back(name);
    set.width.push_back(pq.camera.width);
    set.height.push_back(pq.camera.height);
    set.camera_model.push_back("SIMPLE_PINHOLE");
    set.camera_params(q, 0) = pq.camera.f;
    set.camera_params(q, 1) = pq.camera.cx;
    set.camera_params(q, 2) = pq.camera.cy;
    set.camera_num_params.push_back(3);
    set.camera_source.push_back(options.camera_source);
    const int64_t begin = set.feature_offsets.back(), n = pq.keypoint.rows();
    set.keypoint.middleRows(begin, n) = pq.keypoint;
    set.descriptor.middleRows(begin, n) = pq.descriptor;
    set.feature_offsets.push_back(begin + n);
    const Eigen::Quaterniond rotation(pq.camera.R);
    truth.name.push_back(name);
    truth.camera_index.push_back(q);
    truth.qvec.row(q) << rotation.w(), rotation.x(), rotation.y(), rotation.z();
    truth.tvec.row(q) = pq.camera.t.transpose();
    truth.image_id.push_back(q + 1);
    result.visible_point.insert(result.visible_point.end(), pq.visible.begin(), pq.visible.end());
    result.visible_offsets.push_back(static_cast<int64_t>(result.visible_point.size()));
    result.num_candidates.push_back(pq.candidates);
    pq.keypoint.resize(0, 2);  // release as we go
    pq.descriptor.resize(0, kDescriptorDim);
  }
  return result;
}

namespace {

// Images of the arc, as a flag per image.
std::vector<char> ArcImages(int num_images, int centre_image, int half_width) {
  std::vector<char> in(num_images, 0);
  for (int i = 0; i < num_images; ++i)
    in[i] = RingDistance(i, centre_image, num_images) <= half_width;
  return in;
}

}  // namespace

int64_t CountSyntheticSceneArcPoints(const Scene& scene, int centre_image, int half_width,
                                     int min_track_length) {
  const std::vector<char> in =
      ArcImages(static_cast<int>(scene.images.size()), centre_image, half_width);
  const SceneTracks& tracks = scene.tracks;
  int64_t count = 0;
  for (int64_t p = 0; p < tracks.num_points(); ++p) {
    int n = 0;
    for (int64_t o = tracks.offsets[p]; o < tracks.offsets[p + 1]; ++o)
      n += in[tracks.image_index[o]];
    count += n >= min_track_length;
  }
  return count;
}

Scene SyntheticSceneArc(const Scene& scene, int centre_image, int half_width,
                        int min_track_length) {
  const int I = static_cast<int>(scene.images.size());
  if (centre_image < 0 || centre_image >= I || half_width < 0 || min_track_length < 1)
    throw std::invalid_argument("SyntheticSceneArc: centre_image " + std::to_string(centre_image) +
                                " must be an image, half_width >= 0 and min_track_length >= 1");
  const std::vector<char> in = ArcImages(I, centre_image, half_width);
  std::vector<int32_t> new_image(I, -1);
  Scene out;
  out.name = scene.name;
  std::vector<int> kept_images;
  for (int i = 0; i < I; ++i) {
    if (!in[i]) continue;
    new_image[i] = static_cast<int32_t>(kept_images.size());
    kept_images.push_back(i);
  }
  const int J = static_cast<int>(kept_images.size());
  // Images and their cameras (one camera per image in synthetic scenes, but
  // any camera table is carried over by the images that use it).
  std::vector<int32_t> new_camera(scene.cameras.size(), -1);
  SceneCameras& cameras = out.cameras;
  SceneImages& images = out.images;
  images.qvec.resize(J, 4);
  images.tvec.resize(J, 3);
  std::vector<int> kept_cameras;
  for (int j = 0; j < J; ++j) {
    const int i = kept_images[j];
    const int c = scene.images.camera_index[i];
    if (new_camera[c] < 0) {
      new_camera[c] = static_cast<int32_t>(kept_cameras.size());
      kept_cameras.push_back(c);
    }
    images.name.push_back(scene.images.name[i]);
    images.camera_index.push_back(new_camera[c]);
    images.qvec.row(j) = scene.images.qvec.row(i);
    images.tvec.row(j) = scene.images.tvec.row(i);
    images.image_id.push_back(scene.images.image_id[i]);
  }
  const int C = static_cast<int>(kept_cameras.size());
  cameras.params.resize(C, kMaxCameraParams);
  for (int k = 0; k < C; ++k) {
    const int c = kept_cameras[k];
    cameras.model.push_back(scene.cameras.model[c]);
    cameras.width.push_back(scene.cameras.width[c]);
    cameras.height.push_back(scene.cameras.height[c]);
    cameras.params.row(k) = scene.cameras.params.row(c);
    cameras.num_params.push_back(scene.cameras.num_params[c]);
  }
  // Points with enough observations in the arc, tracks cut to it.
  const SceneTracks& tracks = scene.tracks;
  std::vector<int64_t> kept_points;
  int64_t O = 0;
  for (int64_t p = 0; p < tracks.num_points(); ++p) {
    int n = 0;
    for (int64_t o = tracks.offsets[p]; o < tracks.offsets[p + 1]; ++o)
      n += in[tracks.image_index[o]];
    if (n >= min_track_length) {
      kept_points.push_back(p);
      O += n;
    }
  }
  const int64_t P = static_cast<int64_t>(kept_points.size());
  const bool with_descriptors = tracks.descriptor.rows() == tracks.num_observations();
  SceneTracks& t = out.tracks;
  t.offsets.reserve(P + 1);
  t.offsets.assign(1, 0);
  t.image_index.reserve(O);
  t.point2D_index.reserve(O);
  t.keypoint.resize(O, 2);
  if (with_descriptors) t.descriptor.resize(O, kDescriptorDim);
  out.points.xyz.resize(P, 3);
  out.points.color.resize(P, 3);
  out.points.error.reserve(P);
  out.points.point3D_id.reserve(P);
  int64_t row = 0;
  for (int64_t k = 0; k < P; ++k) {
    const int64_t p = kept_points[k];
    for (int64_t o = tracks.offsets[p]; o < tracks.offsets[p + 1]; ++o) {
      const int32_t i = tracks.image_index[o];
      if (!in[i]) continue;
      t.image_index.push_back(new_image[i]);
      t.point2D_index.push_back(tracks.point2D_index[o]);
      t.keypoint.row(row) = tracks.keypoint.row(o);
      if (with_descriptors) t.descriptor.row(row) = tracks.descriptor.row(o);
      ++row;
    }
    t.offsets.push_back(row);
    out.points.xyz.row(k) = scene.points.xyz.row(p);
    out.points.color.row(k) = scene.points.color.row(p);
    out.points.error.push_back(scene.points.error[p]);
    out.points.point3D_id.push_back(scene.points.point3D_id[p]);
  }
  return out;
}

Scene GenerateSyntheticScene(const SyntheticSceneOptions& options, const Progress& progress) {
  options.Check();
  const int I = options.num_images;
  const int64_t P = options.num_points;
  const int max_len = std::min(options.max_track_length, I);
  Scene scene;
  scene.name = options.name;
  const std::vector<Camera> cameras = MakeCameras(options, &scene);
  const TrackLengthSampler sample_length(options, max_len);
  const int num_threads = static_cast<int>(
      std::max<int64_t>(1, std::min<int64_t>(ResolveNumThreads(options.threads), P)));
  std::vector<Chunk> chunks = PlacePoints(options, cameras, sample_length, num_threads);
  AssembleTracks(options, &chunks, &scene);
  const int64_t O = static_cast<int64_t>(scene.tracks.image_index.size());
  Report(progress, "geometry: " + std::to_string(P) + " points, " + std::to_string(I) +
                       " images, " + std::to_string(O) +
                       " observations (track-length "
                       "exponent " +
                       std::to_string(sample_length.alpha()) + ")");
  GenerateDescriptors(options, num_threads, &scene.tracks);
  Report(progress, "descriptors: " + std::to_string(O) + " x 128 from " +
                       std::to_string(options.num_appearance_clusters) + " appearance clusters");
  return scene;
}

}  // namespace hybridmap
