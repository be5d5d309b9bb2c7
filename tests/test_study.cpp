// `gpmpc run --runs`: each run is the single run of its seed, the tables do not depend
// on the number of threads, and bad arguments are refused.
#include <gtest/gtest.h>

#include <cstdlib>
#include <iomanip>
#include <sstream>

#include "cli_runner.hpp"
#include "builtin_registry.hpp"
#include "controllers/builtin_components.hpp"
#include "components/cli/study.hpp"
#include "components/csv.hpp"
#include "components/error.hpp"
#include "components/random.hpp"
#include "test_support.hpp"

namespace gpmpc {
namespace {

const std::string scenario() { return test::scenario_path("good_study.xml").string(); }

TEST(Study, RunsCsvAndSummaryAreTheSameForAnyNumberOfJobs) {
  const auto dir = test::scratch_dir("study_jobs");
  for (const char* jobs : {"1", "2", "3"}) {
    const auto r = test::cli({"run", scenario(), "--runs", "5", "--jobs", jobs, "-o", (dir / jobs).string()});
    ASSERT_EQ(r.code, kExitSuccess) << r.err;
    EXPECT_NE(r.out.find("5 of 5 runs completed (seeds 3..7"), std::string::npos) << r.out;
  }
  for (const char* file : {"runs.csv", "summary.csv"}) {
    EXPECT_EQ(test::read_text(dir / "1" / file), test::read_text(dir / "2" / file)) << file;
    EXPECT_EQ(test::read_text(dir / "1" / file), test::read_text(dir / "3" / file)) << file;
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "1" / "timing.csv"));
}

/// A study file without the comment lines that open it (its command and fingerprint).
std::string without_provenance(std::string text) {
  while (text.rfind('#', 0) == 0) text.erase(0, text.find('\n') + 1);
  return text;
}

TEST(Study, EachRunIsTheSingleRunOfItsSeed) {
  const auto dir = test::scratch_dir("study_seeds");
  ASSERT_EQ(test::cli({"run", scenario(), "--runs", "3", "--seed", "10", "-o", (dir / "study").string()}).code, 0);
  const auto runs = read_csv(dir / "study" / "runs.csv");
  ASSERT_EQ(runs.rows.size(), 3u);
  for (std::size_t r = 0; r < 3; ++r) {
    EXPECT_EQ(runs.rows[r][1], static_cast<double>(10 + r));  // the seed column
    // The single run's summary prints MSEs with 5 significant digits: compare at that.
    const auto single = test::cli({"run", scenario(), "--seed", std::to_string(10 + r), "-o", (dir / "one.csv").string()});
    ASSERT_EQ(single.code, 0) << single.err;
    std::ostringstream mse;
    mse << std::scientific << std::setprecision(4) << runs.rows[r][runs.column("x_mse")];
    EXPECT_NE(single.out.find("  x               " + mse.str()), std::string::npos) << single.out << " vs " << mse.str();
  }
  // The summary's mean is the mean of the column.
  const std::string summary = without_provenance(test::read_text(dir / "study" / "summary.csv"));
  EXPECT_EQ(summary.rfind("column,mean,std,min,median,max\nx_mse,", 0), 0u) << summary;
  const double logged = std::strtod(summary.c_str() + summary.find("x_mse,") + 6, nullptr);
  const double mean = runs.rows[0][2] / 3 + runs.rows[1][2] / 3 + runs.rows[2][2] / 3;
  EXPECT_NEAR(logged, mean, 1e-15 * std::abs(mean));  // the same three terms summed in the same order
}

/// The lines of a file, each with its first field (the run index) dropped and, when
/// `drop` >= 0, the field at that index too.
std::vector<std::string> rows_without(const std::filesystem::path& file, int drop) {
  std::vector<std::string> out;
  std::istringstream lines(test::read_text(file));
  std::string line;
  while (std::getline(lines, line) && line.rfind('#', 0) == 0) {
  }  // the provenance comments, then the header
  while (std::getline(lines, line)) {
    std::vector<std::string> fields;
    std::istringstream in(line);
    for (std::string f; std::getline(in, f, ',');) fields.push_back(f);
    std::string kept;
    for (int i = 1; i < static_cast<int>(fields.size()); ++i) {
      if (i != drop) kept += fields[static_cast<std::size_t>(i)] + ",";
    }
    out.push_back(kept);
  }
  return out;
}

// A sweep flies the same seeds at every point: its rows are, value for value, those of
// a plain study with that value --set; its files do not depend on the number of jobs.
TEST(Study, ResultFilesRecordTheCommandThatRemakesThem) {
  const auto dir = test::scratch_dir("study_command");
  const auto r = test::cli({"run", scenario(), "--runs", "2", "--jobs", "2", "--sweep", "noise.sigma1=0.1,0.7", "--set",
                            "tctrl.kp_xy=3", "-o", (dir / "first").string()});
  ASSERT_EQ(r.code, kExitSuccess) << r.err;
  const std::string runs = test::read_text(dir / "first" / "runs.csv");
  // --jobs and -o are left out: they do not change a result. The seed is made explicit.
  const std::string command = "# gpmpc run " + scenario() + " --runs 2 --seed 3 --sweep noise.sigma1=0.1,0.7 --set tctrl.kp_xy=3\n";
  ASSERT_EQ(runs.rfind(command, 0), 0u) << runs.substr(0, 300);
  const auto second_line = runs.substr(command.size(), runs.find('\n', command.size()) - command.size());
  EXPECT_EQ(second_line.rfind("# scenario good_study, fingerprint ", 0), 0u) << second_line;
  for (const char* file : {"summary.csv", "timing.csv"}) {
    EXPECT_EQ(test::read_text(dir / "first" / file).rfind(command, 0), 0u) << file;
  }
  // Running the recorded command again gives the same files, byte for byte.
  std::vector<std::string> args;
  std::istringstream words(command.substr(std::string("# gpmpc ").size()));
  for (std::string w; words >> w;) args.push_back(w);
  args.insert(args.end(), {"-o", (dir / "again").string()});
  const auto again = test::cli(args);
  ASSERT_EQ(again.code, kExitSuccess) << again.err;
  for (const char* file : {"runs.csv", "summary.csv", "study.txt"}) {
    EXPECT_EQ(test::read_text(dir / "again" / file), test::read_text(dir / "first" / file)) << file;
  }
  // The project's CSV reader, and so `train` and `evaluate`, read past the comments.
  EXPECT_EQ(read_csv(dir / "first" / "runs.csv").rows.size(), 4u);
}

TEST(Study, KeptTrajectoriesAreTheSingleRunsCsvsByteForByte) {
  const auto dir = test::scratch_dir("study_trajectories");
  const auto r = test::cli({"run", scenario(), "--runs", "3", "--seed", "20", "--jobs", "2", "--keep-trajectories", "-o",
                            (dir / "study").string()});
  ASSERT_EQ(r.code, kExitSuccess) << r.err;
  for (int k = 0; k < 3; ++k) {
    const auto kept = dir / "study" / "trajectories" / ("run-" + std::to_string(k) + "-seed-" + std::to_string(20 + k) + ".csv");
    ASSERT_TRUE(std::filesystem::exists(kept)) << kept;
    const auto single = dir / ("single" + std::to_string(k) + ".csv");
    ASSERT_EQ(test::cli({"run", scenario(), "--seed", std::to_string(20 + k), "-o", single.string()}).code, 0);
    EXPECT_EQ(test::read_text(kept), test::read_text(single)) << k;
  }
  // Without the flag there are none, and runs.csv does not depend on it.
  ASSERT_EQ(test::cli({"run", scenario(), "--runs", "3", "--seed", "20", "-o", (dir / "plain").string()}).code, 0);
  EXPECT_FALSE(std::filesystem::exists(dir / "plain" / "trajectories"));
  EXPECT_EQ(test::read_text(dir / "plain" / "runs.csv"), test::read_text(dir / "study" / "runs.csv"));
}

/// Fails in do_step at communication point `fail_at` (a parameter, so a sweep sets it).
class FailsAtStep final : public Component {
 public:
  explicit FailsAtStep(std::string name) : Component(std::move(name)) {
    declare("fail_at", &fail_at_, Causality::parameter, Variability::fixed, "the step that fails");
    declare("y", &y_, Causality::output, Variability::discrete, "", "steps done");
  }
  std::string_view type_name() const override { return "fails_at_step"; }

