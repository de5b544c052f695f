// HDF5 layer: round trips, shape and value checks, bad files.
#include "hybridmap/io/hdf5.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "hybridmap/testing/test_util.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

using testing::ExpectThrowWith;
using testing::TempDir;

TEST(Hdf5, RoundTripAndShapeChecks) {
  TempDir dir;
  const std::string path = dir.File("x.h5");
  {
    h5::File f = h5::File::Create(path);
    const std::vector<int32_t> v = {1, 2, 3, 4, 5, 6};
    f.Write<int32_t>("a/b/m", {2, 3}, v.data());
    f.Write<double>("a/d", {0}, nullptr);
    f.WriteStrings("s", {"x", "éé", ""});
    f.WriteAttribute("format_version", int64_t{3});
    f.WriteAttribute("name", "hello");
    f.WriteAttribute("pi", 3.5);
    f.Close();
  }
  const h5::File f = h5::File::Open(path);
  std::vector<int64_t> shape;
  EXPECT_EQ(f.Read<int32_t>("a/b/m", {2, h5::kAny}, &shape),
            (std::vector<int32_t>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(shape, (std::vector<int64_t>{2, 3}));
  EXPECT_TRUE(f.Read<double>("a/d", {0}).empty());
  EXPECT_EQ(f.ReadStrings("s"), (std::vector<std::string>{"x", "éé", ""}));
  EXPECT_EQ(f.ReadIntAttribute("format_version"), 3);
  EXPECT_EQ(f.ReadStringAttribute("name"), "hello");
  EXPECT_EQ(f.ReadDoubleAttribute("pi"), 3.5);
  ExpectThrowWith<InputError>(
      [&] {
        f.Read<int32_t>("a/b/m", {3, 2});
      },
      {path, "a/b/m", "[2, 3]", "expected [3, 2]"});
  ExpectThrowWith<InputError>(
      [&] {
        f.Read<int64_t>("a/b/m", {2, 3});
      },
      {"dtype int32", "expected int64"});
  ExpectThrowWith<InputError>(
      [&] {
        f.Read<int32_t>("a/c/m", {2, 3});
      },
      {path, "missing group 'a/c'"});
  ExpectThrowWith<InputError>(
      [&] {
        f.Read<int32_t>("a/b/q", {2, 3});
      },
      {path, "missing dataset 'a/b/q'"});
  ExpectThrowWith<InputError>([&] { f.RequireFormatVersion(1); },
                              {path, "format_version 3", "expected 1"});
  ExpectThrowWith<InputError>([&] { f.ReadIntAttribute("nope"); }, {path, "nope"});
  ExpectThrowWith<InputError>([&] { f.ReadIntAttribute("name"); }, {"expected a scalar integer"});
}

// HDF5 stamps each object with its creation and change times unless told
// not to; then equal content would give different bytes (and a different
// checksum in the map's record of its inputs) from one second to the next.
TEST(Hdf5, FilesRecordNoObjectTimes) {
  TempDir dir;
  const std::string path = dir.File("x.h5");
  {
    h5::File f = h5::File::Create(path);
    f.Write<int32_t>("a/b/m", {1, 2}, std::vector<int32_t>{1, 2}.data());
    f.WriteStrings("s", {"x"});
    f.Close();
  }
  const h5::File f = h5::File::Open(path);
  for (const char* object : {"/", "a", "a/b", "a/b/m", "s"}) {
    H5O_info_t info;
    ASSERT_GE(H5Oget_info_by_name2(f.id(), object, &info, H5O_INFO_TIME, H5P_DEFAULT), 0) << object;
    EXPECT_EQ(info.ctime, 0) << object;
    EXPECT_EQ(info.mtime, 0) << object;
    EXPECT_EQ(info.btime, 0) << object;
  }
}

TEST(Hdf5, ReadRowsIntoReadsAHyperslabOfRows) {
  TempDir dir;
  const std::string path = dir.File("x.h5");
  std::vector<int32_t> v(5 * 3);
  for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<int32_t>(i);
  const std::vector<float> w = {1, 2, std::numeric_limits<float>::infinity()};
  {
    h5::File f = h5::File::Create(path);
    f.Write<int32_t>("m", {5, 3}, v.data());
    f.Write<float>("w", {3}, w.data());
    f.Close();
  }
  const h5::File f = h5::File::Open(path);
  std::vector<int32_t> rows(6, -1);
  f.ReadRowsInto<int32_t>("m", {5, 3}, 1, 2, rows.data());
  EXPECT_EQ(rows, (std::vector<int32_t>{3, 4, 5, 6, 7, 8}));
  f.ReadRowsInto<int32_t>("m", {h5::kAny, 3}, 4, 1, rows.data());
  EXPECT_EQ(rows[0], 12);
  EXPECT_EQ(rows[2], 14);
  f.ReadRowsInto<int32_t>("m", {5, 3}, 5, 0, nullptr);  // empty range at the end
  float x[2] = {0, 0};
  f.ReadRowsInto<float>("w", {3}, 0, 2, x);
  EXPECT_EQ(x[1], 2.f);
  ExpectThrowWith<InputError>([&] { f.ReadRowsInto<float>("w", {3}, 1, 2, x); },
                              {path, "'w'", "non-finite"});
  ExpectThrowWith<InputError>(
      [&] {
        f.ReadRowsInto<int32_t>("m", {5, 3}, 4, 2, rows.data());
      },
      {path, "'m'", "has 5 rows", "rows 4 .. 5"});
  ExpectThrowWith<InputError>(
      [&] {
        f.ReadRowsInto<int32_t>("m", {5, 3}, -1, 1, rows.data());
      },
      {path, "'m'", "has 5 rows"});
  ExpectThrowWith<InputError>(
      [&] {
        f.ReadRowsInto<int32_t>("m", {5, 4}, 0, 1, rows.data());
      },
      {path, "'m'", "expected [5, 4]"});
  ExpectThrowWith<InputError>(
      [&] {
        f.ReadRowsInto<int64_t>("m", {5, 3}, 0, 1, nullptr);
      },
      {"dtype int32", "expected int64"});
}

TEST(Hdf5, NonUtf8StringAttributesAreRejectedEscaped) {
  TempDir dir;
  const std::string path = dir.File("x.h5");
  {
    h5::File f = h5::File::Create(path);
    f.WriteAttribute("scene", std::string("ab\xff\xfe"));
    f.WriteAttribute("line", std::string("fake\npose"));
    f.WriteAttribute("utf8", std::string("caf\xc3\xa9 \xe2\x82\xac"));
    f.Close();
  }
  const h5::File f = h5::File::Open(path);
  EXPECT_EQ(f.ReadStringAttribute("utf8"), "caf\xc3\xa9 \xe2\x82\xac");
  ExpectThrowWith<InputError>([&] { f.ReadStringAttribute("scene"); },
                              {path, "'scene'", "not UTF-8 text", "(byte 2)", "\"ab\\xff\\xfe\""});
  ExpectThrowWith<InputError>([&] { f.ReadStringAttribute("line"); },
                              {"'line'", "\"fake\\x0apose\""});
  try {
    f.ReadStringAttribute("scene");
  } catch (const InputError& err) {
    EXPECT_EQ(std::string(err.what()).find('\xff'), std::string::npos) << "raw byte in the message";
  }
}

TEST(Hdf5, NonFiniteFloatsAreRejected) {
  TempDir dir;
  const std::string path = dir.File("x.h5");
  {
    h5::File f = h5::File::Create(path);
    const std::vector<float> v = {1, std::numeric_limits<float>::infinity()};
    f.Write<float>("v", {2}, v.data());
    const std::vector<double> w = {std::nan(""), 1};
    f.Write<double>("w", {2}, w.data());
    f.Close();
  }
  const h5::File f = h5::File::Open(path);
  ExpectThrowWith<InputError>([&] { f.Read<float>("v", {2}); }, {path, "'v'", "non-finite", "inf"});
  ExpectThrowWith<InputError>([&] { f.Read<double>("w", {2}); }, {path, "'w'", "nan"});
  EXPECT_NO_THROW(f.Read<double>("w", {2}, nullptr, h5::Finite::kAllowNonFinite));
}

TEST(Hdf5, BadFiles) {
  TempDir dir;
  ExpectThrowWith<InputError>([&] { h5::File::Open(dir.File("none.h5")); },
                              {"none.h5", "not found"});
  testing::WriteText(dir.File("text.h5"), "hello");
  ExpectThrowWith<InputError>([&] { h5::File::Open(dir.File("text.h5")); },
                              {"text.h5", "not an HDF5 file"});
  testing::WriteText(dir.File("empty.h5"), "");
  ExpectThrowWith<InputError>([&] { h5::File::Open(dir.File("empty.h5")); }, {"empty.h5"});
}

}  // namespace
}  // namespace hybridmap
