// bench_score_kernels: how close the descriptor score kernels run to the
// CPU's multiply throughput, and the least time a query's descriptor scores
// can take on this machine. Times, on random uint8 descriptors, one thread:
//   1. peak: a loop of the kernel's multiply instruction alone (AVX2
//      vpmaddwd, 16 int16 products; AVX-512 VNNI vpdpbusd, 64 byte
//      products), eight independent chains;
//   2. scan: ByteDescriptorScan::NearestTwo over `points` rows, 8 queries a
//      call (VPS's global ratio test over a map's full points);
//   3. descent: TreeWordAssigner::Assign (localize's default query word
//      assignment) on a balanced vocabulary tree of `words` random integer
//      centres, node centres rounded as vocabulary.h5 stores them (so the
//      byte kernels run, as in localize), keeping `beam` nodes a level; its
//      comparisons per descriptor are
//      b + (L - 1) beam b + beam K / b^L (branching b, L levels, K words:
//      every leaf of a balanced tree holds about K / b^L words).
// Products are descriptor-dimension multiplies (128 per comparison). The floor
// of a query is its comparisons x 128 at the peak rate: `features` x
// (`points` + the descent's comparisons), what localize's default matching
// (vps_matcher.h: every feature against every full point) and word descent
// compute per query.
// Prints the data and settings, then as the last line exactly
//   kernel=<name> peak_gproducts_s=<x> scan_gproducts_s=<x> descent_gproducts_s=<x>
//   scan_share_of_peak=<x> floor_ms=<ms> kernels_ms=<ms>
// (one line; kernels_ms: the query's comparisons at the scan and descent rates).
#if defined(__x86_64__) || defined(__i386__)
#define HYBRIDMAP_X86_KERNELS 1
#include <immintrin.h>
#else
#define HYBRIDMAP_X86_KERNELS 0
#endif

#include <algorithm>
#include <cstdio>
#include <random>
#include <vector>

#include "hybridmap/retrieval/byte_descriptor_scan.h"
#include "hybridmap/retrieval/tree_word_assigner.h"
#include "hybridmap/retrieval/vocabulary.h"
#include "hybridmap/util/cli.h"
#include "hybridmap/util/progress.h"

namespace {

constexpr int kChains = 8;

#if HYBRIDMAP_X86_KERNELS

// Multiplies a second of `iterations` x kChains instructions performs; the
// accumulators feed the result so the loop cannot be folded away.
__attribute__((target("avx2"), noinline)) int64_t PeakAvx2(int64_t iterations) {
  __m256i acc[kChains];
  const __m256i b = _mm256_set1_epi16(3);
  for (int i = 0; i < kChains; ++i) acc[i] = _mm256_set1_epi16(static_cast<int16_t>(i));
  for (int64_t it = 0; it < iterations; ++it) {
#pragma GCC unroll 8
    for (int i = 0; i < kChains; ++i) acc[i] = _mm256_madd_epi16(acc[i], b);
  }
  __m256i sum = acc[0];
  for (int i = 1; i < kChains; ++i) sum = _mm256_add_epi32(sum, acc[i]);
  return _mm256_extract_epi32(sum, 0);
}

// GCC 12 reports its own _mm512_undefined_*() placeholders inside the AVX-512
// intrinsics as uninitialized (a false positive; as in quantized_words.cc).
#pragma GCC diagnostic push
#if !defined(__clang__)  // GCC only: clang has no -Wmaybe-uninitialized
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#pragma GCC diagnostic ignored "-Wuninitialized"
__attribute__((target("avx512f,avx512bw,avx512vnni"), noinline)) int64_t PeakAvx512Vnni(
    int64_t iterations) {
  __m512i acc[kChains];
  const __m512i a = _mm512_set1_epi8(3), b = _mm512_set1_epi8(5);
  for (int i = 0; i < kChains; ++i) acc[i] = _mm512_set1_epi32(i);
  for (int64_t it = 0; it < iterations; ++it) {
#pragma GCC unroll 8
    for (int i = 0; i < kChains; ++i) acc[i] = _mm512_dpbusd_epi32(acc[i], a, b);
  }
  __m512i sum = acc[0];
  for (int i = 1; i < kChains; ++i) sum = _mm512_add_epi32(sum, acc[i]);
  return _mm512_reduce_add_epi32(sum);
}

#pragma GCC diagnostic pop
#endif  // HYBRIDMAP_X86_KERNELS

// Products per second of the kernel's multiply instruction (0: portable).
double PeakProductsPerSecond([[maybe_unused]] hybridmap::ScoreKernel kernel,
                             [[maybe_unused]] int64_t* sink) {
  using hybridmap::ScoreKernel;
  const int64_t iterations = 20'000'000;
  hybridmap::Timer timer;
  double per_instruction = 0;
#if HYBRIDMAP_X86_KERNELS
  if (kernel == ScoreKernel::kAvx2) {
    *sink += PeakAvx2(iterations);
    per_instruction = 16;
  } else if (kernel == ScoreKernel::kAvx512Vnni) {
    *sink += PeakAvx512Vnni(iterations);
    per_instruction = 64;
  }
#endif
  if (per_instruction == 0) return 0;
  return per_instruction * kChains * static_cast<double>(iterations) / timer.Seconds();
}

}  // namespace

