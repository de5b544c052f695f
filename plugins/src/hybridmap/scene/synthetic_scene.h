// Synthetic SfM scenes with known ground truth, shared by tests and
// benchmarks (the problem generator of STYLE.md, cf. COLMAP scene/synthetic.h).
//
// Geometry: `num_images` cameras on a ring (radius ~`ring_radius`) looking
// inwards with jitter, one SIMPLE_PINHOLE camera per image with a size drawn
// from typical photo sizes (landscape and portrait). Each 3D point is created
// by back-projecting a random pixel of a random "seed" image at a random
// depth, so it is visible there; further observations come from nearby ring
// images into which it projects (positive depth, inside the image). Track
// lengths follow a truncated discrete power law P(L) ~ L^-alpha on
// [min_track_length, max_track_length] with alpha solved for
// `mean_track_length` (long tail: most points seen 2-3 times, a few hundred
// times); visibility can shorten a track, never below min_track_length.
// Keypoints are the exact projections plus Gaussian noise (`keypoint_noise`
// pixels), clamped to the image; points/error is the mean noise length.
//
// Descriptors (SIFT-like uint8 x 128, L2 norm ~512, entries clipped at 0.2 of
// the norm as SIFT does): `num_appearance_clusters` prototypes; each point's
// descriptor is its prototype plus `point_noise`; each observation is its
// point's descriptor plus `observation_noise` (per-entry standard deviations
// on the 512-norm scale). The defaults give L2 distances of ~160 between two
// observations of a point and ~510 between unrelated points, close to real
// SIFT matches / random pairs.
//
// Everything is drawn from per-point random streams derived from `seed`, so
// the scene is identical for any `threads`.
#pragma once

#include <cstdint>
#include <string>

#include "hybridmap/scene/queries_io.h"
#include "hybridmap/scene/scene.h"
#include "hybridmap/util/progress.h"

namespace hybridmap {

struct SyntheticSceneOptions {
  // Defaults are Dubrovnik-sized (Li et al. ECCV 2010: 6,044 database images,
  // 1,886,884 points, 9,606,317 observations, mean track length 5.09).
  int64_t num_points = 1886884;
  int num_images = 6044;
  double mean_track_length = 5.09;
  int min_track_length = 2;
  // Capped at num_images.
  int max_track_length = 400;
  // Appearance prototypes that point descriptors are clustered around.
  int num_appearance_clusters = 20000;
  // Std. dev. per descriptor entry (512-norm scale) of a point around its
  // prototype, and of an observation around its point.
  double point_noise = 14.0;
  double observation_noise = 12.0;
  // Std. dev. of the keypoint noise, pixels.
  double keypoint_noise = 0.5;
  // Ring radius (scene units, ~metres) and depth range of points in the
  // seed image.
  double ring_radius = 100.0;
  double min_depth = 5.0;
  double max_depth = 80.0;
  std::string name = "synthetic";
  uint64_t seed = 0;
  // Worker threads; <= 0 means all hardware threads.
  int threads = 1;

