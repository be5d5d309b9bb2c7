// The master algorithm: integer time, step order, coupling schemes, multi-rate
// periods, algebraic loops, failures and the CSV writer's all-or-partial output.
#include <gtest/gtest.h>

#include "components/master.hpp"
#include "components/recorders.hpp"
#include "test_components_fixtures.hpp"
#include "test_support.hpp"

namespace gpmpc {
namespace {

TEST(Master, TimeIsComputedFromTheStepCountWithoutDrift) {
  System system;
  system.add_component(std::make_unique<test::Clock>("clock"));
  Experiment e;
  e.start_time = 0.3;
  e.step_size = 0.1;
  e.stop_time = 1000.3;
  Master master(system, e);
  MemoryRecorder recorder({system.resolve("clock.y")});
  master.add_observer(recorder);
  ASSERT_TRUE(master.run().completed);
  ASSERT_EQ(recorder.times().size(), 10001u);
  double accumulated = 0.3;
  for (std::size_t n = 0; n < recorder.times().size(); ++n) {
    EXPECT_EQ(recorder.times()[n], 0.3 + static_cast<double>(n) * 0.1);
    if (n > 0) accumulated += 0.1;
  }
  // t += h would have drifted by many ulps; the master's time did not.
  EXPECT_NE(accumulated, recorder.times().back());
  EXPECT_EQ(recorder.times().back(), 0.3 + 10000 * 0.1);
}

TEST(Master, StopTimeMustBeAWholeNumberOfSteps) {
  System system;
  system.add_component(std::make_unique<test::Clock>("clock"));
  Experiment e;
  e.stop_time = 1.005;
  e.step_size = 0.01;
  EXPECT_THROW(Master(system, e), Error);
  e.stop_time = 1.0;
  e.step_size = -0.01;
  EXPECT_THROW(Master(system, e), Error);
}

/// clock -> a -> b, declared in the order b, a, clock.
struct Chain {
  test::CallLog log;
  System system;
  explicit Chain(double k = 2.0) {
    system.add_component(std::make_unique<test::Gain>("b", k, &log));
    system.add_component(std::make_unique<test::Gain>("a", k, &log));
    system.add_component(std::make_unique<test::Clock>("clock", &log));
    system.connect(system.resolve("clock.y"), system.resolve("a.u"));
    system.connect(system.resolve("a.y"), system.resolve("b.u"));
  }
};

TEST(Master, GaussSeidelStepsFeedthroughSourcesBeforeTheirSinks) {
  Chain chain;
  Experiment e;
  e.stop_time = 0.3;
  e.step_size = 0.1;
  Master master(chain.system, e);
  std::vector<std::string> order;
  for (auto i : master.step_order()) order.push_back(chain.system.component(i).instance_name());
  EXPECT_EQ(order, (std::vector<std::string>{"a", "b", "clock"}));
  MemoryRecorder recorder({chain.system.resolve("b.y")});
  master.add_observer(recorder);
  ASSERT_TRUE(master.run().completed);
  // b samples a's output of the same step: b.y after step n = 4 t_n.
  ASSERT_EQ(recorder.rows().size(), 4u);
  for (std::size_t n = 1; n < 4; ++n) {
    EXPECT_DOUBLE_EQ(recorder.rows()[n][0], 4 * 0.1 * static_cast<double>(n - 1));
  }
}

TEST(Master, JacobiDelaysEachFeedthroughConnectionByOneStep) {
  Chain chain;
  Experiment e;
  e.stop_time = 0.5;
  e.step_size = 0.1;
  e.coupling = CouplingScheme::jacobi;
  Master master(chain.system, e);
  MemoryRecorder recorder({chain.system.resolve("b.y")});
  master.add_observer(recorder);
  ASSERT_TRUE(master.run().completed);
  // a.y after step n = 2 t_n; b reads it one step late: b.y after step n = 4 t_{n-1}.
  for (std::size_t n = 2; n < recorder.rows().size(); ++n) {
    EXPECT_DOUBLE_EQ(recorder.rows()[n][0], 4 * 0.1 * static_cast<double>(n - 2));
  }
}

TEST(Master, AlgebraicLoopIsAnErrorNamingTheCycle) {
  System system;
  system.add_component(std::make_unique<test::Clock>("clock"));
  system.add_component(std::make_unique<test::Gain>("p"));
  system.add_component(std::make_unique<test::Gain>("q"));
  system.connect(system.resolve("p.y"), system.resolve("q.u"));
  system.connect(system.resolve("q.y"), system.resolve("p.u"));
  Experiment e;
  try {
    Master master(system, e);
    FAIL() << "expected an algebraic-loop error";
  } catch (const Error& error) {
    EXPECT_EQ(error.code(), ErrorCode::invalid_connection);
    const std::string what = error.what();
    EXPECT_NE(what.find("algebraic loop"), std::string::npos) << what;
    EXPECT_NE(what.find("p.y -> q.u"), std::string::npos) << what;
    EXPECT_NE(what.find("q.y -> p.u"), std::string::npos) << what;
  }
  // The same structure under Jacobi is no loop: every value is one step old.
  e.coupling = CouplingScheme::jacobi;
  EXPECT_NO_THROW(Master(system, e));
}

TEST(Master, ComponentsWithLongerPeriodsStepLessOftenWithTheirPeriod) {
  test::CallLog log;
  System system;
  system.add_component(std::make_unique<test::Clock>("fast", &log), 1);
  system.add_component(std::make_unique<test::Clock>("slow", &log), 3);
  Experiment e;
  e.stop_time = 0.6;
  e.step_size = 0.1;
  Master master(system, e);
  ASSERT_TRUE(master.run().completed);
  std::vector<std::string> slow;
  for (const auto& entry : log) {
    if (entry.rfind("slow", 0) == 0) slow.push_back(entry);
  }
  EXPECT_EQ(slow, (std::vector<std::string>{"slow@0+0.30000000000000004", "slow@0.30000000000000004+0.30000000000000004"}));
  // 0.6 s is not a whole number of periods of 0.4 s.
  System other;
  other.add_component(std::make_unique<test::Clock>("c"), 4);
  EXPECT_THROW(Master(other, e), Error);
}

TEST(Master, ConnectionRulesNameBothEnds) {
  System system;
  system.add_component(std::make_unique<test::Gain>("p"));
  system.add_component(std::make_unique<test::Gain>("q"));
  system.add_component(std::make_unique<test::Clock>("c"));
  auto message = [&](const char* from, const char* to) {
    try {
      system.connect(system.resolve(from), system.resolve(to));
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::invalid_connection);
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_NE(message("p.u", "q.u").find("source 'p.u' is an input"), std::string::npos);
  EXPECT_NE(message("p.y", "q.y").find("target 'q.y' is an output"), std::string::npos);
  EXPECT_NE(message("p.y", "q.k").find("causality mismatch: target 'q.k' is a parameter"), std::string::npos);
  EXPECT_NE(message("p.count", "q.u").find("source 'p.count' is a local"), std::string::npos);
  system.connect(system.resolve("c.y"), system.resolve("q.u"));
  EXPECT_NE(message("p.y", "q.u").find("input 'q.u' is already connected (from 'c.y')"), std::string::npos);
  EXPECT_THROW((void)system.resolve("nobody.y"), Error);
  EXPECT_EQ(system.unconnected_inputs().size(), 1u);  // p.u
}

TEST(Master, AFailingComponentEndsTheRunWithAReportAndAPartialCsv) {
  const auto dir = test::scratch_dir("master_failure");
  System system;
  system.add_component(std::make_unique<test::Clock>("clock"));
  system.add_component(std::make_unique<test::Failing>("bad", 5));
  Experiment e;
  e.stop_time = 1.0;
  e.step_size = 0.01;
  Master master(system, e);
  const auto csv_path = dir / "out.csv";
  {
    std::ofstream stale(csv_path);
    stale << "an older complete run\n";
  }
  CsvWriter csv(csv_path, {system.resolve("clock.y"), system.resolve("bad.y")});
  master.add_observer(csv);
  const auto report = master.run();
  EXPECT_FALSE(report.completed);
  EXPECT_EQ(report.steps_done, 5);
  EXPECT_EQ(report.failure_code, ErrorCode::solver_error);
  EXPECT_NE(report.failure.find("t = 0.05"), std::string::npos) << report.failure;
  EXPECT_NE(report.failure.find("component 'bad'"), std::string::npos) << report.failure;
  EXPECT_NE(report.failure.find("deliberate failure"), std::string::npos) << report.failure;
  // The earlier file is untouched (nothing is removed before the work succeeds); this
  // run's rows are in the partial file beside it.
  EXPECT_EQ(test::read_text(csv_path), "an older complete run\n");
  EXPECT_EQ(test::partial_files(csv_path), std::vector<std::filesystem::path>{csv.partial_path()});
  const auto partial = test::read_text(csv.partial_path());
  EXPECT_EQ(std::count(partial.begin(), partial.end(), '\n'), 1 + 6);  // header + t0 + 5 steps
  EXPECT_EQ(system.component(0).state(), LifecycleState::terminated);
  EXPECT_EQ(system.component(1).state(), LifecycleState::error);
}

TEST(Master, CsvHasTimeThenEachVariableAtRoundTripPrecision) {
  const auto dir = test::scratch_dir("master_csv");
  System system;
  system.add_component(std::make_unique<test::Clock>("clock"));
  system.add_component(std::make_unique<test::Gain>("g", 1.0 / 3.0));
  system.connect(system.resolve("clock.y"), system.resolve("g.u"));
  Experiment e;
  e.stop_time = 0.2;
  e.step_size = 0.1;
  Master master(system, e);
  CsvWriter csv(dir / "out.csv", {system.resolve("g.y"), system.resolve("g.count")});
  master.add_observer(csv);
  ASSERT_TRUE(master.run().completed);
  EXPECT_EQ(test::read_text(dir / "out.csv"),
            "time,g.y,g.count\n0,0,0\n0.1,0,1\n0.2,0.03333333333333333,2\n");
}

}  // namespace
}  // namespace gpmpc
