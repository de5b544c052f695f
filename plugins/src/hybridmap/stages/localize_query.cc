// In-memory localization of one query; see hybridmap/localization/localize_query.h.
#include "hybridmap/stages/localize_query.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "hybridmap/stages/localize_vocabulary.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {

std::shared_ptr<const LocalizationMap> ReadLocalizationMap(const std::string& map_path,
                                                           const std::string& vocabulary_path) {
  auto loaded = std::make_shared<LocalizationMap>();
  loaded->map_path = map_path;
  loaded->map = ReadMap(map_path);
  if (loaded->map.NumFullPoints() == 0)
    throw InputError("map '" + map_path +
                     "' has no full points (nothing to match query descriptors against)");
  loaded->vocabulary_path =
      vocabulary_path.empty() ? loaded->map.attributes.vocabulary_path : vocabulary_path;
  if (loaded->vocabulary_path.empty())
    throw InputError("map '" + map_path + "' names no vocabulary (vocabulary_path); pass one");
  loaded->vocabulary =
      ReadLocalizationVocabularyWithTree(loaded->vocabulary_path, loaded->map, map_path);
  return loaded;
}

QueryResult LocalizeQuery(const Localizer& localizer, const QueryFeatures& query, int64_t index) {
  if (index < 0)
    throw std::invalid_argument("query index must be >= 0, got " + std::to_string(index));
  if (query.keypoint.rows() != query.descriptor.rows())
    throw std::invalid_argument("keypoints (" + std::to_string(query.keypoint.rows()) +
                                ") and descriptors (" + std::to_string(query.descriptor.rows()) +
                                ") differ in number");
  const int num_params = static_cast<int>(query.camera.params.size());
  if (num_params > kMaxCameraParams)
    throw std::invalid_argument("camera has " + std::to_string(num_params) +
                                " parameters, at most " + std::to_string(kMaxCameraParams) +
                                " are supported");
  // A one-query set, seeded as row `index` of a queries.h5.
  const int64_t num_features = query.keypoint.rows();
  QuerySet set;
  set.scene = "query";
  set.name = {query.name};
  set.width = {query.camera.width};
  set.height = {query.camera.height};
  set.camera_model = {query.camera.model};
  set.camera_params.setConstant(1, kMaxCameraParams, std::numeric_limits<double>::quiet_NaN());
  for (int k = 0; k < num_params; ++k) set.camera_params(0, k) = query.camera.params[k];
  set.camera_num_params = {num_params};
  set.camera_source = {query.camera_source};
  set.feature_offsets = {0, num_features};
  set.keypoint = query.keypoint;
  set.scale.assign(num_features, 0.f);
  set.orientation.assign(num_features, 0.f);
  set.descriptor = query.descriptor;
  return localizer.Localize(set, 0, index);
}

}  // namespace hybridmap
