// Problem generator with known ground truth for the pose solvers, RANSAC and
// the benchmarks: a random camera looking at random points in front of it.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <random>
#include <vector>

#include "hybridmap/estimators/absolute_pose.h"
#include "hybridmap/solvers/camera_pose.h"

namespace hybridmap {
namespace testing {

struct SyntheticPoseProblem {
  CameraPose cam_from_world;  // ground truth
  double focal = 1.0;         // ground-truth focal (normalised units or pixels)
  std::vector<Eigen::Vector3d> points3D;
  std::vector<Eigen::Vector2d> points2D;  // focal * (x / z, y / z) (+ noise)
  std::vector<Eigen::Vector3d> bearings;  // unit (x / z, y / z, 1), noise-free
};

inline Eigen::Matrix3d RandomRotation(std::mt19937* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(*rng), n(*rng), n(*rng), n(*rng));
  return q.normalized().toRotationMatrix();
}

// Points at depth [min_depth, max_depth] inside a field of view of
// +-half_fov (tangent) in both axes; the world frame is a random rigid motion.
inline SyntheticPoseProblem MakePoseProblem(int num_points, std::mt19937* rng, double focal = 1.0,
                                            double noise = 0.0, double half_fov_tan = 0.6,
                                            double min_depth = 2.0, double max_depth = 10.0,
                                            bool planar = false) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> ud(min_depth, max_depth);
  std::normal_distribution<double> nz(0.0, noise > 0.0 ? noise : 1.0);
  SyntheticPoseProblem p;
  p.focal = focal;
  p.cam_from_world.rotation = RandomRotation(rng);
  p.cam_from_world.translation = Eigen::Vector3d(u(*rng), u(*rng), u(*rng)) * 2.0;
  const Eigen::Matrix3d R = p.cam_from_world.rotation;
  const Eigen::Vector3d t = p.cam_from_world.translation;
  // For planar scenes: the plane z_cam = 0.5 * x_cam + 5.
  for (int i = 0; i < num_points; ++i) {
    Eigen::Vector3d x_cam;
    const double z = planar ? 0.0 : ud(*rng);
    const double px = u(*rng) * half_fov_tan, py = u(*rng) * half_fov_tan;
    if (planar) {
      // Ray (px, py, 1) intersected with z = 0.5 * x + 5.
      const double depth = 5.0 / (1.0 - 0.5 * px);
      x_cam = Eigen::Vector3d(px, py, 1.0) * depth;
    } else {
      x_cam = Eigen::Vector3d(px, py, 1.0) * z;
    }
    p.points3D.push_back(R.transpose() * (x_cam - t));
    p.bearings.push_back(x_cam.normalized());
    Eigen::Vector2d x = focal * x_cam.head<2>() / x_cam.z();
    if (noise > 0.0) x += Eigen::Vector2d(nz(*rng), nz(*rng));
    p.points2D.push_back(x);
  }
  return p;
}

// Hybrid matching problem: `num_unique` unique matches with inlier ratio
// `inlier_ratio`, and `num_multi_features` further query features with
// `ambiguity` multi-matches each, one of them correct for a fraction
// `multi_inlier_ratio` of those features (the others all wrong). Pixels of a
// PINHOLE camera `focal` x 640x480 with principal point (320, 240).
// Co-visibility: inlier points are seen by images [0, 4), outliers by two
// random images in [4, 200).
struct SyntheticHybridProblem {
  CameraPose cam_from_world;
  double focal = 800.0;
  HybridMatches matches;
  std::vector<char> is_inlier;  // per datum, ground truth
  size_t num_inlier_features = 0;
};

