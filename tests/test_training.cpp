// The evidence multi-start: more starts never give a worse optimum, a start that screens
// best but converges badly (a trap) does not decide the result, the default setting
// reaches a long multi-start's evidence, and each target's training report is right and
// survives the model file.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>

#include "components/error.hpp"
#include "components/random.hpp"
#include "controllers/gp/gp_model.hpp"
#include "controllers/gp/model_file.hpp"
#include "controllers/gp/training.hpp"
#include "test_support.hpp"

namespace gpmpc::gp {
namespace {

struct Data {
  Matrix X;
  Vector y;
  std::uint64_t seed = 1;  ///< of the training's spread starts
};

// y = sin(x0) + amp sin(fast x0) + 0.05 noise, x0 ~ U[0, 4], with an irrelevant x1 ~
// U[0, 1]. Its evidence has two kinds of basin: smooth with the fast part as noise, and
// short lengthscales with the noise at its true 0.05, far better.
Data two_scales(std::uint64_t seed, double fast, double amp, Eigen::Index n = 120) {
  Random r(seed);
  Data d{Matrix(n, 2), Vector(n), seed};
  for (Eigen::Index i = 0; i < n; ++i) {
    d.X(i, 0) = 4 * r.uniform();
    d.X(i, 1) = r.uniform();
    d.y(i) = std::sin(d.X(i, 0)) + amp * std::sin(fast * d.X(i, 0)) + 0.05 * r.normal();
  }
  return d;
}

// A smooth function of three inputs with mild noise: one broad basin.
Data smooth(std::uint64_t seed, Eigen::Index n = 150) {
  Random r(seed);
  Data d{Matrix(n, 3), Vector(n), seed};
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < 3; ++j) d.X(i, j) = -2 + 4 * r.uniform();
    d.y(i) = std::sin(1.5 * d.X(i, 0)) + 0.3 * d.X(i, 1) * d.X(i, 2) + 0.02 * r.normal();
  }
  return d;
}

TrainingResult train(const Data& d, int restarts, int converged = TrainingOptions{}.converged_candidates,
                     double lengthscale_prior_sd = 0) {
  TrainingOptions o;
  o.restarts = restarts;
  o.lengthscale_prior_sd = lengthscale_prior_sd;
  o.converged_candidates = converged;
  o.seed = d.seed;
  return train_hyperparameters(PairwiseDifferences(d.X), d.X, d.y, o);
}

// The optimised objective at the result: the best converged start's value.
double best_objective(const TrainingResult& r) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& s : r.starts) {
    if (s.converged) best = std::min(best, s.final_objective);
  }
  return best;
}

TEST(TrainingMultiStart, TheScreeningTrapExistsAndDoesNotDecide) {
  const Data d = two_scales(6, 30, 0.3);
  // Every start converged: the start that screens best ends far below the best one.
  const auto all = train(d, 8, 8);
  std::size_t screened_best = 0;
  for (std::size_t k = 1; k < all.starts.size(); ++k) {
    if (all.starts[k].screened_objective < all.starts[screened_best].screened_objective) screened_best = k;
  }
  const double trap = all.starts[screened_best].final_objective;
  EXPECT_GT(trap - best_objective(all), 10.0) << "the data set must hold a trap (start " << screened_best << ")";
  // Converging only the best screened start (the old rule) would return `trap`; the
  // default setting does not.
  const auto standard = train(d, kDefaultRestarts);
  EXPECT_LT(best_objective(standard), trap - 10.0);
}

TEST(TrainingMultiStart, EvidenceNeverFallsAsStartsAreAdded) {
  for (const auto& [name, d] : {std::pair{"trap", two_scales(6, 30, 0.3)}, std::pair{"two scales", two_scales(11, 15, 0.1)},
                                std::pair{"smooth", smooth(3)}}) {
    TrainingResult previous;
    for (int R = 1; R <= 8; ++R) {
      const auto r = train(d, R);
      ASSERT_EQ(r.starts.size(), static_cast<std::size_t>(R));
      if (R > 1) {
        // By construction: the first R - 1 starts are decided and run exactly as before,
        // so the best of them can only be joined by a better one.
        for (std::size_t k = 0; k + 1 < r.starts.size(); ++k) {
          EXPECT_EQ(r.starts[k].converged, previous.starts[k].converged) << name << " R=" << R << " start " << k;
          EXPECT_EQ(r.starts[k].final_objective, previous.starts[k].final_objective) << name << " R=" << R;
          EXPECT_EQ(r.starts[k].log_evidence, previous.starts[k].log_evidence) << name << " R=" << R;
        }
        EXPECT_GE(r.log_marginal_likelihood, previous.log_marginal_likelihood) << name << " R=" << R;
      }
      previous = r;
    }
  }
}

