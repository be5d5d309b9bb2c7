// Output files: no command destroys a file it was not asked to replace, writes through
// a predictable name, replaces anything but a regular file, or reports success on a
// write that failed (issue 10, section 1). Each case was seen on main before the fix.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <string>

#include "cli_runner.hpp"
#include "components/error.hpp"
#include "components/fmi/fmu_archive.hpp"
#include "components/recorders.hpp"
#include "test_support.hpp"

namespace gpmpc {
namespace {

using test::cli;

std::filesystem::path copy_scenario(const std::string& name, const std::filesystem::path& dir) {
  const auto target = dir / name;
  std::filesystem::copy_file(test::scenario_path(name), target);
  return target;
}

/// Runs `body` with the file size limit at `bytes` and SIGXFSZ ignored (as the gpmpc
/// executable ignores it), so that writes past the limit fail with EFBIG.
template <class F>
void with_file_size_limit(rlim_t bytes, F&& body) {
  rlimit old{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  const auto previous_handler = std::signal(SIGXFSZ, SIG_IGN);
  rlimit limited = old;
  limited.rlim_cur = bytes;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &limited), 0);
  body();
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &old), 0);
  std::signal(SIGXFSZ, previous_handler);
}

TEST(OutputFiles, RunRefusesToOverwriteItsOwnScenario) {
  const auto dir = test::scratch_dir("out_same_file");
  for (const char* name : {"good_minimal.xml", "fail_solver.xml"}) {
    SCOPED_TRACE(name);
    const auto scenario = copy_scenario(name, dir);
    const auto before = test::read_text(scenario);
    const auto r = cli({"run", scenario.string(), "-q", "-o", scenario.string()});
    EXPECT_EQ(r.code, kExitBadInput) << r.err;
    EXPECT_NE(r.err.find("is the same file as the input '" + scenario.string() + "'"), std::string::npos) << r.err;
    EXPECT_EQ(r.out.find("run completed"), std::string::npos) << "refused before any work";
    EXPECT_EQ(test::read_text(scenario), before);
    EXPECT_TRUE(test::partial_files(scenario).empty());
  }
  // Through another spelling of the same path, too.
  const auto scenario = dir / "good_minimal.xml";
  const auto r = cli({"run", scenario.string(), "-q", "-o", (dir / "." / "good_minimal.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput) << r.err;
}

TEST(OutputFiles, RunRefusesToOverwriteTheModelItsControllerReads) {
  const auto dir = test::scratch_dir("out_model_input");
  // The scenario with its models beside it, as a user would lay them out.
  auto text = test::read_text(test::scenario_path("good_step_gpmpc.xml"));
  for (const char* m : {"translation.xml", "rotation.xml"}) {
    const std::string shipped = "../../../scenarios/models/" + std::string(m);
    const auto at = text.find(shipped);
    ASSERT_NE(at, std::string::npos) << shipped;
    text.replace(at, shipped.size(), m);
    std::filesystem::copy_file(test::source_dir() / "scenarios" / "models" / m, dir / m);
  }
  const auto scenario = dir / "step.xml";
  test::write_text(scenario, text);
  const auto model = dir / "rotation.xml";
  const auto before = test::read_text(model);
  const auto r = cli({"run", scenario.string(), "-q", "-o", model.string()});
  EXPECT_EQ(r.code, kExitBadInput) << r.err;
  EXPECT_NE(r.err.find("is the same file as the input '" + model.string() + "'"), std::string::npos) << r.err;
  EXPECT_EQ(test::read_text(model), before);
}

TEST(OutputFiles, TrainAndPredictRefuseTheirInputsAndAMissingDirectoryBeforeWorking) {
  const auto dir = test::scratch_dir("out_train");
  std::string data = "a,b,d_a\n";
  for (int i = 0; i < 30; ++i) data += std::to_string(0.1 * i) + "," + std::to_string(0.05 * i * i) + "," + std::to_string(0.01 * i) + "\n";
  const auto csv = dir / "data.csv";
  test::write_text(csv, data);
  auto r = cli({"train", csv.string(), "--inputs", "a,b", "--targets", "d_a", "--period", "0.01", "-o", csv.string()});
  EXPECT_EQ(r.code, kExitBadInput) << r.err;
  EXPECT_NE(r.err.find("same file as the input"), std::string::npos) << r.err;
  EXPECT_EQ(test::read_text(csv), data);
  // A directory that does not exist is found before the training, not after it.
  r = cli({"train", csv.string(), "--inputs", "a,b", "--targets", "d_a", "--period", "0.01", "-o",
           (dir / "nodir" / "m.xml").string()});
  EXPECT_EQ(r.code, kExitBadInput) << r.err;
  EXPECT_NE(r.err.find("does not exist"), std::string::npos) << r.err;
  EXPECT_EQ(r.out.find("log ML"), std::string::npos) << "no training happened: " << r.out;
  // A model to predict with, then predict onto its own points file and onto the model.
  const auto model = dir / "m.xml";
  ASSERT_EQ(cli({"train", csv.string(), "--inputs", "a,b", "--targets", "d_a", "--period", "0.01", "-o", model.string()}).code, 0);
  for (const auto& target : {csv, model}) {
    const auto before = test::read_text(target);
    r = cli({"predict", model.string(), csv.string(), "-o", target.string()});
    EXPECT_EQ(r.code, kExitBadInput) << r.err;
    EXPECT_EQ(test::read_text(target), before);
  }
}

TEST(OutputFiles, OnlyRegularFilesAreReplaced) {
  const auto dir = test::scratch_dir("out_special");
  const auto scenario = copy_scenario("good_minimal.xml", dir);
  const auto fifo = dir / "fifo";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  const auto empty_dir = dir / "empty";
  std::filesystem::create_directory(empty_dir);
  const auto link_to_fifo = dir / "link";
  std::filesystem::create_symlink(fifo, link_to_fifo);
  for (const auto& target : {fifo, empty_dir, link_to_fifo, std::filesystem::path("/dev/null")}) {
    SCOPED_TRACE(target.string());
    const auto r = cli({"run", scenario.string(), "-q", "-o", target.string()});
    EXPECT_EQ(r.code, kExitBadInput) << r.err;
    EXPECT_EQ(r.out.find("run completed"), std::string::npos) << "refused up front, not after the run";
    EXPECT_TRUE(test::partial_files(target).empty());
  }
  EXPECT_TRUE(std::filesystem::is_fifo(fifo));
  EXPECT_TRUE(std::filesystem::is_directory(empty_dir));
  EXPECT_TRUE(std::filesystem::is_symlink(link_to_fifo));
  EXPECT_TRUE(std::filesystem::is_character_file("/dev/null"));
  EXPECT_NE(cli({"run", scenario.string(), "-q", "-o", empty_dir.string()}).err.find("it is a directory"),
            std::string::npos);
}

TEST(OutputFiles, APredictablePartialNameIsNeverFollowed) {
  const auto dir = test::scratch_dir("out_symlink");
  const auto scenario = copy_scenario("good_minimal.xml", dir);
  const auto victim = dir / "victim.txt";
  test::write_text(victim, "precious\n");
  const auto out = dir / "out.csv";
  std::filesystem::create_symlink(victim, dir / "out.csv.partial");
  const auto r = cli({"run", scenario.string(), "-q", "-o", out.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(test::read_text(victim), "precious\n");
  EXPECT_EQ(test::read_text(out).substr(0, 13), "time,plant.z\n");
  EXPECT_TRUE(test::partial_files(out).empty());
}

TEST(OutputFiles, AFailedRunKeepsTheEarlierFileAndItsOwnRowsBesideIt) {
  const auto dir = test::scratch_dir("out_keep");
  const auto scenario = copy_scenario("fail_solver.xml", dir);
  const auto out = dir / "result.csv";
  test::write_text(out, "an earlier, complete result\n");
  const auto r = cli({"run", scenario.string(), "-q", "-o", out.string()});
  EXPECT_EQ(r.code, kExitRunFailed) << r.err;
  EXPECT_EQ(test::read_text(out), "an earlier, complete result\n");
  const auto partial = test::partial_files(out);
  ASSERT_EQ(partial.size(), 1u);
  EXPECT_NE(r.err.find(partial[0].string()), std::string::npos) << r.err;
  // Created as an output is (0666 less the umask), not mkstemp's 0600.
  struct stat st {};
  ASSERT_EQ(stat(partial[0].c_str(), &st), 0);
  const mode_t mask = umask(0);
  umask(mask);
  EXPECT_EQ(st.st_mode & 0777, 0666 & ~mask);
}

TEST(OutputFiles, EveryWriteErrorIsAnErrorIncludingTheOneAtClose) {
  const auto dir = test::scratch_dir("out_fsize");
  const auto scenario = copy_scenario("good_minimal.xml", dir);
  const auto out = dir / "big.csv";
  // The run writes about 10 kB; stdio buffers 4 kB, so the limit shows at a write or the close.
  test::CliResult r{};
  with_file_size_limit(1024, [&] { r = cli({"run", scenario.string(), "-q", "-o", out.string()}); });
  EXPECT_NE(r.code, 0) << r.out;
  EXPECT_EQ(r.out.find("wrote"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("File too large"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(out));
  // The one-shot writer (models, FMUs) leaves nothing behind.
  const auto model = dir / "m.xml";
  std::string error;
  with_file_size_limit(100, [&] {
    try {
      write_output_file(model, "model file", std::string(20000, 'x'));
    } catch (const Error& e) {
      error = e.what();
    }
  });
  EXPECT_NE(error.find("File too large"), std::string::npos) << error;
  EXPECT_FALSE(std::filesystem::exists(model));
  EXPECT_TRUE(test::partial_files(model).empty());
}

TEST(OutputFiles, StandardOutputIsWrittenInPlace) {
  const auto dir = test::scratch_dir("out_stdout");
  const auto captured = dir / "stdout.txt";
  std::fflush(stdout);
  const int saved = dup(STDOUT_FILENO);
  const int fd = open(captured.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  ASSERT_GE(fd, 0);
  ASSERT_GE(dup2(fd, STDOUT_FILENO), 0);
  close(fd);
  for (const char* name : {"-", "/dev/stdout"}) {
    PartialFile file(name, "test output");
    file.write(std::string("to ") + name + "\n");
    file.finish(true);
  }
  std::fflush(stdout);
  dup2(saved, STDOUT_FILENO);
  close(saved);
  EXPECT_EQ(test::read_text(captured), "to -\nto /dev/stdout\n");
}

TEST(OutputFiles, CollectRefusesTwoDatasetsOfOneName) {
  const auto dir = test::scratch_dir("out_datasets");
  auto text = test::read_text(test::source_dir() / "scenarios" / "collect_lorenz.xml");
  const auto at = text.find("<dataset name=\"rotation\"");
  ASSERT_NE(at, std::string::npos);
  text.replace(at, std::string("<dataset name=\"rotation\"").size(), "<dataset name=\"translation\"");
  const auto scenario = dir / "twice.xml";
  test::write_text(scenario, text);
  const auto r = cli({"collect", scenario.string(), "-o", (dir / "data").string()});
  EXPECT_EQ(r.code, kExitBadInput) << r.err;
  EXPECT_NE(r.err.find("dataset 'translation' is declared twice"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "data" / "translation.csv"));
}

std::vector<std::filesystem::path> unpacked_fmus(const std::filesystem::path& tmp) {
  std::vector<std::filesystem::path> found;
  for (const auto& e : std::filesystem::directory_iterator(tmp)) {
    if (e.path().filename().string().rfind("gpmpc-fmu-", 0) == 0) found.push_back(e.path());
  }
  return found;
}

// A run importing an FMU, ended by SIGTERM or SIGINT while it flies: the unpacked FMU
// is removed, and the process still ends by that signal.
TEST(OutputFiles, AnInterruptedImportLeavesNoUnpackedFmuBehind) {
  const auto dir = test::scratch_dir("out_signal");
  const auto tmp = dir / "tmp";
  std::filesystem::create_directory(tmp);
  ASSERT_EQ(cli({"export", "quadrotor", "-o", (dir / "plant.fmu").string()}).code, 0);
  test::write_text(dir / "s.xml",
                   "<scenario name=\"s\">\n  <experiment stop=\"100000\" step=\"0.01\"/>\n"
                   "  <component name=\"plant\" fmu=\"plant.fmu\"/>\n</scenario>\n");
  for (const int signal_number : {SIGTERM, SIGINT}) {
    SCOPED_TRACE(signal_number);
    std::string exe = GPMPC_EXECUTABLE, run = "run", scenario = (dir / "s.xml").string(), quiet = "-q";
    std::string tmpdir = "TMPDIR=" + tmp.string();
    char* argv[] = {exe.data(), run.data(), scenario.data(), quiet.data(), nullptr};
    char* envp[] = {tmpdir.data(), nullptr};
    pid_t pid = 0;
    ASSERT_EQ(posix_spawn(&pid, exe.c_str(), nullptr, nullptr, argv, envp), 0);
    // Wait until the FMU is unpacked and the run is under way.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (unpacked_fmus(tmp).empty() && std::chrono::steady_clock::now() < deadline) usleep(10000);
    ASSERT_EQ(unpacked_fmus(tmp).size(), 1u);
    usleep(200000);
    ASSERT_EQ(kill(pid, signal_number), 0);
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, 0), pid);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == signal_number) << status;
    EXPECT_TRUE(unpacked_fmus(tmp).empty());
  }
}

// A directory left by a process that no longer exists (killed with SIGKILL, say) is
// removed when the next one is made; a live process's directory is not.
TEST(OutputFiles, TheNextImportRemovesDirectoriesOfProcessesThatAreGone) {
  const auto dir = test::scratch_dir("out_stale");
  const auto stale = dir / "gpmpc-fmu-999999999-abcdef";  // beyond any pid_max: no such process
  const auto live = dir / ("gpmpc-fmu-" + std::to_string(getppid()) + "-abcdef");
  const auto other = dir / "gpmpc-fmu-notapid-abcdef";
  for (const auto& d : {stale, live, other}) {
    std::filesystem::create_directory(d);
    test::write_text(d / "binary.so", "x");
  }
  const char* old = std::getenv("TMPDIR");
  const std::string saved = old != nullptr ? old : "";
  setenv("TMPDIR", dir.c_str(), 1);
  {
    const fmi::TemporaryDirectory fresh("gpmpc-fmu-");
    EXPECT_EQ(fresh.path().filename().string().rfind("gpmpc-fmu-" + std::to_string(getpid()) + "-", 0), 0u);
  }
  if (old != nullptr) setenv("TMPDIR", saved.c_str(), 1);
  else unsetenv("TMPDIR");
  EXPECT_FALSE(std::filesystem::exists(stale));
  EXPECT_TRUE(std::filesystem::exists(live / "binary.so"));
  EXPECT_TRUE(std::filesystem::exists(other / "binary.so"));
}

}  // namespace
}  // namespace gpmpc
