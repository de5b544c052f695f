#include "hybridmap/retrieval/words.h"

#include <stdexcept>

#include "hybridmap/util/errors.h"

namespace hybridmap {

void BuildInvertedFile(WordAssignment* a) {
  const int64_t K = a->num_words;
  a->inverted_offsets.assign(K + 1, 0);
  for (int32_t w : a->word) {
    if (w < 0 || w >= K) throw std::invalid_argument("BuildInvertedFile: word out of range");
    ++a->inverted_offsets[w + 1];
  }
  for (int64_t k = 0; k < K; ++k) a->inverted_offsets[k + 1] += a->inverted_offsets[k];
  a->inverted_descriptor_index.resize(a->word.size());
  std::vector<int64_t> next(a->inverted_offsets.begin(), a->inverted_offsets.end() - 1);
  for (size_t r = 0; r < a->word.size(); ++r) {
    a->inverted_descriptor_index[next[a->word[r]]++] = static_cast<int32_t>(r);
  }
}

void WordAssignment::Validate(const std::string& source_name) const {
  auto fail = [&](const std::string& what) { throw InputError("'" + source_name + "': " + what); };
  const int64_t D = size();
  if (num_words < 1) fail("num_words must be >= 1");
  if (source != "nearest" && source != "activating") fail("source must be nearest or activating");
  if (coarse.rows() != D) fail("words/coarse must have one row per descriptor");
  for (int64_t r = 0; r < D; ++r) {
    if (word[r] < 0 || word[r] >= num_words) {
      fail("words/word[" + std::to_string(r) + "] = " + std::to_string(word[r]) +
           " is outside [0, " + std::to_string(num_words) + ")");
    }
  }
  if (static_cast<int64_t>(inverted_offsets.size()) != num_words + 1 ||
      inverted_offsets.front() != 0 || inverted_offsets.back() != D ||
      static_cast<int64_t>(inverted_descriptor_index.size()) != D) {
    fail("inverted/* must be a CSR over num_words with one entry per descriptor");
  }
  for (int64_t k = 0; k < num_words; ++k) {
    if (inverted_offsets[k + 1] < inverted_offsets[k]) fail("inverted/offsets decreases");
    for (int64_t i = inverted_offsets[k]; i < inverted_offsets[k + 1]; ++i) {
      const int32_t r = inverted_descriptor_index[i];
      if (r < 0 || r >= D || word[r] != k) {
        fail("inverted/descriptor_index[" + std::to_string(i) + "] is not a row of word " +
             std::to_string(k));
      }
    }
  }
}

}  // namespace hybridmap
