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

}  // namespace hybridmap
