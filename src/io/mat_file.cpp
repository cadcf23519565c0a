#include "poi_motion/io/mat_file.hpp"

#include <matio.h>

#include <algorithm>
#include <cctype>
#include <stdexcept>

#include "poi_motion/validation.hpp"

namespace poi_motion {

struct MatWriter::File {
  mat_t* mat = nullptr;
};

bool is_matlab_name(const std::string& name) {
  if (name.empty() || name.size() > 63 || !std::isalpha(static_cast<unsigned char>(name[0]))) return false;
  return std::all_of(name.begin(), name.end(),
                     [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; });
}

MatWriter::MatWriter(const std::string& path) : file_(std::make_unique<File>()), path_(path) {
  file_->mat = Mat_CreateVer(path.c_str(), "poi_motion", MAT_FT_MAT5);
  if (!file_->mat) throw std::runtime_error(path + ": cannot create the .mat file");
}

MatWriter::~MatWriter() {
  if (file_ && file_->mat) Mat_Close(file_->mat);
}

void MatWriter::write(const std::string& name, const MatMatrix& m) {
  if (!is_matlab_name(name)) {
    throw ConfigError("mat variable name '" + name +
                      "': must be a MATLAB identifier (a letter, then letters, digits or _; at most 63)");
  }
  if (std::find(names_.begin(), names_.end(), name) != names_.end())
    throw std::invalid_argument(path_ + ": variable '" + name + "' written twice");
  if (m.data.size() != m.rows * m.cols) {
    throw std::invalid_argument(path_ + ": variable '" + name + "' has " + std::to_string(m.data.size()) +
                                " values for " + std::to_string(m.rows) + " x " + std::to_string(m.cols));
  }
  std::size_t dims[2] = {m.rows, m.cols};
  // matio does not write through the pointer (MAT_F_DONT_COPY_DATA: no copy either).
  matvar_t* v = Mat_VarCreate(name.c_str(), MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims,
                              const_cast<double*>(m.data.data()), MAT_F_DONT_COPY_DATA);
  if (!v) throw std::runtime_error(path_ + ": cannot create variable '" + name + "'");
  const int rc = Mat_VarWrite(file_->mat, v, MAT_COMPRESSION_NONE);
  Mat_VarFree(v);
  if (rc != 0) throw std::runtime_error(path_ + ": cannot write variable '" + name + "'");
  names_.push_back(name);
}

void MatWriter::write(const std::string& name, const std::vector<double>& column) {
  write(name, MatMatrix{column.size(), 1, column});
}

void MatWriter::write_columns(const std::string& name, const std::vector<std::vector<double>>& columns) {
  MatMatrix m;
  m.cols = columns.size();
  m.rows = columns.empty() ? 0 : columns.front().size();
  m.data.reserve(m.rows * m.cols);
  for (const std::vector<double>& c : columns) {
    if (c.size() != m.rows) {
      throw std::invalid_argument(path_ + ": variable '" + name + "': columns of " + std::to_string(m.rows) +
                                  " and " + std::to_string(c.size()) + " values");
    }
    m.data.insert(m.data.end(), c.begin(), c.end());
  }
  write(name, m);
}

void MatWriter::write_scalar(const std::string& name, double value) { write(name, MatMatrix{1, 1, {value}}); }

std::map<std::string, MatMatrix> read_mat_file(const std::string& path) {
  mat_t* mat = Mat_Open(path.c_str(), MAT_ACC_RDONLY);
  if (!mat) throw std::runtime_error(path + ": cannot open the .mat file");
  std::map<std::string, MatMatrix> out;
  while (matvar_t* v = Mat_VarReadNext(mat)) {
    if (v->class_type == MAT_C_DOUBLE && v->rank == 2 && !v->isComplex && v->name) {
      MatMatrix m;
      m.rows = v->dims[0];
      m.cols = v->dims[1];
      const double* d = static_cast<const double*>(v->data);
      m.data.assign(d, d + m.rows * m.cols);
      out.emplace(v->name, std::move(m));
    }
    Mat_VarFree(v);
  }
  Mat_Close(mat);
  return out;
}

}  // namespace poi_motion