TEST(TrainingMultiStart, WithTheLengthscalePriorThePosteriorNeverFallsAsStartsAreAdded) {
  // MAP training chooses by the posterior (evidence + log prior), so that is what is
  // monotone in R by the same construction.
  for (const auto& [name, d] : {std::pair{"trap", two_scales(6, 30, 0.3)}, std::pair{"smooth", smooth(3)}}) {
    TrainingResult previous;
    for (int R = 1; R <= 8; ++R) {
      const auto r = train(d, R, TrainingOptions{}.converged_candidates, 0.7);
      if (R > 1) {
        for (std::size_t k = 0; k + 1 < r.starts.size(); ++k) {
          EXPECT_EQ(r.starts[k].final_objective, previous.starts[k].final_objective) << name << " R=" << R;
        }
        EXPECT_LE(best_objective(r), best_objective(previous)) << name << " R=" << R;
      }
      // The result is the start of the best posterior, not of the best evidence.
      double chosen = std::numeric_limits<double>::quiet_NaN();
      for (const auto& s : r.starts) {
        if (s.converged && s.log_evidence == r.log_marginal_likelihood) chosen = s.final_objective;
      }
      EXPECT_EQ(chosen, best_objective(r)) << name << " R=" << R;
      EXPECT_EQ(r.objective, best_objective(r)) << name << " R=" << R;
      previous = r;
    }
  }
}

TEST(TrainingMultiStart, TheDefaultReachesTheEvidenceOfFiftyStarts) {
  // 50 starts, all converged, is the reference. On this family the default of 6 starts
  // reaches it within 0.1 nats on all 120 data sets, the 3 of before missed it on 3
  // (seeds 1-20, fast = 10, 15, 30, amp = 0.3, 0.5; README, "Training"); these are the
  // first seeds of one frequency, not picked by outcome.
  for (const auto& [name, d] : {std::pair{"smooth 3", smooth(3)}, std::pair{"smooth 4", smooth(4)},
                                std::pair{"trap", two_scales(6, 30, 0.3)}, std::pair{"seed 1", two_scales(1, 15, 0.3)},
                                std::pair{"seed 2", two_scales(2, 15, 0.3)}, std::pair{"seed 3", two_scales(3, 15, 0.3)}}) {
    const auto reference = train(d, 50, 50);
    const auto standard = train(d, kDefaultRestarts);
    // 0.1 nats: the issue's bound; the optimiser's own tolerances move log ML by < 1e-3.
    EXPECT_GE(standard.log_marginal_likelihood, reference.log_marginal_likelihood - 0.1) << name;
  }
}

