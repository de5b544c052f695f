// scene.h5 round trip and validation.
#include "hybridmap/scene/scene_io.h"

#include <gtest/gtest.h>

#include <cmath>

#include "hybridmap/scene/synthetic_scene.h"
#include "hybridmap/testing/test_util.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

using testing::ExpectThrowWith;
using testing::TempDir;

TEST(SceneIo, DescriptorReaderReadsAnyRowRange) {
  TempDir dir;
  const Scene scene = GenerateSyntheticScene(testing::TinySceneOptions(200, 8));
  const std::string path = dir.File("scene.h5");
  WriteScene(path, scene);
  {
    const SceneDescriptorReader reader(path);
    EXPECT_EQ(reader.path(), path);
    EXPECT_EQ(reader.scene_name(), scene.name);
    EXPECT_EQ(reader.offsets(), scene.tracks.offsets);
    EXPECT_EQ(reader.num_points(), scene.points.size());
    const int64_t O = scene.tracks.num_observations();
    EXPECT_EQ(reader.num_observations(), O);
    DescriptorMatrix rows;
    for (int64_t begin : {int64_t{0}, int64_t{1}, O / 2, O - 1}) {
      for (int64_t count : {int64_t{0}, int64_t{1}, O - begin}) {
        reader.Read(begin, count, &rows);
        EXPECT_TRUE(rows == scene.tracks.descriptor.middleRows(begin, count))
            << begin << " " << count;
      }
    }
    ExpectThrowWith<InputError>([&] { reader.Read(O - 1, 2, &rows); },
                                {path, "tracks/descriptor", "has " + std::to_string(O) + " rows"});
  }  // closes the file
  // The whole-file reader is the same reader.
  EXPECT_TRUE(ReadSceneDescriptors(path).descriptor == scene.tracks.descriptor);
  testing::DeleteObject(path, "tracks/descriptor");
  ExpectThrowWith<InputError>([&] { SceneDescriptorReader{path}; },
                              {path, "missing dataset 'tracks/descriptor'"});
}

TEST(SceneIo, RoundTripIsExact) {
  TempDir dir;
  const Scene scene = GenerateSyntheticScene(testing::TinySceneOptions(200, 8));
  const std::string path = dir.File("scene.h5");
  WriteScene(path, scene);
  const Scene back = ReadScene(path);
  EXPECT_EQ(back.name, scene.name);
  EXPECT_EQ(back.cameras.model, scene.cameras.model);
  EXPECT_EQ(back.cameras.width, scene.cameras.width);
  EXPECT_TRUE(back.cameras.params.leftCols(3) == scene.cameras.params.leftCols(3));
  EXPECT_TRUE(back.cameras.params.rightCols(9).array().isNaN().all());
  EXPECT_EQ(back.images.name, scene.images.name);
  EXPECT_EQ(back.images.qvec, scene.images.qvec);
  EXPECT_EQ(back.images.tvec, scene.images.tvec);
  EXPECT_EQ(back.points.xyz, scene.points.xyz);
  EXPECT_EQ(back.points.color, scene.points.color);
  EXPECT_EQ(back.tracks.offsets, scene.tracks.offsets);
  EXPECT_EQ(back.tracks.image_index, scene.tracks.image_index);
  EXPECT_EQ(back.tracks.point2D_index, scene.tracks.point2D_index);
  EXPECT_EQ(back.tracks.keypoint, scene.tracks.keypoint);
  EXPECT_EQ(back.tracks.descriptor, scene.tracks.descriptor);
  const Scene light = ReadScene(path, /*with_descriptors=*/false);
  EXPECT_EQ(light.tracks.descriptor.rows(), 0);
}

TEST(SceneIo, NaNPositionAndBadIndicesAreNamed) {
  TempDir dir;
  const Scene scene = GenerateSyntheticScene(testing::TinySceneOptions(50, 6));
  const std::string path = dir.File("scene.h5");
  WriteScene(path, scene);
  std::vector<double> xyz(scene.points.xyz.data(), scene.points.xyz.data() + 150);
  xyz[7] = std::nan("");
  testing::ReplaceDataset<double>(path, "points/xyz", {50, 3}, xyz);
  ExpectThrowWith<InputError>([&] { ReadScene(path); }, {path, "points/xyz", "non-finite"});
  WriteScene(path, scene);
  std::vector<int32_t> images = scene.tracks.image_index;
  images[3] = 1000;
  testing::ReplaceDataset<int32_t>(path, "tracks/image_index",
                                   {static_cast<int64_t>(images.size())}, images);
  ExpectThrowWith<InputError>([&] { ReadScene(path); }, {path, "tracks/image_index[3]"});
}

TEST(SceneIo, FailedWriteLeavesNothing) {
  TempDir dir;
  Scene scene = GenerateSyntheticScene(testing::TinySceneOptions(50, 6));
  scene.tracks.offsets.back() += 1;  // invalid
  EXPECT_THROW(WriteScene(dir.File("scene.h5"), scene), InputError);
  EXPECT_EQ(dir.NumEntries(), 0);
}

}  // namespace
}  // namespace hybridmap
