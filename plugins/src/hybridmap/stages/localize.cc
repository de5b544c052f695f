#include "hybridmap/stages/localize.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <fstream>

#include "hybridmap/compression/map_file.h"
#include "hybridmap/io/atomic_file.h"
#include "hybridmap/scene/queries_io.h"
#include "hybridmap/stages/localize_vocabulary.h"
#include "hybridmap/util/errors.h"

namespace hybridmap {
namespace {

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c == '\n' || c == '\r' ? ' ' : c;
  }
  return out + "\"";
}

std::string Fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

}  // namespace

std::vector<QueryResult> RunLocalize(const LocalizeInputs& inputs,
                                     const LocalizationOptions& options,
                                     const LocalizeOutputs& outputs) {
  options.Check();
  const HybridMap map = ReadMap(inputs.map);
  if (map.NumFullPoints() == 0)
    throw InputError("map '" + inputs.map +
                     "' has no full points (nothing to match query descriptors against)");
  const QuerySet queries = ReadQueries(inputs.queries);
  const std::string vocabulary_path =
      inputs.vocabulary.empty() ? map.attributes.vocabulary_path : inputs.vocabulary;
  if (vocabulary_path.empty())
    throw InputError("map '" + inputs.map +
                     "' names no vocabulary (vocabulary_path); pass --vocabulary");
  const Vocabulary vocabulary =
      ReadLocalizationVocabularyWithTree(vocabulary_path, map, inputs.map);
  const Localizer localizer(map, vocabulary.words, options, &vocabulary.tree);
  const std::vector<QueryResult> results = localizer.LocalizeAll(queries);
  WritePoses(outputs.poses, results);
  WriteLocalizationCsv(outputs.csv, results);
  return results;
}

void WritePoses(const std::string& path, const std::vector<QueryResult>& results) {
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path());
    if (!f) throw OutputError("cannot write '" + out.temp_path() + "'");
    char buf[512];
    for (const QueryResult& r : results) {
      if (!r.registered) continue;
      // The name is everything before the 7 numbers (schemas/text_formats.md):
      // spaces are fine, control characters or outer whitespace are refused.
      const bool bad_name =
          r.name.empty() || std::isspace(static_cast<unsigned char>(r.name.front())) ||
          std::isspace(static_cast<unsigned char>(r.name.back())) ||
          std::any_of(r.name.begin(), r.name.end(),
                      [](char c) { return static_cast<unsigned char>(c) < 0x20 || c == 0x7f; });
      if (bad_name)
        throw InputError("query name '" + r.name + "' cannot be written to '" + path +
                         "': control character or leading/trailing whitespace");
      const Eigen::Quaterniond q = r.cam_from_world.Quaternion();
      const Eigen::Vector3d& t = r.cam_from_world.translation;
      std::snprintf(buf, sizeof(buf), " %.12g %.12g %.12g %.12g %.12g %.12g %.12g\n", q.w(), q.x(),
                    q.y(), q.z(), t.x(), t.y(), t.z());
      f << r.name << buf;
    }
    f.flush();
    if (!f) throw OutputError("failed writing '" + out.temp_path() + "'");
  }
  out.Commit();
}

void WriteLocalizationCsv(const std::string& path, const std::vector<QueryResult>& results) {
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path());
    if (!f) throw OutputError("cannot write '" + out.temp_path() + "'");
    f << "name,registered,features,unique_matches,multi_matches,inliers,unique_inliers,"
         "ransac_iterations,"
         "ms_words,ms_matching,ms_ransac,ms_refinement,ms_total,cpu_ms_total,focal_px,error,"
         "rejection\n";
    for (const QueryResult& r : results) {
      f << CsvField(r.name) << ',' << (r.registered ? 1 : 0) << ',' << r.num_features << ','
        << r.num_unique_matches << ',' << r.num_multi_matches << ',' << r.num_inliers << ','
        << r.num_unique_inliers << ',' << r.num_ransac_iterations << ',' << Fixed(r.ms_words, 3)
        << ',' << Fixed(r.ms_matching, 3) << ',' << Fixed(r.ms_ransac, 3) << ','
        << Fixed(r.ms_refinement, 3) << ',' << Fixed(r.ms_total, 3) << ','
        << Fixed(r.cpu_ms_total, 3) << ',' << (r.registered ? Fixed(r.focal_px, 2) : std::string())
        << ',' << CsvField(r.error) << ',' << CsvField(r.rejection) << '\n';
    }
    f.flush();
    if (!f) throw OutputError("failed writing '" + out.temp_path() + "'");
  }
  out.Commit();
}

}  // namespace hybridmap