inline SyntheticHybridProblem MakeHybridProblem(std::mt19937* rng, int num_unique = 100,
                                                double inlier_ratio = 0.2,
                                                int num_multi_features = 100, int ambiguity = 5,
                                                double multi_inlier_ratio = 0.5,
                                                double focal = 800.0, double noise_px = 0.5) {
  SyntheticHybridProblem out;
  out.focal = focal;
  const Eigen::Vector2d pp(320.0, 240.0);
  auto problem = MakePoseProblem(num_unique + num_multi_features, rng, 1.0, 0.0, 0.35, 2.0, 10.0);
  out.cam_from_world = problem.cam_from_world;
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::uniform_real_distribution<double> ux(0.0, 640.0), uy(0.0, 480.0);
  std::normal_distribution<double> noise(0.0, noise_px);
  std::uniform_int_distribution<int> img(4, 199), img_in(0, 3);
  // Random wrong 3D point: another point of the scene, jittered.
  std::uniform_int_distribution<size_t> any(0, problem.points3D.size() - 1);
  auto wrong_point = [&]() {
    return Eigen::Vector3d(problem.points3D[any(*rng)] +
                           Eigen::Vector3d(u01(*rng), u01(*rng), u01(*rng)) * 3.0);
  };
  HybridMatches& m = out.matches;
  m.covis_offsets.push_back(0);
  const int num_in = static_cast<int>(std::round(inlier_ratio * num_unique));
  for (int i = 0; i < num_unique; ++i) {
    const bool inlier = i < num_in;
    const Eigen::Vector2d px =
        focal * problem.points2D[i] + pp + Eigen::Vector2d(noise(*rng), noise(*rng));
    m.points2D.push_back(inlier ? px : Eigen::Vector2d(ux(*rng), uy(*rng)));
    m.points3D.push_back(inlier ? problem.points3D[i] : wrong_point());
    m.feature_index.push_back(i);
    out.is_inlier.push_back(inlier);
    std::vector<int32_t> images;
    images.push_back(inlier ? img_in(*rng) : img(*rng));
    images.push_back(inlier ? img_in(*rng) : img(*rng));
    std::sort(images.begin(), images.end());
    images.erase(std::unique(images.begin(), images.end()), images.end());
    for (int32_t im : images) m.covis_images.push_back(im);
    m.covis_offsets.push_back(static_cast<int64_t>(m.covis_images.size()));
  }
  m.num_unique = num_unique;
  out.num_inlier_features = num_in;
  for (int j = 0; j < num_multi_features; ++j) {
    const int k = num_unique + j;
    const bool has_correct = u01(*rng) < multi_inlier_ratio;
    const Eigen::Vector2d px =
        focal * problem.points2D[k] + pp + Eigen::Vector2d(noise(*rng), noise(*rng));
    const int correct_slot = has_correct ? static_cast<int>(u01(*rng) * ambiguity) % ambiguity : -1;
    for (int a = 0; a < ambiguity; ++a) {
      const bool inlier = a == correct_slot;
      m.points2D.push_back(has_correct ? px : Eigen::Vector2d(ux(*rng), uy(*rng)));
      m.points3D.push_back(inlier ? problem.points3D[k] : wrong_point());
      m.feature_index.push_back(k);
      out.is_inlier.push_back(inlier);
    }
    if (has_correct) ++out.num_inlier_features;
  }
  // Shuffle the unique block so inliers are not first (keeps CSR aligned).
  std::vector<size_t> perm(num_unique);
  for (int i = 0; i < num_unique; ++i) perm[i] = i;
  std::shuffle(perm.begin(), perm.end(), *rng);
  HybridMatches s = m;
  std::vector<char> inl = out.is_inlier;
  s.covis_offsets = {0};
  s.covis_images.clear();
  for (int i = 0; i < num_unique; ++i) {
    const size_t p = perm[i];
    s.points2D[i] = m.points2D[p];
    s.points3D[i] = m.points3D[p];
    s.feature_index[i] = m.feature_index[p];
    inl[i] = out.is_inlier[p];
    for (int64_t o = m.covis_offsets[p]; o < m.covis_offsets[p + 1]; ++o)
      s.covis_images.push_back(m.covis_images[o]);
    s.covis_offsets.push_back(static_cast<int64_t>(s.covis_images.size()));
  }
  out.matches = s;
  out.is_inlier = inl;
  return out;
}

