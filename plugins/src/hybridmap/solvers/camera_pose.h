// Pose types shared by the minimal solvers, the estimators and RANSAC.
//
// Conventions (see schemas/README.md): a pose is cam_from_world, i.e.
//   x_cam = rotation * x_world + translation.
// Solvers work in normalised image coordinates (pixels minus principal point,
// divided by the focal length) or on unit bearing vectors; estimators convert
// pixels to normalised coordinates before calling them.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace hybridmap {

// Rigid world-to-camera transform.
struct CameraPose {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  // cam_from_world R
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();   // cam_from_world t

  Eigen::Vector3d Transform(const Eigen::Vector3d& point_world) const {
    return rotation * point_world + translation;
  }
  // Camera centre in world coordinates: -R^T t.
  Eigen::Vector3d Center() const { return -rotation.transpose() * translation; }
  Eigen::Quaterniond Quaternion() const { return Eigen::Quaterniond(rotation).normalized(); }
};

// A pose together with a single (unknown) focal length, as estimated by P4Pf.
// `focal` is in the same units as the image points handed to the solver
// (normalised units when the estimator pre-scales pixels, pixels otherwise).
struct CameraPoseFocal {
  CameraPose cam_from_world;
  double focal = 1.0;
};

// Rotation error in radians between two rotations.
inline double RotationErrorRad(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::max(-1.0, std::min(1.0, ((a.transpose() * b).trace() - 1.0) / 2.0));
  return std::acos(c);
}

}  // namespace hybridmap
