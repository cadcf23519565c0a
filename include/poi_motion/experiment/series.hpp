// The time series of a run (one TickRecord per tick) as files: the one
// definition of its columns (name with unit, description), which the CSV
// writer, the .mat writer, `poi_run --print-series-schema` (read by
// scripts/poi_report.py) and the README's column list all follow
// (test_model_scipy checks the last two against it).
#pragma once

#include <ostream>
#include <string>
#include <vector>

#include "poi_motion/experiment/closed_loop.hpp"

namespace poi_motion {

//! One column of the series.
struct SeriesColumn {
  const char* name;     //!< CSV header and .mat variable name (its unit is in it)
  const char* unit;     //!< "s", "m", "N", "m/s^2" or "-"
  const char* meaning;  //!< one line
  double (*value)(const TickRecord& t);
  bool blank_if_nan;    //!< the CSV leaves the cell empty when the value is NaN (no frame)
};

//! The columns, in file order.
const std::vector<SeriesColumn>& series_columns();

//! The series as CSV (header of the names, 12 significant digits).
void write_series_csv(std::ostream& out, const std::vector<TickRecord>& series);
//! The series as a MATLAB .mat file: one column vector per column, same names.
//! Throws std::runtime_error if the file cannot be written.
void write_series_mat(const std::string& path, const std::vector<TickRecord>& series);
//! The columns as JSON: [{"name": ..., "unit": ..., "meaning": ...}, ...].
std::string series_schema_json();

}  // namespace poi_motion
