#include "hybridmap/retrieval/quantized_words.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "hybridmap/retrieval/word_assigner.h"

namespace hybridmap {
namespace {

std::vector<ScoreKernel> SupportedKernels() {
  std::vector<ScoreKernel> kernels;
  for (ScoreKernel k : {ScoreKernel::kPortable, ScoreKernel::kAvx2, ScoreKernel::kAvx512Vnni}) {
    if (ScoreKernelSupported(k)) kernels.push_back(k);
  }
  return kernels;
}

// Uniform centres in [0, 255] with fractional parts, queries in [0, 255].
FloatDescriptorMatrix RandomWords(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 255.f);
  FloatDescriptorMatrix words(n, kDescriptorDim);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < kDescriptorDim; ++k) words(i, k) = u(rng);
  }
  return words;
}

DescriptorMatrix RandomDescriptors(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  DescriptorMatrix d(n, kDescriptorDim);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < kDescriptorDim; ++k) d(i, k) = static_cast<uint8_t>(rng() % 256);
  }
  return d;
}

TEST(QuantizedWords, ScoresStayWithinTheirErrorBound) {
  const FloatDescriptorMatrix words = RandomWords(37, 1);
  const DescriptorMatrix x = RandomDescriptors(20, 2);
  const QuantizedWords quantized(words, ScoreKernel::kPortable);
  std::vector<int32_t> ids(37);
  for (int w = 0; w < 37; ++w) ids[w] = w;
  std::vector<int32_t> scores(37);
  for (int i = 0; i < x.rows(); ++i) {
    ScoreQuery q;
    q.Set(x.row(i).data());
    quantized.ScoreWords(q, ids.data(), 37, scores.data());
    for (int w = 0; w < 37; ++w) {
      double d2 = 0, x2 = 0, l1 = 0;
      for (int k = 0; k < kDescriptorDim; ++k) {
        const double diff = x(i, k) - static_cast<double>(words(w, k));
        d2 += diff * diff;
        x2 += static_cast<double>(x(i, k)) * x(i, k);
        l1 += x(i, k);
      }
      EXPECT_LE(std::abs(scores[w] - QuantizedWords::kScale * (d2 - x2)), l1 + 0.5)
          << "query " << i << " word " << w;
    }
  }
}

TEST(QuantizedWords, EveryKernelGivesTheSameScores) {
  // 37 words: two full blocks of 16 and a padded one; 11 queries: a group of
  // 8 (AVX-512: 4 + 4; AVX2: 4 + 4) plus single ones.
  const FloatDescriptorMatrix words = RandomWords(37, 3);
  const DescriptorMatrix x = RandomDescriptors(11, 4);
  std::vector<ScoreQuery> queries(11);
  for (int i = 0; i < 11; ++i) queries[i].Set(x.row(i).data());
  const QuantizedWords reference(words, ScoreKernel::kPortable);
  std::vector<int32_t> expected(11 * reference.padded_size());
  std::vector<int32_t> expected_least(11);
  reference.ScoreAll(queries.data(), 11, expected.data(), expected_least.data());
  std::vector<int32_t> ids = {36, 0, 17, 17, 5};
  for (ScoreKernel kernel : SupportedKernels()) {
    SCOPED_TRACE(ScoreKernelName(kernel));
    const QuantizedWords quantized(words, kernel);
    std::vector<int32_t> scores(expected.size()), least(11);
    quantized.ScoreAll(queries.data(), 11, scores.data(), least.data());
    EXPECT_EQ(least, expected_least);
    for (int q = 0; q < 11; ++q) {
      for (int w = 0; w < 37; ++w) {
        EXPECT_EQ(scores[q * quantized.padded_size() + w],
                  expected[q * reference.padded_size() + w]);
      }
      std::vector<int32_t> some(ids.size());
      quantized.ScoreWords(queries[q], ids.data(), static_cast<int>(ids.size()), some.data());
      for (size_t j = 0; j < ids.size(); ++j) {
        EXPECT_EQ(some[j], expected[q * reference.padded_size() + ids[j]]);
      }
      for (int w = 37; w < quantized.padded_size(); ++w) {  // padding loses to every word
        EXPECT_GT(scores[q * quantized.padded_size() + w], expected_least[q]);
      }
    }
  }
}