// Realistic co-visibility (issue #13): the query looks at a region of the
// model seen by the database images [0, num_near_images); a unique match is
// correct with probability `inlier_ratio` (exactly round(ratio * n) are),
// its point observed by 2-4 of the near images. Wrong matches are of two
// kinds, as VPS produces them: a fraction `near_outlier_fraction` goes to
// other points of the same region (seen by the same near images, so they
// share images with the inliers and pass the co-visibility test), the rest to
// points anywhere in the model (seen by 2-4 of all `num_images` images).
// Wrong matches keep a real keypoint position (uniform in the image) and a
// real scene point: the near ones in front of the camera at the same depths,
// the far ones in a 40-unit box around the scene. No multi-matches.
struct RealisticProblemOptions {
  int num_matches = 200;
  double inlier_ratio = 0.1;
  double noise_px = 1.0;
  double focal = 800.0;  // PINHOLE 640x480, principal point (320, 240)
  int num_images = 60;
  int num_near_images = 8;
  double near_outlier_fraction = 0.5;
};

inline SyntheticHybridProblem MakeRealisticProblem(std::mt19937* rng,
                                                   const RealisticProblemOptions& o) {
  SyntheticHybridProblem out;
  out.focal = o.focal;
  const Eigen::Vector2d pp(320.0, 240.0);
  const int n = o.num_matches;
  // Points inside the image: |x / z| < 0.38, |y / z| < 0.28 at focal 800.
  auto problem = MakePoseProblem(2 * n, rng, 1.0, 0.0, 0.28, 2.0, 10.0);
  out.cam_from_world = problem.cam_from_world;
  std::uniform_real_distribution<double> u01(0.0, 1.0), ux(0.0, 640.0), uy(0.0, 480.0),
      ubox(-20.0, 20.0);
  std::normal_distribution<double> noise(0.0, o.noise_px);
  std::uniform_int_distribution<int> near(0, o.num_near_images - 1), any(0, o.num_images - 1),
      count(2, 4);
  const Eigen::Vector3d center = problem.cam_from_world.Center();
  const int num_in = static_cast<int>(std::round(o.inlier_ratio * n));
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), *rng);
  HybridMatches& m = out.matches;
  m.covis_offsets.push_back(0);
  for (int j = 0; j < n; ++j) {
    const int i = order[j];
    const bool inlier = i < num_in;
    const bool near_point = inlier || u01(*rng) < o.near_outlier_fraction;
    if (inlier) {
      m.points2D.push_back(o.focal * problem.points2D[i] + pp +
                           Eigen::Vector2d(noise(*rng), noise(*rng)));
      m.points3D.push_back(problem.points3D[i]);
    } else {
      m.points2D.push_back(Eigen::Vector2d(ux(*rng), uy(*rng)));
      // Another point of the region (index n + i: never an inlier's), or anywhere.
      m.points3D.push_back(
          near_point
              ? problem.points3D[n + i]
              : Eigen::Vector3d(center + Eigen::Vector3d(ubox(*rng), ubox(*rng), ubox(*rng))));
    }
    m.feature_index.push_back(j);
    out.is_inlier.push_back(inlier);
    std::vector<int32_t> images;
    for (int k = count(*rng); k > 0; --k) images.push_back(near_point ? near(*rng) : any(*rng));
    std::sort(images.begin(), images.end());
    images.erase(std::unique(images.begin(), images.end()), images.end());
    m.covis_images.insert(m.covis_images.end(), images.begin(), images.end());
    m.covis_offsets.push_back(static_cast<int64_t>(m.covis_images.size()));
  }
  m.num_unique = n;
  out.num_inlier_features = num_in;
  return out;
}

inline QueryCamera MakePinhole(double focal) {
  QueryCamera c;
  c.model = "PINHOLE";
  c.width = 640;
  c.height = 480;
  c.params = {focal, focal, 320.0, 240.0};
  return c;
}

inline double PoseError(const CameraPose& a, const CameraPose& b) {
  return std::max(RotationErrorRad(a.rotation, b.rotation), (a.translation - b.translation).norm());
}

}  // namespace testing
}  // namespace hybridmap