TEST(TrainingMultiStart, ThreadsDoNotChangeTheModel) {
  const Data a = two_scales(2, 15, 0.3), b = smooth(5, 120);
  Matrix X(120, 2), Y(120, 3);
  X = a.X;
  Y.col(0) = a.y;
  Y.col(1) = b.y;
  Y.col(2) = a.y.array().square().matrix();
  auto fit = [&](int threads) {
    TrainingOptions o;
    o.threads = threads;
    std::vector<TrainingResult> r;
    (void)GpModel::train({"a", "b"}, {"f", "g", "h"}, X, Y, Scaling::standard, o, &r);
    return r;
  };
  const auto one = fit(1), two = fit(2), many = fit(7);
  for (std::size_t t = 0; t < one.size(); ++t) {
    EXPECT_EQ(one[t].hyper.pack(), two[t].hyper.pack()) << t;
    EXPECT_EQ(one[t].hyper.pack(), many[t].hyper.pack()) << t;
    EXPECT_EQ(one[t].log_marginal_likelihood, two[t].log_marginal_likelihood) << t;
    // The runs of a target run on several threads at once: every start's record and the
    // evaluation count are the same too.
    for (const auto* other : {&two, &many}) {
      const auto& r = (*other)[t];
      EXPECT_EQ(one[t].evaluations, r.evaluations) << t;
      ASSERT_EQ(one[t].starts.size(), r.starts.size()) << t;
      for (std::size_t k = 0; k < r.starts.size(); ++k) {
        EXPECT_EQ(one[t].starts[k].screened_objective, r.starts[k].screened_objective) << t << " start " << k;
        EXPECT_EQ(one[t].starts[k].converged, r.starts[k].converged) << t << " start " << k;
        EXPECT_EQ(one[t].starts[k].final_objective, r.starts[k].final_objective) << t << " start " << k;
        EXPECT_EQ(one[t].starts[k].log_evidence, r.starts[k].log_evidence) << t << " start " << k;
      }
    }
  }
}

TEST(TrainingMultiStart, AFailingTargetsErrorComesBackWhateverTheThreads) {
  const Data a = two_scales(2, 15, 0.3), b = smooth(5, 120);
  const Matrix X = a.X;
  const Vector ya = a.y, yb = b.y;
  auto full = [&X](const Vector& y) {
    return [&X, &y] {
      auto d = std::make_shared<PairwiseDifferences>(X);
      auto w = std::make_shared<EvidenceWorkspace>(X.rows());
      return NegativeEvidence([d, w, &y](const Vector& theta, Vector* g) { return w->evaluate(*d, y, theta, g); });
    };
  };
  // Target 1 throws from its 30th evaluation on: after its screening, inside a run.
  auto calls = std::make_shared<std::atomic<int>>(0);
  auto failing = [&X, &yb, calls] {
    auto w = std::make_shared<EvidenceWorkspace>(X.rows());
    auto d = std::make_shared<PairwiseDifferences>(X);
    return NegativeEvidence([d, w, &yb, calls](const Vector& theta, Vector* g) {
      if (++*calls >= 30) throw Error(ErrorCode::solver_error, "evidence failed on purpose");
      return w->evaluate(*d, yb, theta, g);
    });
  };
  for (const int threads : {1, 2, 5}) {
    calls->store(0);
    const std::vector<TrainingProblem> problems = {{full(ya), &X, &ya, TrainingOptions{}},
                                                   {failing, &X, &yb, TrainingOptions{}},
                                                   {full(ya), &X, &ya, TrainingOptions{}}};
    try {
      (void)train_hyperparameters(problems, threads);
      ADD_FAILURE() << "no error with " << threads << " threads";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("evidence failed on purpose"), std::string::npos) << e.what();
    }
  }
  // An objective that is never finite fails every start, with one message.
  const std::vector<TrainingProblem> hopeless = {
      {[] {
         return NegativeEvidence([](const Vector& theta, Vector* g) {
           if (g != nullptr) *g = Vector::Zero(theta.size());
           return std::numeric_limits<double>::quiet_NaN();
         });
       },
       &X, &ya, TrainingOptions{}}};
  try {
    (void)train_hyperparameters(hopeless, 2);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("failed from every start"), std::string::npos) << e.what();
  }
}