 private:
  void on_do_step(double /*t*/, double /*h*/) override {
    if (steps_ == fail_at_) throw Error(ErrorCode::solver_error, "deliberate failure at step " + std::to_string(steps_));
    y_ = ++steps_;
  }
  std::int32_t fail_at_ = -1;
  std::int32_t steps_ = 0;
  double y_ = 0;
};

// A run that fails does not stop the study: it is reported with its seed and error,
// counted, the others' rows are kept, and the exit code is 2.
TEST(Study, AFailedRunIsReportedAndTheOthersAreKept) {
  const auto dir = test::scratch_dir("study_failures");
  Registry registry;
  register_builtin_components(registry);
  registry.add({"fails_at_step", "fails at a given step",
                [](std::string name, const StructuralValues&) { return std::make_unique<FailsAtStep>(std::move(name)); },
                {}});
  test::write_text(dir / "s.xml", "<scenario name=\"f\">\n  <experiment stop=\"0.2\" step=\"0.01\" seed=\"7\"/>\n"
                                  "  <component name=\"f\" type=\"fails_at_step\"/>\n"
                                  "  <component name=\"noise\" type=\"gaussian_noise\"/>\n"
                                  "  <metric name=\"e\" output=\"noise.w1\" reference=\"f.y\"/>\n</scenario>\n");
  StudyOptions o;
  o.scenario = (dir / "s.xml").string();
  o.runs = 2;
  o.jobs = 2;
  o.sweeps = {"f.fail_at=5,-1"};  // the first point's two runs fail, the second's complete
  o.directory = (dir / "out").string();
  std::ostringstream out, err;
  EXPECT_EQ(run_study(o, registry, out, err), kExitRunFailed);
  EXPECT_NE(err.str().find("run 0 (seed 7, f.fail_at=5) failed: "), std::string::npos) << err.str();
  EXPECT_NE(err.str().find("run 1 (seed 8, f.fail_at=5) failed: "), std::string::npos) << err.str();
  EXPECT_NE(err.str().find("deliberate failure at step 5"), std::string::npos) << err.str();
  EXPECT_NE(out.str().find("2 of 4 runs completed"), std::string::npos) << out.str();
  const auto rows = read_csv(dir / "out" / "runs.csv");
  ASSERT_EQ(rows.rows.size(), 2u);  // the completed runs, 2 and 3
  EXPECT_EQ(rows.rows[0][0], 2.0);
  EXPECT_EQ(rows.rows[1][0], 3.0);
}

TEST(Study, SweepPointsAreThePlainStudiesOfTheirValues) {
  const auto dir = test::scratch_dir("study_sweep");
  for (const char* jobs : {"1", "3"}) {
    const auto r = test::cli({"run", scenario(), "--runs", "2", "--sweep", "noise.sigma1=0.1,0.7", "--sweep",
                              "tctrl.kp_xy=2,4", "--jobs", jobs, "-o", (dir / jobs).string()});
    ASSERT_EQ(r.code, kExitSuccess) << r.err;
    EXPECT_NE(r.out.find("8 of 8 runs completed (seeds 3..4 at each of 4 sweep points"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("noise.sigma1=0.7 tctrl.kp_xy=2: 2 of 2 runs"), std::string::npos) << r.out;
  }
  for (const char* file : {"runs.csv", "summary.csv"}) {
    EXPECT_EQ(test::read_text(dir / "1" / file), test::read_text(dir / "3" / file)) << file;
  }
  const std::string header = without_provenance(test::read_text(dir / "1" / "runs.csv")).substr(0, 40);
  EXPECT_EQ(header.rfind("run,seed,noise.sigma1,tctrl.kp_xy,x_mse,", 0), 0u) << header;
  EXPECT_EQ(without_provenance(test::read_text(dir / "1" / "summary.csv")).rfind("noise.sigma1,tctrl.kp_xy,column,mean,", 0),
            0u);

  // Points in order, the first sweep slowest: (0.1, 2), (0.1, 4), (0.7, 2), (0.7, 4).
  const auto swept = rows_without(dir / "1" / "runs.csv", -1);
  ASSERT_EQ(swept.size(), 8u);
  int point = 0;
  for (const char* sigma : {"0.1", "0.7"}) {
    for (const char* kp : {"2", "4"}) {
      const auto plain_dir = dir / ("plain_" + std::to_string(point));
      const auto r = test::cli({"run", scenario(), "--runs", "2", "--set", std::string("noise.sigma1=") + sigma, "--set",
                                std::string("tctrl.kp_xy=") + kp, "-o", plain_dir.string()});
      ASSERT_EQ(r.code, kExitSuccess) << r.err;
      const auto plain = rows_without(plain_dir / "runs.csv", -1);
      ASSERT_EQ(plain.size(), 2u);
      for (std::size_t k = 0; k < 2; ++k) {
        // seed, then the swept values, then the same numbers
        const std::string& row = swept[static_cast<std::size_t>(point) * 2 + k];
        const std::string lead = plain[k].substr(0, plain[k].find(',') + 1) + sigma + "," + kp + ",";
        EXPECT_EQ(row, lead + plain[k].substr(plain[k].find(',') + 1)) << sigma << " " << kp << " run " << k;
      }
      ++point;
    }
  }
}

TEST(Study, BadSweepsAreRefusedBeforeAnyRun) {
  const auto dir = test::scratch_dir("study_sweep_bad");
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--sweep", "tctrl.kp_xy"}, "--sweep tctrl.kp_xy: expected component.variable=value1,value2,..."},
      {{"--sweep", "kp_xy=1,2"}, "--sweep kp_xy=1,2: expected component.variable=value1,value2,..."},
      {{"--sweep", "tctrl.kp_xy=1,,2"}, "--sweep tctrl.kp_xy=1,,2: an empty value"},
      {{"--sweep", "tctrl.kp_xy=1", "--sweep", "tctrl.kp_xy=2"}, "tctrl.kp_xy is already swept"},
      {{"--sweep", "tctrl.kp_xy=2,-1"}, "sweep point tctrl.kp_xy=-1: "},
      {{"--sweep", "tctrl.nothing=1"}, "sweep point tctrl.nothing=1: "},
  };
  for (const auto& [args, message] : cases) {
    std::vector<std::string> argv = {"run", scenario(), "-o", (dir / "out").string()};
    argv.insert(argv.end(), args.begin(), args.end());
    const auto r = test::cli(argv);
    EXPECT_EQ(r.code, kExitBadInput) << message;
    EXPECT_NE(r.err.find(message), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "out" / "runs.csv")) << message;
  }
}