TEST(QuantizedWords, ExactScanEqualsFloatBruteForceIncludingTies) {
  // Near-ties: words 0..99 random, 100..199 copies of them moved by +-0.01
  // in one dimension, 200..209 exact copies (ties go to the lower id).
  FloatDescriptorMatrix words(210, kDescriptorDim);
  words.topRows(100) = RandomWords(100, 5);
  words.middleRows(100, 100) = words.topRows(100);
  for (int i = 0; i < 100; ++i) {
    float& v = words(100 + i, i % kDescriptorDim);
    v = std::min(255.f, std::max(0.f, v + (i % 2 ? 0.01f : -0.01f)));
  }
  words.bottomRows(10) = words.topRows(10);
  // Queries: rounded word centres (their own word is the nearest or a tie)
  // and random descriptors.
  DescriptorMatrix x(300, kDescriptorDim);
  x.topRows(200) = words.topRows(200).array().round().cast<uint8_t>().matrix();
  x.bottomRows(100) = RandomDescriptors(100, 6);
  std::vector<float> expected_d2;
  const std::vector<int32_t> expected =
      AssignWordsExact(words, x.data(), x.rows(), 1, &expected_d2);
  for (ScoreKernel kernel : SupportedKernels()) {
    SCOPED_TRACE(ScoreKernelName(kernel));
    const QuantizedWords quantized(words, kernel);
    std::vector<int32_t> nearest(x.rows());
    std::vector<float> d2(x.rows());
    std::vector<int32_t> scratch;
    NearestWordsExact(quantized, x.data(), x.rows(), nearest.data(), d2.data(), &scratch);
    EXPECT_EQ(nearest, expected);
    EXPECT_EQ(d2, expected_d2);
    // Without distances the single-candidate shortcut gives the same words.
    std::vector<int32_t> words_only(x.rows());
    NearestWordsExact(quantized, x.data(), x.rows(), words_only.data(), nullptr, &scratch);
    EXPECT_EQ(words_only, expected);
  }
}

TEST(QuantizedWords, SingleWordAndExtremeValues) {
  FloatDescriptorMatrix words = FloatDescriptorMatrix::Constant(2, kDescriptorDim, 255.f);
  words.row(1).setZero();
  DescriptorMatrix x = DescriptorMatrix::Constant(2, kDescriptorDim, 255);
  x.row(1).setZero();
  for (ScoreKernel kernel : SupportedKernels()) {
    const QuantizedWords quantized(words, kernel);
    std::vector<int32_t> nearest(2), scratch;
    NearestWordsExact(quantized, x.data(), 2, nearest.data(), nullptr, &scratch);
    EXPECT_EQ(nearest, (std::vector<int32_t>{0, 1})) << ScoreKernelName(kernel);
    const QuantizedWords single(words.topRows(1), kernel);
    NearestWordsExact(single, x.data(), 2, nearest.data(), nullptr, &scratch);
    EXPECT_EQ(nearest, (std::vector<int32_t>{0, 0}));
  }
}

TEST(QuantizedWords, RejectsCentresOutsideTheSiftRange) {
  FloatDescriptorMatrix words = RandomWords(3, 7);
  words(1, 5) = 256.f;
  EXPECT_THROW(QuantizedWords{words}, std::invalid_argument);
  words(1, 5) = -0.5f;
  EXPECT_THROW(QuantizedWords{words}, std::invalid_argument);
  words(1, 5) = std::nanf("");
  EXPECT_THROW(QuantizedWords{words}, std::invalid_argument);
  EXPECT_THROW(QuantizedWords(FloatDescriptorMatrix(0, kDescriptorDim)), std::invalid_argument);
}

TEST(QuantizedWords, KernelNames) {
  for (ScoreKernel k : {ScoreKernel::kPortable, ScoreKernel::kAvx2, ScoreKernel::kAvx512Vnni}) {
    EXPECT_EQ(ParseScoreKernel(ScoreKernelName(k)), k);
  }
  EXPECT_EQ(ParseScoreKernel("auto"), ScoreKernel::kAuto);
  EXPECT_THROW(ParseScoreKernel("sse9"), std::invalid_argument);
  EXPECT_NE(ScoreKernelName(ScoreKernel::kAuto), "");
}

}  // namespace
}  // namespace hybridmap