  // A small scene for tests (same distributions).
  static SyntheticSceneOptions Small(int64_t num_points = 2000, int num_images = 30);

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

Scene GenerateSyntheticScene(const SyntheticSceneOptions& options, const Progress& progress = {});

// Exponent alpha of the truncated power law with the requested mean.
double SolveTrackLengthExponent(double mean, int min_length, int max_length);

// Query images of a synthetic scene (the held-out query cameras of the
// localization benchmark, tests/benchmarks/bench_localization_scale.py).
//
// Cameras: drawn like the ring images (same photo sizes, focal, inward view
// with jitter) at ring positions uniform in centre_image +- query_arc image
// steps, where centre_image = num_images / 2; they are not in the scene.
// Ground truth: their exact poses and SIMPLE_PINHOLE intrinsics.
//
// Visible points: a query is one more camera of the ring, so it can see a
// point that projects into it (positive depth, inside the image) and that is
// observed by at least two ring images within +- visibility_window image
// steps of the query's ring position (tracks are made of neighbouring ring
// images, see above). Of these candidates it observes
// round(F * (1 - clutter_fraction)) (F: its feature count, uniform in
// [min_features, max_features]), drawn without replacement with
// probability proportional to the point's observations in that window (a
// point seen by more nearby cameras is more likely seen by this one); if
// there are fewer candidates, all are observed and clutter fills the rest.
// Their keypoints are the exact projections plus keypoint_noise; their
// descriptors are the point's descriptor (replayed from the scene's
// descriptor stream, so the scene must come from `scene_options`) plus
// observation_noise: the same noise model as the map's observations.
//
// Clutter: features that match nothing (no 3D point of the scene): the
// descriptor of a new point of a random appearance cluster of the scene
// (prototype + point_noise + observation_noise, as an untriangulated feature
// on the same kinds of texture), at a uniform random pixel. Default
// clutter_fraction 0.6, within the 50-70% of features of a real query
// that have no 3D point in the map (sky, vegetation, people, parts never
// reconstructed); the default 2,000-4,000 features per query then hold
// 800-1,600 visible points, as many as a ring image's ~1,590 observations.
//
// Features are shuffled per query, so visible and clutter features are
// interleaved. Random streams are per query, from scene_options.seed and
// `seed`.
struct SyntheticQueryOptions {
  int num_queries = 100;
  // Half-width, in ring image steps, of the arc around num_images / 2 where
  // query cameras are placed.
  int query_arc = 8;
  // Ring images within +- this many steps of a query's position whose
  // observations make a point visible to it.
  int visibility_window = 8;
  int min_features = 2000;
  int max_features = 4000;
  // Share of a query's features that match no scene point.
  double clutter_fraction = 0.6;
  // camera_source of the queries: "exif" (focal known, P3P) or "guessed".
  std::string camera_source = "exif";
  uint64_t seed = 0;
  // Worker threads; <= 0 means all hardware threads.
  int threads = 1;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

struct SyntheticQueries {
  QuerySet queries;
  // Ground-truth cam_from_world of each query (qvec w, x, y, z; tvec); the
  // name, camera and image_id columns are filled too (camera_index = query).
  SceneImages ground_truth;
  // Per query (CSR over queries): the scene rows of the points it observes.
  std::vector<int64_t> visible_offsets;  // [Q + 1]
  std::vector<int64_t> visible_point;
  // Candidates (visible points before sampling) per query.
  std::vector<int64_t> num_candidates;
};

// Queries of `scene`, which GenerateSyntheticScene(scene_options) made.
// Throws std::invalid_argument for bad options or a scene that does not match
// scene_options (sizes), and if query arc + visibility window exceed the ring.
SyntheticQueries GenerateSyntheticQueries(const Scene& scene,
                                          const SyntheticSceneOptions& scene_options,
                                          const SyntheticQueryOptions& options);

// The part of a synthetic scene seen from an arc of the ring: the images
// within +- half_width steps of ring image `centre_image` (all images if
// 2 * half_width + 1 >= num_images), and every point with at least
// min_track_length observations in them, its track cut to those images.
// Smaller arcs give nested subsets (a point of an arc is in every wider arc),
// and an arc containing every query's visibility window contains every point
// the queries see (SyntheticQueries::visible_point), so one query set serves
// maps of any size. Point rows follow the scene order; point3D_id is kept, so
// a point's scene row is point3D_id - 1. Descriptors and keypoints are copied.
Scene SyntheticSceneArc(const Scene& scene, int centre_image, int half_width,
                        int min_track_length = 2);

// Points SyntheticSceneArc would keep, without building it.
int64_t CountSyntheticSceneArcPoints(const Scene& scene, int centre_image, int half_width,
                                     int min_track_length = 2);

}  // namespace hybridmap
