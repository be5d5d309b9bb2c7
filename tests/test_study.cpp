// `gpmpc run --runs`: each run is the single run of its seed, the tables do not depend
// on the number of threads, and bad arguments are refused.
#include <gtest/gtest.h>

#include <cstdlib>
#include <iomanip>

#include "cli_runner.hpp"
#include "components/csv.hpp"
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
  const std::string summary = test::read_text(dir / "study" / "summary.csv");
  EXPECT_EQ(summary.rfind("column,mean,std,min,median,max\nx_mse,", 0), 0u) << summary;
  const double logged = std::strtod(summary.c_str() + summary.find("x_mse,") + 6, nullptr);
  const double mean = runs.rows[0][2] / 3 + runs.rows[1][2] / 3 + runs.rows[2][2] / 3;
  EXPECT_NEAR(logged, mean, 1e-15 * std::abs(mean));  // the same three terms summed in the same order
}

TEST(Study, BadArgumentsAreRefused) {
  const auto dir = test::scratch_dir("study_bad");
  const auto zero = test::cli({"run", scenario(), "--runs", "0", "-o", dir.string()});
  EXPECT_EQ(zero.code, kExitBadInput);
  EXPECT_NE(zero.err.find("--runs 0: expected at least 1 run"), std::string::npos) << zero.err;
  const auto jobs = test::cli({"run", scenario(), "--runs", "2", "--jobs", "0", "-o", dir.string()});
  EXPECT_EQ(jobs.code, kExitBadInput);
  EXPECT_NE(jobs.err.find("--jobs 0: expected at least 1 job"), std::string::npos) << jobs.err;
  const auto no_dir = test::cli({"run", scenario(), "--runs", "2"});
  EXPECT_EQ(no_dir.code, kExitBadInput);
  EXPECT_NE(no_dir.err.find("--runs needs -o DIRECTORY"), std::string::npos) << no_dir.err;
}

}  // namespace
}  // namespace gpmpc