// Progress (on a terminal, unless --quiet): one line per finished run, rewritten in
// place, the last ending the line; nothing when off.
TEST(Study, ProgressCountsTheRuns) {
  const auto dir = test::scratch_dir("study_progress");
  for (const bool progress : {true, false}) {
    StudyOptions o;
    o.scenario = scenario();
    o.runs = 3;
    o.jobs = 2;
    o.directory = (dir / (progress ? "on" : "off")).string();
    o.progress = progress;
    std::ostringstream out, err;
    ASSERT_EQ(run_study(o, test::builtin_registry(), out, err), kExitSuccess) << err.str();
    if (progress) {
      EXPECT_NE(err.str().find("\r1 of 3 runs done, about "), std::string::npos) << err.str();
      EXPECT_NE(err.str().find("\r3 of 3 runs done, about 0 s left"), std::string::npos) << err.str();
      EXPECT_EQ(err.str().back(), '\n');
    } else {
      EXPECT_EQ(err.str(), "");
    }
  }
}

// Shards (run --shard K/M) merged give the files of the whole study, byte for byte; a
// missing shard's runs are reported as failed; mixed or repeated shards are refused.
TEST(Study, MergedShardsAreTheWholeStudy) {
  const auto dir = test::scratch_dir("study_shards");
  const std::vector<std::string> base = {"run", scenario(), "--runs", "3", "--sweep", "tctrl.kp_xy=2,4", "--quiet"};
  auto with = [&](std::vector<std::string> extra) {
    auto v = base;
    v.insert(v.end(), extra.begin(), extra.end());
    return test::cli(v);
  };
  ASSERT_EQ(with({"-o", (dir / "whole").string()}).code, kExitSuccess);
  for (const char* k : {"0", "1", "2"}) {
    const auto r = with({"--shard", std::string(k) + "/3", "-o", (dir / ("shard" + std::string(k))).string()});
    ASSERT_EQ(r.code, kExitSuccess) << r.err;
    EXPECT_NE(r.out.find("2 of 2 runs completed"), std::string::npos) << r.out;
  }
  // More shards than runs: the extra one has nothing to do.
  const auto idle = with({"--shard", "7/8", "-o", (dir / "idle").string()});
  EXPECT_EQ(idle.code, kExitSuccess) << idle.err;
  EXPECT_NE(idle.out.find("shard 7 of 8 has no runs"), std::string::npos) << idle.out;

  const auto s = [&](const char* k) { return (dir / ("shard" + std::string(k))).string(); };
  const auto merged = test::cli({"merge", s("2"), s("0"), s("1"), "-o", (dir / "merged").string()});
  ASSERT_EQ(merged.code, kExitSuccess) << merged.err;
  for (const char* file : {"runs.csv", "summary.csv", "study.txt"}) {
    EXPECT_EQ(test::read_text(dir / "merged" / file), test::read_text(dir / "whole" / file)) << file;
  }
  EXPECT_EQ(rows_without(dir / "merged" / "timing.csv", -1).size(), 6u);

  const auto missing = test::cli({"merge", s("0"), s("2"), "-o", (dir / "partial").string()});
  EXPECT_EQ(missing.code, kExitRunFailed);
  EXPECT_NE(missing.err.find("run 1 (seed 4, tctrl.kp_xy=2) failed: not in any of the directories"), std::string::npos)
      << missing.err;
  EXPECT_NE(missing.out.find("4 of 6 runs completed"), std::string::npos) << missing.out;

  const auto twice = test::cli({"merge", s("0"), s("0"), "-o", (dir / "x").string()});
  EXPECT_EQ(twice.code, kExitBadInput);
  EXPECT_NE(twice.err.find("shard 0 is given twice"), std::string::npos) << twice.err;
  const auto other = test::cli({"merge", s("0"), (dir / "whole").string(), "-o", (dir / "x").string()});
  EXPECT_EQ(other.code, kExitBadInput);
  EXPECT_NE(other.err.find("another study than"), std::string::npos) << other.err;
  // The same scenario with another --set is another study.
  const auto changed = with({"--shard", "1/3", "--set", "noise.sigma1=0.2", "-o", (dir / "changed").string()});
  ASSERT_EQ(changed.code, kExitSuccess) << changed.err;
  const auto mixed = test::cli({"merge", s("0"), (dir / "changed").string(), s("2"), "-o", (dir / "x").string()});
  EXPECT_EQ(mixed.code, kExitBadInput);
  EXPECT_NE(mixed.err.find("another study than"), std::string::npos) << mixed.err;
  const auto none = test::cli({"merge", (dir / "nothing").string(), "-o", (dir / "x").string()});
  EXPECT_EQ(none.code, kExitBadInput);
  EXPECT_NE(none.err.find("study.txt' (is this a directory written by gpmpc run --runs?)"), std::string::npos)
      << none.err;
  for (const char* bad : {"3/3", "x", "1/0", "1", "-1/2"}) {
    const auto r = with({"--shard", bad, "-o", (dir / "x").string()});
    EXPECT_EQ(r.code, kExitBadInput) << bad;
    EXPECT_NE(r.err.find("--shard " + std::string(bad) + ": expected K/M with 0 <= K < M"), std::string::npos) << r.err;
  }
}

