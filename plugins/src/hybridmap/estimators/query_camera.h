// Query camera: a COLMAP camera model with parameters, mapping pixels to
// normalised image coordinates (and back) for the pose estimators.
// Supported models: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV
// (parameters in COLMAP order). Pixel convention: COLMAP's (centre of the
// top-left pixel at (0.5, 0.5)); the principal point is in the same frame.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace hybridmap {

struct QueryCamera {
  std::string model;           // COLMAP model name
  int width = 0, height = 0;   // pixels
  std::vector<double> params;  // COLMAP order, exactly NumParams(model) values

  // Number of parameters of a supported model, -1 if unsupported.
  static int NumParams(const std::string& model);
  // Throws std::invalid_argument naming the problem (unsupported model, wrong
  // parameter count, non-finite or non-positive focal, bad size).
  void Check() const;
  double MeanFocal() const;  // pixels
  Eigen::Vector2d PrincipalPoint() const;
  // Pixels -> normalised (undistorted) coordinates; distortion inverted by
  // Newton iterations.
  Eigen::Vector2d ImageToNormalized(const Eigen::Vector2d& pixel) const;
  // ImageToNormalized of n pixels with the model looked up once (per pixel,
  // the model name's comparisons took 0.7 ms for the ~12K matched features
  // of a DTU scan37 query).
  void ImagesToNormalized(const Eigen::Vector2d* pixels, size_t n,
                          Eigen::Vector2d* normalized) const;
  Eigen::Vector2d NormalizedToImage(const Eigen::Vector2d& normalized) const;
};

}  // namespace hybridmap