TEST(TrainingReport, NamesTheActiveBoundAndProjectsTheGradient) {
  // Samples of a smooth function with noise 1e-3 std(y), trained with a noise floor of
  // 1e-2 std(y): the noise stops at its floor, where the evidence still wants it lower.
  Random r(4);
  Matrix X(40, 1);
  Matrix Y(40, 1);
  for (Eigen::Index i = 0; i < 40; ++i) {
    X(i, 0) = -3 + 6 * r.uniform();
    Y(i, 0) = std::sin(X(i, 0)) + 7e-4 * r.normal();
  }
  TrainingOptions o;
  o.noise_floor = 1e-2;
  std::vector<TrainingResult> results;
  const auto model = GpModel::train({"x"}, {"f"}, X, Y, Scaling::standard, o, &results);
  const auto& t = results[0];
  ASSERT_EQ(t.bounds.size(), 3U);
  EXPECT_EQ(t.bounds[2], BoundState::lower);
  EXPECT_EQ(t.bounds[0], BoundState::inside);
  // The raw gradient on log sn is positive (lower noise would raise the evidence); the
  // projected norm leaves that component out and is small at the optimum.
  const Matrix Xs = model.input_scaling().to_scaled(X);
  const Matrix Ys = model.target_scaling().to_scaled(Y);
  Vector g;
  (void)negative_log_marginal_likelihood(PairwiseDifferences(Xs), Ys.col(0), t.hyper.pack(), &g);
  EXPECT_GT(g(2), 1e-3);
  // 1e-2: L-BFGS stops on ftol 1e-8 relative of a value of order 100.
  EXPECT_LT(t.projected_gradient_norm, 1e-2);
  const auto& report = model.training_reports().at(0);
  EXPECT_EQ(report.active_bounds, std::vector<std::string>{"sn=lower"});
  EXPECT_EQ(report.log_evidence, t.log_marginal_likelihood);
  EXPECT_EQ(report.starts, kDefaultRestarts);
  EXPECT_GE(report.converged_starts, 1);
}

TEST(TrainingReport, SurvivesTheModelFileAndIsReadStrictly) {
  const Data d = smooth(6, 60);
  const auto model = GpModel::train({"a", "b", "c"}, {"f"}, d.X, d.y, Scaling::minmax, TrainingOptions{});
  const auto dir = test::scratch_dir("training_report");
  const auto path = dir / "m.xml";
  write_model(model, path);
  const auto back = read_model(path);
  ASSERT_EQ(back.training_reports().size(), 1U);
  const auto& a = model.training_reports()[0];
  const auto& b = back.training_reports()[0];
  EXPECT_EQ(a.log_evidence, b.log_evidence);
  EXPECT_EQ(a.gradient_norm, b.gradient_norm);
  EXPECT_EQ(a.starts, b.starts);
  EXPECT_EQ(a.converged_starts, b.converged_starts);
  EXPECT_EQ(a.active_bounds, b.active_bounds);
  EXPECT_EQ(b.evidence_rows, 0);  // trained on its own rows: no attribute, 0

  std::ifstream in(path);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto at = text.find("<training log_evidence");
  ASSERT_NE(at, std::string::npos);
  const auto end = text.find("/>", at) + 2;
  auto with = [&](const std::string& element) {
    std::string t = text;
    t.replace(at, end - at, element);
    const auto p = dir / "bad.xml";
    std::ofstream(p) << t;
    return p;
  };
  const std::string good_rest = R"( starts="3" converged_starts="2" active_bounds=""/>)";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"(<training log_evidence="1" gradient_norm="-1")" + good_rest, "gradient_norm: -1 must not be negative"},
      {R"(<training log_evidence="x" gradient_norm="1")" + good_rest, "log_evidence: 'x' is not a finite number"},
      {R"(<training log_evidence="1" gradient_norm="1" starts="2" converged_starts="3" active_bounds=""/>)",
       "converged_starts=3 exceeds starts=2"},
      {R"(<training log_evidence="1" gradient_norm="1" starts="-2" converged_starts="0" active_bounds=""/>)",
       "starts=\"-2\": expected a whole number from 0 to 1000000"},
      {R"(<training log_evidence="1" gradient_norm="1")" + good_rest + R"(<training log_evidence="1" gradient_norm="1")" +
           good_rest,
       "a <target> has one <training> report at most"},
      {R"(<training log_evidence="1" gradient_norm="1" starts="3" converged_starts="2" active_bounds="" )"
       R"(evidence_rows="0"/>)",
       "evidence_rows=\"0\": expected the rows the evidence was fitted on, at least 1"},
      {R"(<training log_evidence="1" gradient_norm="1" starts="3" converged_starts="2" active_bounds="" )"
       R"(evidence_rows="many"/>)",
       "evidence_rows=\"many\": expected a whole number from 0 to 1000000"},
  };
  for (const auto& [element, message] : cases) {
    try {
      (void)read_model(with(element));
      ADD_FAILURE() << "accepted " << element;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("bad.xml:"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace gpmpc::gp
