#include "poi_motion/experiment/series.hpp"

#include <cmath>
#include <sstream>

#include "poi_motion/io/mat_file.hpp"

namespace poi_motion {

const std::vector<SeriesColumn>& series_columns() {
  static const std::vector<SeriesColumn> cols = {
      {"t_s", "s", "time of the control tick from the run start", [](const TickRecord& t) { return t.t_s; }, false},
      {"die", "-", "index of the die under the camera (1-based)",
       [](const TickRecord& t) { return static_cast<double>(t.die); }, false},
      {"z_true_m", "m", "true position of the die under the camera (table frame)",
       [](const TickRecord& t) { return t.z_true_m; }, false},
      {"z_hat_m", "m", "estimated die position (the controlled variable)",
       [](const TickRecord& t) { return t.z_hat_m; }, false},
      {"z_encoder_die_m", "m", "the encoder's view of the die: table position plus the die's nominal offset",
       [](const TickRecord& t) { return t.z_encoder_die_m; }, false},
      {"vision_m", "m", "camera measurement of the die fused in this tick (empty / NaN: none)",
       [](const TickRecord& t) { return t.vision_m; }, true},
      {"vision_capture_s", "s", "capture time of that frame (empty / NaN: none)",
       [](const TickRecord& t) { return t.vision_capture_s; }, true},
      {"r_m", "m", "position reference of the die", [](const TickRecord& t) { return t.r_m; }, false},
      {"u_n", "N", "total force command (feedback + feedforward)", [](const TickRecord& t) { return t.u_n; }, false},
      {"ff_n", "N", "feedforward force (basis-function ILC)", [](const TickRecord& t) { return t.ff_n; }, false},
      {"offset_hat_m", "m", "estimated die offset (die position minus table position and nominal offset)",
       [](const TickRecord& t) { return t.offset_hat_m; }, false},
      {"offset_sigma_m", "m", "predicted standard deviation of the offset estimate",
       [](const TickRecord& t) { return t.offset_sigma_m; }, false},
      {"acc_poi_m_per_s2", "m/s^2", "accelerometer at the point of interest, with its noise",
       [](const TickRecord& t) { return t.acc_poi_m_per_s2; }, false},
      {"innovation_m", "m", "innovation of the frame processed in this tick, fused or gated (empty / NaN: none)",
       [](const TickRecord& t) { return t.innovation_m; }, true},
      {"innovation_sigma_m", "m", "predicted standard deviation of that innovation (empty / NaN: none)",
       [](const TickRecord& t) { return t.innovation_sigma_m; }, true},
      {"nis", "-", "normalised innovation squared of that frame (chi-square(1) if consistent; empty / NaN: none)",
       [](const TickRecord& t) { return t.nis; }, true},
      {"mode", "-", "the seed's mode of the tick: 1 encoder only, 2 frame in processing, 3 frame arrives",
       [](const TickRecord& t) { return static_cast<double>(t.mode); }, false},
  };
  return cols;
}

void write_series_csv(std::ostream& f, const std::vector<TickRecord>& series) {
  const std::vector<SeriesColumn>& cols = series_columns();
  f.precision(12);
  for (std::size_t c = 0; c < cols.size(); ++c) f << (c ? "," : "") << cols[c].name;
  f << '\n';
  for (const TickRecord& t : series) {
    for (std::size_t c = 0; c < cols.size(); ++c) {
      if (c) f << ',';
      const double v = cols[c].value(t);
      if (cols[c].blank_if_nan && !std::isfinite(v)) continue;
      // Integers (die, mode) print as integers; %.12g does so for them.
      f << v;
    }
    f << '\n';
  }
}

void write_series_mat(const std::string& path, const std::vector<TickRecord>& series) {
  MatWriter w(path);
  std::vector<double> v(series.size());
  for (const SeriesColumn& c : series_columns()) {
    for (std::size_t k = 0; k < series.size(); ++k) v[k] = c.value(series[k]);
    w.write(c.name, v);
  }
}

std::string series_schema_json() {
  std::ostringstream o;
  o << '[';
  const std::vector<SeriesColumn>& cols = series_columns();
  for (std::size_t c = 0; c < cols.size(); ++c) {
    o << (c ? "," : "") << "{\"name\":\"" << cols[c].name << "\",\"unit\":\"" << cols[c].unit << "\",\"meaning\":\""
      << cols[c].meaning << "\"}";
  }
  o << ']';
  return o.str();
}

}  // namespace poi_motion