int main(int argc, char** argv) {
  using namespace hybridmap;
  const std::string program = "bench_score_kernels";
  return RunTool(program, [&] {
    int64_t points = 161;
    int64_t features = 12500;
    int words = 352;
    int levels = 0;
    TreeWordAssignerOptions descent;
    int reps = 5;
    uint64_t seed = 0;
    std::string kernel_name = "auto";
    ArgParser parser(program,
                     "Throughput of the descriptor score kernels against the CPU's multiply "
                     "instruction, and the least time of a query's descriptor scores. Defaults: "
                     "DTU scan37 at 1.5% (161 full points, ~12.5K features a query, the shared "
                     "352-word vocabulary, beam 3).");
    parser.Add("points", &points, "rows of the full scan (a map's full points)");
    parser.Add("features", &features, "query features of the floor and kernels_ms");
    parser.Add("words", &words, "vocabulary words");
    int branching = 0;
    parser.Add("branching", &branching,
               "vocabulary tree branching (0: AutoTreeBranching, as training)");
    parser.Add("levels", &levels, "vocabulary tree levels (0: AutoTreeLevels, as training)");
    parser.Add("beam", &descent.beam, "nodes the descent keeps per level");
    parser.Add("reps", &reps, "repetitions (the fastest counts)");
    parser.Add("seed", &seed, "seed of the random descriptors and the tree");
    parser.Add("kernel", &kernel_name, "score kernel: auto, portable, avx2 or avx512-vnni");
    if (!parser.Parse(argc, argv)) return;
    if (points < 2 || features < 1 || words < 2 || (branching != 0 && branching < 2) ||
        levels < 0 || reps < 1)
      throw std::invalid_argument(
          "need --points >= 2, --features >= 1, --words >= 2, --branching 0 or >= 2, --levels >= "
          "0, --reps >= 1");
    descent.kernel = ParseScoreKernel(kernel_name);
    descent.Check();
    if (branching == 0) branching = AutoTreeBranching(words, levels);
    if (levels == 0) levels = AutoTreeLevels(words, branching);

    std::mt19937_64 rng(seed);
    std::uniform_int_distribution<int> byte(0, 160);  // SIFT's range, a few values above 127
    DescriptorMatrix rows(points, kDescriptorDim);
    for (int64_t i = 0; i < rows.size(); ++i) rows.data()[i] = static_cast<uint8_t>(byte(rng));
    FloatDescriptorMatrix centres(words, kDescriptorDim);
    for (int64_t i = 0; i < centres.size(); ++i) centres.data()[i] = static_cast<float>(byte(rng));
    const int64_t num_queries = std::min<int64_t>(features, 4096);
    std::vector<uint8_t> queries(static_cast<size_t>(num_queries) * kDescriptorDim);
    for (uint8_t& v : queries) v = static_cast<uint8_t>(byte(rng));

    const ByteDescriptorScan scan(rows, descent.kernel);
    // Node centres as vocabulary.h5 stores them, as localize reads them:
    // with the integer words, the descent runs on the byte kernels.
    const VocabularyTree tree = RoundedTree(BuildVocabularyTree(centres, branching, levels, seed));
    const TreeWordAssigner assigner(centres, tree, descent);
    const ScoreKernel used = scan.kernel();
    // Comparisons of one descent (see above).
    const double per_level = static_cast<double>(TreeLevelNodes(branching, levels - 1));
    const double descent_comparisons =
        branching + (levels - 1) * descent.beam * branching +
        descent.beam * static_cast<double>(words) / (per_level * branching);
    std::printf("data: random uint8 descriptors (0-160), %lld rows, %d words, %lld queries\n",
                static_cast<long long>(points), words, static_cast<long long>(num_queries));
    std::printf(
        "settings: kernel %s (descent: %s kernels), tree %d levels of branching %d, beam %d, "
        "%.1f comparisons a descent, reps %d, seed %llu; floor for %lld features\n",
        ScoreKernelName(used).c_str(), assigner.uses_byte_kernels() ? "byte" : "int16", levels,
        branching, descent.beam, descent_comparisons, reps, static_cast<unsigned long long>(seed),
        static_cast<long long>(features));

    int64_t sink = 0;
    double peak = 0, scan_rate = 0, descent_rate = 0;
    std::vector<int32_t> scratch;
    for (int r = 0; r < reps; ++r) {
      peak = std::max(peak, PeakProductsPerSecond(used, &sink));

      Timer timer;
      int32_t best[ByteDescriptorScan::kGroup];
      int64_t d1[ByteDescriptorScan::kGroup], d2[ByteDescriptorScan::kGroup];
      const uint8_t* group[ByteDescriptorScan::kGroup];
      int64_t scanned = 0;
      for (int64_t q = 0; q < num_queries; q += ByteDescriptorScan::kGroup) {
        const int count =
            static_cast<int>(std::min<int64_t>(ByteDescriptorScan::kGroup, num_queries - q));
        for (int i = 0; i < count; ++i) group[i] = queries.data() + (q + i) * kDescriptorDim;
        scan.NearestTwo(group, count, best, d1, d2, &scratch);
        sink += best[0];
        scanned += count;
      }
      scan_rate = std::max(scan_rate, static_cast<double>(scanned) * static_cast<double>(points) *
                                          kDescriptorDim / timer.Seconds());

      timer.Restart();
      const std::vector<int32_t> assigned = assigner.Assign(queries.data(), num_queries);
      descent_rate = std::max(descent_rate, static_cast<double>(num_queries) * descent_comparisons *
                                                kDescriptorDim / timer.Seconds());
      sink += assigned[0];
    }
    const double scan_products = static_cast<double>(features) * points * kDescriptorDim;
    const double descent_products =
        static_cast<double>(features) * descent_comparisons * kDescriptorDim;
    const double floor_ms = peak > 0 ? 1e3 * (scan_products + descent_products) / peak : 0;
    const double kernels_ms = 1e3 * (scan_products / scan_rate + descent_products / descent_rate);
    const auto share = [&](double rate) { return peak > 0 ? rate / peak : 0.0; };
    if (peak > 0) {
      std::printf("peak: %.2f G products/s (the %s multiply instruction alone)\n", peak * 1e-9,
                  ScoreKernelName(used).c_str());
    } else {
      std::printf("peak: not timed (the portable kernel has no SIMD multiply; floor_ms 0)\n");
    }
    std::printf("scan: %.2f G products/s (%.0f%% of peak); descent: %.2f G products/s (%.0f%%)\n",
                scan_rate * 1e-9, 100 * share(scan_rate), descent_rate * 1e-9,
                100 * share(descent_rate));
    std::printf(
        "query: %.0fM products; at peak %.1f ms, at the kernels' rates %.1f ms (checksum %lld)\n",
        (scan_products + descent_products) * 1e-6, floor_ms, kernels_ms,
        static_cast<long long>(sink % 1000));
    std::printf(
        "kernel=%s peak_gproducts_s=%.3f scan_gproducts_s=%.3f descent_gproducts_s=%.3f "
        "scan_share_of_peak=%.3f floor_ms=%.2f kernels_ms=%.2f\n",
        ScoreKernelName(used).c_str(), peak * 1e-9, scan_rate * 1e-9, descent_rate * 1e-9,
        share(scan_rate), floor_ms, kernels_ms);
  });
}
