// MATLAB .mat (level 5) files through libmatio: what a motion engineer loads
// with `load('trial.mat')` in MATLAB (or scipy.io.loadmat).
//
// Each variable is a real double matrix, written column-major as MATLAB keeps
// it; names must be valid MATLAB identifiers (a letter, then letters, digits
// or '_', at most 63 characters), and the convention here is that a name ends
// with its unit (`z_true_m`, `t_s`, `theta`).  Not real-time safe.
#pragma once

#include <cstddef>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace poi_motion {

//! A real matrix, column-major: element (r, c) is data[c * rows + r].
struct MatMatrix {
  std::size_t rows = 0;
  std::size_t cols = 0;
  std::vector<double> data;
};

//! Writes variables to a new .mat file (an existing one is replaced).
class MatWriter {
 public:
  //! Creates the file.  Throws std::runtime_error naming the path.
  explicit MatWriter(const std::string& path);
  ~MatWriter();  //!< closes the file
  MatWriter(const MatWriter&) = delete;
  MatWriter& operator=(const MatWriter&) = delete;

  //! A column vector (N x 1).  Throws ConfigError on a bad name,
  //! std::runtime_error when matio fails, std::invalid_argument on a name used twice.
  void write(const std::string& name, const std::vector<double>& column);
  //! A rows x cols matrix; data.size() must be rows * cols.
  void write(const std::string& name, const MatMatrix& m);
  //! Columns of equal length side by side (N x columns.size()).
  void write_columns(const std::string& name, const std::vector<std::vector<double>>& columns);
  //! A scalar (1 x 1).
  void write_scalar(const std::string& name, double value);

  const std::string& path() const { return path_; }

 private:
  struct File;
  std::unique_ptr<File> file_;
  std::string path_;
  std::vector<std::string> names_;
};

//! Reads every real double variable of a .mat file (others are skipped).
//! Throws std::runtime_error naming the path.
std::map<std::string, MatMatrix> read_mat_file(const std::string& path);

//! True when name is a valid MATLAB variable name.
bool is_matlab_name(const std::string& name);

}  // namespace poi_motion