// The signed-rank p-value against closed forms and against a plain enumeration of the
// 2^n sign patterns written here (with ties and zero differences).
TEST(Wilcoxon, ExactPValuesMatchClosedFormsAndEnumeration) {
  const std::vector<double> zero(5, 0.0);
  // All five differences positive: P = 2 / 2^5.
  EXPECT_DOUBLE_EQ(wilcoxon_signed_rank_p(zero, {1, 2, 3, 4, 5}), 2.0 / 32);
  // Ranks 1, 3, 4, 5 positive, 2 negative: W- = 2; P(W- <= 2) = 3 / 32 ({}, {1}, {2}).
  EXPECT_DOUBLE_EQ(wilcoxon_signed_rank_p(zero, {1, -2, 3, 4, 5}), 6.0 / 32);
  EXPECT_DOUBLE_EQ(wilcoxon_signed_rank_p(zero, zero), 1.0);
  EXPECT_DOUBLE_EQ(wilcoxon_signed_rank_p({1, 2}, {2, 1}), 1.0);
  EXPECT_THROW((void)wilcoxon_signed_rank_p({1}, {1, 2}), Error);

  auto enumerate = [](const std::vector<double>& a, const std::vector<double>& b) {
    std::vector<double> d;
    for (std::size_t i = 0; i < a.size(); ++i) {
      if (b[i] != a[i]) d.push_back(b[i] - a[i]);
    }
    // mean ranks of |d| by counting: rank = #smaller + (#equal + 1) / 2
    std::vector<double> rank(d.size());
    for (std::size_t i = 0; i < d.size(); ++i) {
      double smaller = 0, equal = 0;
      for (double x : d) {
        smaller += std::abs(x) < std::abs(d[i]) ? 1 : 0;
        equal += std::abs(x) == std::abs(d[i]) ? 1 : 0;
      }
      rank[i] = smaller + (equal + 1) / 2;
    }
    double observed = 0;
    for (std::size_t i = 0; i < d.size(); ++i) observed += d[i] > 0 ? rank[i] : 0;
    double below = 0, above = 0;
    const std::size_t patterns = std::size_t{1} << d.size();
    for (std::size_t m = 0; m < patterns; ++m) {
      double w = 0;
      for (std::size_t i = 0; i < d.size(); ++i) w += (m >> i & 1) != 0 ? rank[i] : 0;
      below += w <= observed + 1e-9 ? 1 : 0;
      above += w >= observed - 1e-9 ? 1 : 0;
    }
    return std::min(1.0, 2 * std::min(below, above) / static_cast<double>(patterns));
  };
  Random r(5);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<double> a(12), b(12);
    for (std::size_t i = 0; i < a.size(); ++i) {
      a[i] = std::round(4 * r.normal());  // integers: ties and zero differences happen
      b[i] = std::round(4 * r.normal() + 0.5 * trial / 10.0);
    }
    // Sums of powers of two halves, summed in another order: equal to a few roundings.
    EXPECT_NEAR(wilcoxon_signed_rank_p(a, b), enumerate(a, b), 1e-12) << trial;
  }
}

