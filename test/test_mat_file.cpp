// MATLAB .mat files through libmatio: round trip, layout and refusals.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>

#include "poi_motion/io/mat_file.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("poi_motion_test_" + name + ".mat")).string();
}

TEST(MatFile, RoundTripKeepsValuesAndShape) {
  const std::string path = temp_path("round_trip");
  {
    MatWriter w(path);
    w.write("z_true_m", std::vector<double>{1e-6, -2.5e-7, 3.0});
    w.write_columns("e_per_trial_m", {{1.0, 2.0}, {3.0, 4.0}, {5.0, 6.0}});
    w.write_scalar("h_s", 1.25e-4);
    w.write("theta", MatMatrix{2, 3, {1, 2, 3, 4, 5, 6}});
  }
  const auto vars = read_mat_file(path);
  ASSERT_EQ(vars.size(), 4u);
  const MatMatrix& z = vars.at("z_true_m");
  EXPECT_EQ(z.rows, 3u);
  EXPECT_EQ(z.cols, 1u);
  EXPECT_EQ(z.data, (std::vector<double>{1e-6, -2.5e-7, 3.0}));  // bit for bit
  const MatMatrix& e = vars.at("e_per_trial_m");
  EXPECT_EQ(e.rows, 2u);
  EXPECT_EQ(e.cols, 3u);
  // Column-major: column 1 (0-based) is the second trial.
  EXPECT_EQ(e.data[1 * e.rows + 0], 3.0);
  EXPECT_EQ(e.data[1 * e.rows + 1], 4.0);
  EXPECT_EQ(vars.at("h_s").data, std::vector<double>{1.25e-4});
  EXPECT_EQ(vars.at("theta").rows, 2u);
  std::remove(path.c_str());
}

TEST(MatFile, LongSeriesRoundTrip) {
  const std::string path = temp_path("long");
  std::vector<double> x(200000);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = 1e-9 * static_cast<double>(i * i % 977);
  { MatWriter(path).write("x_m", x); }
  EXPECT_EQ(read_mat_file(path).at("x_m").data, x);
  std::remove(path.c_str());
}

TEST(MatFile, RefusesBadInput) {
  EXPECT_TRUE(is_matlab_name("a"));
  EXPECT_TRUE(is_matlab_name("z_hat_m_2"));
  EXPECT_FALSE(is_matlab_name(""));
  EXPECT_FALSE(is_matlab_name("2x"));
  EXPECT_FALSE(is_matlab_name("_x"));
  EXPECT_FALSE(is_matlab_name("e^y"));
  EXPECT_FALSE(is_matlab_name(std::string(64, 'a')));
  const std::string path = temp_path("bad");
  MatWriter w(path);
  try {
    w.write("e^y", std::vector<double>{1.0});
    FAIL() << "a bad name was accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("'e^y'"), std::string::npos) << e.what();
  }
  w.write("x", std::vector<double>{1.0});
  EXPECT_THROW(w.write("x", std::vector<double>{2.0}), std::invalid_argument);
  EXPECT_THROW(w.write("m", MatMatrix{2, 2, {1, 2, 3}}), std::invalid_argument);
  EXPECT_THROW(w.write_columns("c", {{1.0, 2.0}, {3.0}}), std::invalid_argument);
  EXPECT_THROW(MatWriter("/nonexistent_dir_poi/x.mat"), std::runtime_error);
  EXPECT_THROW(read_mat_file("/nonexistent_dir_poi/x.mat"), std::runtime_error);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace poi_motion
