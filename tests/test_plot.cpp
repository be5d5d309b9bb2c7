// gpmpc plot: every figure is rendered, and each PNG is checked here, decoded with a
// plain PNG reader (zlib inflate and the five scanline filters): the size gnuplot was
// asked for and more than a handful of colours (curves, not a blank page).
#include <gtest/gtest.h>
#include <zlib.h>

#include <algorithm>
#include <cstdlib>
#include <set>

#include "cli_runner.hpp"
#include "test_support.hpp"

namespace gpmpc {
namespace {

struct Image {
  std::uint32_t width = 0, height = 0;
  std::size_t colours = 0;
};

std::uint32_t be32(const std::string& s, std::size_t at) {
  return (static_cast<std::uint32_t>(static_cast<unsigned char>(s[at])) << 24) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(s[at + 1])) << 16) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(s[at + 2])) << 8) |
         static_cast<std::uint32_t>(static_cast<unsigned char>(s[at + 3]));
}

/// 8-bit RGB or RGBA, non-interlaced (what gnuplot's pngcairo writes).
Image decode(const std::filesystem::path& file) {
  const std::string png = test::read_text(file);
  Image img;
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << file;
  std::string idat;
  int colour_type = -1;
  for (std::size_t at = 8; at + 12 <= png.size();) {
    const auto length = be32(png, at);
    const std::string type = png.substr(at + 4, 4);
    if (type == "IHDR") {
      img.width = be32(png, at + 8);
      img.height = be32(png, at + 12);
      EXPECT_EQ(png[at + 16], 8) << "bit depth";
      colour_type = png[at + 17];
      EXPECT_EQ(png[at + 20], 0) << "interlace";
    } else if (type == "IDAT") {
      idat += png.substr(at + 8, length);
    }
    at += 12 + length;
  }
  EXPECT_TRUE(colour_type == 2 || colour_type == 6) << "colour type " << colour_type;
  const std::size_t bpp = colour_type == 6 ? 4 : 3, stride = img.width * bpp;
  std::string raw((stride + 1) * img.height, '\0');
  uLongf size = raw.size();
  EXPECT_EQ(uncompress(reinterpret_cast<Bytef*>(raw.data()), &size, reinterpret_cast<const Bytef*>(idat.data()),
                       idat.size()),
            Z_OK);
  EXPECT_EQ(size, raw.size());
  std::vector<unsigned char> previous(stride, 0), line(stride);
  std::set<std::uint32_t> colours;
  for (std::uint32_t y = 0; y < img.height; ++y) {
    const auto* row = reinterpret_cast<const unsigned char*>(raw.data()) + y * (stride + 1);
    const int filter = row[0];
    for (std::size_t i = 0; i < stride; ++i) {
      const int a = i >= bpp ? line[i - bpp] : 0, b = previous[i], c = i >= bpp ? previous[i - bpp] : 0;
      int predictor = 0;
      if (filter == 1) predictor = a;
      if (filter == 2) predictor = b;
      if (filter == 3) predictor = (a + b) / 2;
      if (filter == 4) {
        const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
        predictor = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      line[i] = static_cast<unsigned char>(row[1 + i] + predictor);
    }
    for (std::size_t x = 0; x < img.width; ++x) {
      colours.insert((std::uint32_t{line[x * bpp]} << 16) | (std::uint32_t{line[x * bpp + 1]} << 8) | line[x * bpp + 2]);
    }
    previous = line;
  }
  img.colours = colours.size();
  return img;
}

TEST(Plot, EveryFigureIsAPictureOfTheRun) {
  const auto dir = test::scratch_dir("plot");
  const auto scenario = test::source_dir() / "scenarios" / "lorenz_cascade.xml";
  ASSERT_EQ(test::cli({"run", scenario.string(), "-o", (dir / "run.csv").string(), "--quiet"}).code, 0);
  for (const bool with_scenario : {true, false}) {
    SCOPED_TRACE(with_scenario ? "pairs from the scenario" : "pairs by name");
    const auto out = dir / (with_scenario ? "a" : "b");
    std::vector<std::string> args = {"plot", (dir / "run.csv").string(), "-o", out.string()};
    if (with_scenario) args.insert(args.end(), {"--scenario", scenario.string()});
    const auto r = test::cli(args);
    ASSERT_EQ(r.code, 0) << r.err << "\n(gnuplot comes from Debian's gnuplot-nox, which bootstrap.sh installs)";
    // lorenz_cascade pairs x, y, z (and psi): all four figures.
    for (const char* figure : {"positions.png", "attitudes.png", "trajectory.png", "errors.png"}) {
      SCOPED_TRACE(figure);
      const auto img = decode(out / figure);
      EXPECT_EQ(img.width, 1000u);
      EXPECT_EQ(img.height, 800u);
      // White, black text and grid, two curve colours with their antialiasing: a blank
      // or single-colour page has 1-2.
      EXPECT_GT(img.colours, 10u);
    }
    EXPECT_NE(test::read_text(out / "plot.gp").find("set ylabel 'x [m]'"), std::string::npos);
  }
}

TEST(Plot, AStudyDirectoryGivesBoxPlotsOfEachMetricPerSweepPoint) {
  const auto dir = test::scratch_dir("plot_study");
  const auto scenario = test::scenario_path("good_study.xml");
  ASSERT_EQ(test::cli({"run", scenario.string(), "--runs", "5", "--sweep", "noise.sigma1=0.2,0.5,1", "-q", "-o",
                       (dir / "study").string()})
                .code,
            0);
  const auto r = test::cli({"plot", (dir / "study").string(), "-o", (dir / "figs").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto img = decode(dir / "figs" / "boxplots.png");
  EXPECT_EQ(img.width, 1000u);
  EXPECT_EQ(img.height, 800u);
  EXPECT_GT(img.colours, 10u);  // boxes, whiskers, labels: not a blank page
  // The data behind the boxes: one row per run, labelled by its sweep point, and the
  // MSE columns of runs.csv in order.
  const auto data = test::read_text(dir / "figs" / "study.dat");
  EXPECT_EQ(data.substr(0, data.find('\n')), "point,x_mse,y_mse,z_mse,psi_mse");
  EXPECT_EQ(std::count(data.begin(), data.end(), '\n'), 1 + 15);
  for (const char* point : {"noise.sigma1=0.2,", "noise.sigma1=0.5,", "noise.sigma1=1,"}) {
    std::size_t rows = 0;
    for (auto at = data.find(std::string("\n") + point); at != std::string::npos;
         at = data.find(std::string("\n") + point, at + 1)) {
      ++rows;
    }
    EXPECT_EQ(rows, 5u) << point;
  }
  EXPECT_NE(test::read_text(dir / "figs" / "plot.gp").find("with boxplot"), std::string::npos);
  // A directory that is no study: one message, exit code 1.
  std::filesystem::create_directories(dir / "nothing");
  const auto bad = test::cli({"plot", (dir / "nothing").string(), "-o", (dir / "o").string()});
  EXPECT_EQ(bad.code, kExitBadInput);
  EXPECT_NE(bad.err.find("must be a study's results"), std::string::npos) << bad.err;
}

TEST(Plot, BadInputIsRefused) {
  const auto dir = test::scratch_dir("plot_bad");
  test::write_text(dir / "empty.csv", "time,a,b\n0,1,2\n");
  const auto none = test::cli({"plot", (dir / "empty.csv").string(), "-o", (dir / "o").string()});
  EXPECT_EQ(none.code, kExitBadInput);
  EXPECT_NE(none.err.find("empty.csv: no output/reference pairs to plot"), std::string::npos) << none.err;
  test::write_text(dir / "other.csv", "a,b\n1,2\n");
  const auto other = test::cli({"plot", (dir / "other.csv").string(), "-o", (dir / "o").string()});
  EXPECT_NE(other.err.find("other.csv:1: expected a run's CSV, whose first column is 'time'"), std::string::npos)
      << other.err;
  // A gnuplot that fails: the error says so, an earlier figure stays as it was, and no
  // partial figure is left behind.
  const auto fake = dir / "fake";
  std::filesystem::create_directories(fake);
  test::write_text(fake / "gnuplot", "#!/bin/sh\nexit 3\n");
  std::filesystem::permissions(fake / "gnuplot", std::filesystem::perms::owner_all);
  const auto run = dir / "run.csv";
  test::write_text(run, "time,plant.x,ref.x_ref\n0,1,1\n0.01,1.1,1\n");
  std::filesystem::create_directories(dir / "figs");
  test::write_text(dir / "figs" / "positions.png", "an earlier figure");
  const std::string old_path = std::getenv("PATH") != nullptr ? std::getenv("PATH") : "";
  setenv("PATH", fake.c_str(), 1);
  const auto failed = test::cli({"plot", run.string(), "-o", (dir / "figs").string()});
  setenv("PATH", old_path.c_str(), 1);
  EXPECT_EQ(failed.code, 1);
  EXPECT_NE(failed.err.find("plot: gnuplot failed on "), std::string::npos) << failed.err;
  EXPECT_EQ(test::read_text(dir / "figs" / "positions.png"), "an earlier figure");
  for (const auto& entry : std::filesystem::directory_iterator(dir / "figs")) {
    EXPECT_EQ(entry.path().string().find(".partial"), std::string::npos) << entry.path();
  }

  // Without gnuplot on PATH: one clear message, exit code 1.
  const std::string path = std::getenv("PATH") != nullptr ? std::getenv("PATH") : "";
  setenv("PATH", dir.c_str(), 1);
  const auto missing = test::cli({"plot", (dir / "empty.csv").string(), "-o", (dir / "o").string()});
  setenv("PATH", path.c_str(), 1);
  EXPECT_EQ(missing.code, kExitBadInput);
  EXPECT_NE(missing.err.find("gnuplot is not on PATH; install it (Debian: apt-get install gnuplot-nox"),
            std::string::npos)
      << missing.err;
}

}  // namespace
}  // namespace gpmpc