// compare: each scenario flown under the same seeds; a scenario against itself has
// ratio 1 and p = 1, a noisier one has a larger x MSE at every seed (p = 2 / 2^N).
TEST(Compare, SideBySideWithRatiosAndPairedTests) {
  const auto dir = test::scratch_dir("compare");
  std::string noisier = test::read_text(scenario());
  const std::string from = "name=\"sigma1\" value=\"0.5\"";
  ASSERT_NE(noisier.find(from), std::string::npos);
  noisier.replace(noisier.find(from), from.size(), "name=\"sigma1\" value=\"0.8\"");
  const std::string name = "name=\"good_study\"";
  noisier.replace(noisier.find(name), name.size(), "name=\"noisier\"");
  test::write_text(dir / "noisier.xml", noisier);
  const auto r = test::cli({"compare", scenario(), (dir / "noisier.xml").string(), scenario(), "--runs", "6"});
  ASSERT_EQ(r.code, kExitSuccess) << r.err;
  EXPECT_NE(r.out.find("compare over seeds 3..8 (6 runs each"), std::string::npos) << r.out;
  std::istringstream lines(r.out);
  std::string line;
  bool seen = false;
  while (std::getline(lines, line)) {
    if (line.rfind("x MSE", 0) != 0) continue;
    seen = true;
    std::istringstream f(line.substr(5));
    std::string a_mean, pm1, a_std, b_mean, pm2, b_std, b_ratio, b_p, c_mean, pm3, c_std, c_ratio, c_p;
    f >> a_mean >> pm1 >> a_std >> b_mean >> pm2 >> b_std >> b_ratio >> b_p >> c_mean >> pm3 >> c_std >> c_ratio >> c_p;
    EXPECT_GT(std::stod(b_ratio), 1.5) << line;
    EXPECT_NEAR(std::stod(b_p), 2.0 / 64, 1e-4) << line;  // printed to 3 digits: "0.0312"
    EXPECT_EQ(c_ratio, "1.000");
    EXPECT_EQ(c_p, "1");
    EXPECT_EQ(a_mean, c_mean);
  }
  EXPECT_TRUE(seen) << r.out;
  const auto md = test::cli({"compare", scenario(), (dir / "noisier.xml").string(), "--runs", "2", "--markdown"});
  ASSERT_EQ(md.code, kExitSuccess) << md.err;
  EXPECT_NE(md.out.find("| metric | good_study mean +- std | noisier mean +- std | ratio | p |\n|---|---:|---:|---:|---:|"),
            std::string::npos)
      << md.out;
  const auto one = test::cli({"compare", scenario(), "--runs", "2"});
  EXPECT_EQ(one.code, kExitBadInput);
  EXPECT_NE(one.err.find("compare: expected at least two scenarios"), std::string::npos) << one.err;
}

TEST(Study, BadArgumentsAreRefused) {
  const auto dir = test::scratch_dir("study_bad");
  const auto zero = test::cli({"run", scenario(), "--runs", "0", "-o", dir.string()});
  EXPECT_EQ(zero.code, kExitBadInput);
  EXPECT_NE(zero.err.find("--runs: expected a whole number from 1 to 1000000000, got '0'"), std::string::npos) << zero.err;
  const auto negative = test::cli({"run", scenario(), "--runs", "-3", "-o", dir.string()});
  EXPECT_EQ(negative.code, kExitBadInput);
  const auto jobs = test::cli({"run", scenario(), "--runs", "2", "--jobs", "0", "-o", dir.string()});
  EXPECT_EQ(jobs.code, kExitBadInput);
  EXPECT_NE(jobs.err.find("--jobs: expected a whole number from 1 to 4096, got '0'"), std::string::npos) << jobs.err;
  const auto no_dir = test::cli({"run", scenario(), "--runs", "2"});
  EXPECT_EQ(no_dir.code, kExitBadInput);
  EXPECT_NE(no_dir.err.find("--runs needs -o DIRECTORY"), std::string::npos) << no_dir.err;
}

}  // namespace
}  // namespace gpmpc
