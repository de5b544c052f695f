// The executables: --help, --print-defaults, exit codes, no output on error.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "hybridmap/scene/scene_io.h"
#include "hybridmap/testing/test_util.h"
#include "hybridmap/util/cli.h"

namespace hybridmap {
namespace {

struct Result {
  int code;
  std::string out;
  std::string err;
};

Result RunBinary(const std::string& tool, const std::string& args, const testing::TempDir& dir) {
  const std::string out = dir.File("stdout.txt"), err = dir.File("stderr.txt");
  const std::string cmd =
      std::string(HYBRIDMAP_BIN_DIR) + "/" + tool + " " + args + " > " + out + " 2> " + err;
  const int status = std::system(cmd.c_str());
  auto slurp = [](const std::string& path) {
    std::ifstream in(path);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  };
  Result r{WIFEXITED(status) ? WEXITSTATUS(status) : -1, slurp(out), slurp(err)};
  std::filesystem::remove(out);
  std::filesystem::remove(err);
  return r;
}

TEST(Tools, PrintDefaults) {
  testing::TempDir dir;
  const Result a = RunBinary("average_descriptors", "--print-defaults", dir);
  EXPECT_EQ(a.code, 0);
  EXPECT_EQ(a.out,
            "descriptors:\n  mode: integer_mean\nvocabulary:\n  trees: 16\n  checks: 1024\n"
            "  seed: 0\n");
  const Result t = RunBinary("train_vocabulary", "--print-defaults", dir);
  EXPECT_EQ(t.code, 0);
  EXPECT_EQ(t.out,
            "vocabulary:\n  size: 0\n  points_per_word: 100\n  min_size: 250\n  max_size: 6000\n"
            "  max_training_descriptors: 500000\n  iterations: 20\n"
            "  init: random\n  seed: 0\n  trees: 16\n  training_checks: 64\n"
            "  tree_branching: 0\n  tree_levels: 0\n  retrain_growth: 0.1\n");
  const Result w = RunBinary("assign_words", "--print-defaults", dir);
  EXPECT_EQ(w.code, 0);
  EXPECT_EQ(w.out, "vocabulary:\n  trees: 16\n  checks: 1024\n  seed: 0\n");
}

TEST(Tools, HelpAndUsageErrors) {
  testing::TempDir dir;
  for (const char* tool : {"average_descriptors", "train_vocabulary", "assign_words",
                           "benchmark/generate_synthetic_scene"}) {
    const Result h = RunBinary(tool, "--help", dir);
    EXPECT_EQ(h.code, 0) << tool;
    EXPECT_NE(h.out.find("--output"), std::string::npos) << tool;
    EXPECT_NE(h.out.find("--threads"), std::string::npos) << tool;
    const Result u = RunBinary(tool, "--no-such-option 1", dir);
    EXPECT_EQ(u.code, 2) << tool;
    EXPECT_NE(u.err.find("unknown option '--no-such-option'"), std::string::npos) << u.err;
  }
  const Result m = RunBinary("assign_words", "--input x.h5", dir);
  EXPECT_EQ(m.code, 2);
  EXPECT_NE(m.err.find("missing required option --vocabulary"), std::string::npos) << m.err;
  const Result n =
      RunBinary("train_vocabulary", "--input a.h5 --output v.h5 --vocabulary.size abc", dir);
  EXPECT_EQ(n.code, 2);
  EXPECT_NE(n.err.find("--vocabulary.size"), std::string::npos);
}

TEST(Tools, EndToEndAndErrorsLeaveNoOutput) {
  testing::TempDir dir;
  const std::string scene = dir.File("scene.h5");
  EXPECT_EQ(RunBinary("benchmark/generate_synthetic_scene",
                      "--output " + scene + " --num-points 400 --num-images 10 --seed 3", dir)
                .code,
            0);
  const Scene s = ReadScene(scene);
  EXPECT_EQ(s.points.size(), 400);
  const std::string vocab = dir.File("vocabulary.h5");
  Result r = RunBinary("train_vocabulary",
                       "--input " + scene + " " + scene + " --output " + vocab +
                           " --vocabulary.size 20 --vocabulary.iterations 3 --threads 2",
                       dir);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("iteration 1/3"), std::string::npos);  // progress on stderr
  const std::string desc = dir.File("descriptors.h5");
  r = RunBinary("average_descriptors",
                "--input " + scene + " --output " + desc +
                    " --descriptors.mode integer_mean_per_word --vocabulary " + vocab,
                dir);
  EXPECT_EQ(r.code, 0) << r.err;
  const std::string words = dir.File("words.h5");
  r = RunBinary("assign_words", "--input " + desc + " --vocabulary " + vocab + " --output " + words,
                dir);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(std::filesystem::exists(words));

  // Errors: message naming the file, exit code 1, no output.
  const std::string missing = dir.File("missing.h5");
  const std::string out = dir.File("never.h5");
  r = RunBinary("average_descriptors", "--input " + missing + " --output " + out, dir);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find(missing), std::string::npos) << r.err;
  r = RunBinary("train_vocabulary",
                "--input " + scene + " --output " + out +
                    " --vocabulary.size 100000 "
                    "--vocabulary.max_training_descriptors 100000",
                dir);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("vocabulary.size = 100000"), std::string::npos) << r.err;
  r = RunBinary("assign_words", "--input " + scene + " --vocabulary " + vocab + " --output " + out,
                dir);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find(scene), std::string::npos) << r.err;
  r = RunBinary("average_descriptors",
                "--input " + scene + " --output " + out + " --descriptors.mode median", dir);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("descriptors.mode"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(out));
  EXPECT_EQ(dir.NumEntries(), 4);  // scene, vocabulary, descriptors, words
}

TEST(ArgParser, ParsesListsFlagsAndInlineValues) {
  std::vector<std::string> inputs;
  int n = 1;
  bool flag = false;
  double x = 0.5;
  std::string s = "a";
  ArgParser parser("p", "summary");
  parser.Add("input", &inputs, "inputs", true);
  parser.AddConfig("block.n", &n, "n");
  parser.AddConfig("block.flag", &flag, "flag");
  parser.AddConfig("other.x", &x, "x");
  parser.Add("s", &s, "s");
  EXPECT_THROW(parser.AddConfig("nokey", &n, "n"), std::invalid_argument);
  const char* argv[] = {"p",       "--input", "a",         "b", "--block.n=3", "--block.flag",
                        "--input", "c",       "--other.x", "2"};
  EXPECT_TRUE(parser.Parse(10, argv));
  EXPECT_EQ(inputs, (std::vector<std::string>{"a", "b", "c"}));
  EXPECT_EQ(n, 3);
  EXPECT_TRUE(flag);
  EXPECT_EQ(x, 2.0);
  EXPECT_EQ(parser.Defaults(), "block:\n  n: 1\n  flag: false\nother:\n  x: 0.5\n");
  const char* twice[] = {"p", "--input", "a", "--block.n", "1", "--block.n", "2"};
  EXPECT_THROW(ArgParser(parser).Parse(7, twice), std::invalid_argument);
}

}  // namespace
}  // namespace hybridmap
