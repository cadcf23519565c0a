// Command-line access to the Butterworth design and zero-phase filters of
// poi_motion/estimation/complementary_filter.hpp, for the SciPy cross-check
// test/test_complementary_scipy.py.  Numbers are printed one per line with
// %.17g (round-trip exact); signals are read from stdin, one number a line.
//
//   poi_filter_tool butter ORDER CUTOFF_HZ FS_HZ low|high sos|ba
//       sos: S lines of 6 numbers' worth (6 S lines, row by row)
//       ba:  len(b), then b, then a
//   poi_filter_tool sosfilt|sosfiltfilt ORDER CUTOFF_HZ FS_HZ low|high  < x
//   poi_filter_tool lfilter|filtfilt    ORDER CUTOFF_HZ FS_HZ low|high  < x
//       the filtered signal (design by butter, sos or ba)
//   poi_filter_tool padlen ORDER CUTOFF_HZ FS_HZ low|high
//       sosfiltfilt padlen, then filtfilt padlen
//   poi_filter_tool complementary ORDER CROSSOVER_HZ FS_HZ  < x
//       N lines of LP_zp(x), then N lines of HP_zp(x)
//   poi_filter_tool batch  < jobs
//       many of the above in one process: each job is a line
//       "COMMAND ARGS... N" and N lines of signal; each answer is a line with
//       the count M of numbers and M lines (butter ba: len(b), b, a; padlen:
//       the two lengths), or "-1" with the message on stderr for a refusal
//
// Exit status 0 on success, 2 on bad usage or a refused input (message on stderr).
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "poi_motion/validation.hpp"
#include "poi_motion/estimation/complementary_filter.hpp"

namespace {

using poi_motion::FilterBand;

void print(const std::vector<double>& v) {
  for (double x : v) std::printf("%.17g\n", x);
}

std::vector<double> read_signal() {
  std::vector<double> x;
  std::string line;
  while (std::getline(std::cin, line)) {
    if (line.empty()) continue;
    x.push_back(std::strtod(line.c_str(), nullptr));
  }
  return x;
}

int usage() {
  std::fprintf(stderr,
               "usage: poi_filter_tool butter ORDER CUTOFF_HZ FS_HZ low|high sos|ba\n"
               "       poi_filter_tool sosfilt|sosfiltfilt|lfilter|filtfilt|padlen "
               "ORDER CUTOFF_HZ FS_HZ low|high\n"
               "       poi_filter_tool complementary ORDER CROSSOVER_HZ FS_HZ\n"
               "       poi_filter_tool batch\n");
  return 2;
}

struct UsageError {};

// Runs one command (args without the program name) on signal x.
std::vector<double> run_job(const std::vector<std::string>& args, const std::vector<double>& x) {
  if (args.size() < 4) throw UsageError{};
  const std::string& cmd = args[0];
  // Read whole ("4x" is no order); the filters check their own ranges.
  const int order = static_cast<int>(poi_motion::parse_whole_arg("ORDER", args[1], -1000000, 1000000));
  const double cutoff = poi_motion::parse_number_arg("CUTOFF_HZ", args[2], -1e300, 1e300);
  const double fs = poi_motion::parse_number_arg("FS_HZ", args[3], -1e300, 1e300);
  std::vector<double> out;
  if (cmd == "complementary") {
    poi_motion::ComplementaryFilterParams p;
    p.sample_period_s = 1.0 / fs;
    p.order = order;
    p.crossover_hz = cutoff;
    p.noise_order = 0;
    const poi_motion::ComplementaryFilter cf(p);
    out = cf.low_pass(x);
    const std::vector<double> hp = cf.high_pass(x);
    out.insert(out.end(), hp.begin(), hp.end());
    return out;
  }
  if (args.size() < 5 || (args[4] != "low" && args[4] != "high")) throw UsageError{};
  const FilterBand band = args[4] == "low" ? FilterBand::kLowPass : FilterBand::kHighPass;
  if (cmd == "butter") {
    if (args.size() < 6) throw UsageError{};
    if (args[5] == "sos") {
      for (const auto& row : poi_motion::butter_sos(order, cutoff, fs, band)) {
        out.insert(out.end(), row.begin(), row.end());
      }
    } else if (args[5] == "ba") {
      const auto tf = poi_motion::butter_ba(order, cutoff, fs, band);
      out.push_back(static_cast<double>(tf.b.size()));
      out.insert(out.end(), tf.b.begin(), tf.b.end());
      out.insert(out.end(), tf.a.begin(), tf.a.end());
    } else {
      throw UsageError{};
    }
    return out;
  }
  if (cmd == "padlen") {
    out.push_back(static_cast<double>(
        poi_motion::sosfiltfilt_padlen(poi_motion::butter_sos(order, cutoff, fs, band))));
    out.push_back(static_cast<double>(
        poi_motion::filtfilt_padlen(poi_motion::butter_ba(order, cutoff, fs, band))));
    return out;
  }
  if (cmd == "sosfilt" || cmd == "sosfiltfilt") {
    const auto sos = poi_motion::butter_sos(order, cutoff, fs, band);
    return cmd == "sosfilt" ? poi_motion::sosfilt(sos, x) : poi_motion::sosfiltfilt(sos, x);
  }
  if (cmd == "lfilter" || cmd == "filtfilt") {
    const auto tf = poi_motion::butter_ba(order, cutoff, fs, band);
    return cmd == "lfilter" ? poi_motion::lfilter(tf, x) : poi_motion::filtfilt(tf, x);
  }
  throw UsageError{};
}

// batch: stdin holds jobs, each a line "COMMAND ARGS... N" followed by N lines
// of signal; for each job stdout gets a line with the count M of results
// followed by M lines (M = -1 and the message on stderr for a refused job).
int run_batch() {
  std::string line;
  while (std::getline(std::cin, line)) {
    if (line.empty()) continue;
    std::istringstream head(line);
    std::vector<std::string> args;
    for (std::string w; head >> w;) args.push_back(w);
    if (args.empty()) continue;
    const long n = std::strtol(args.back().c_str(), nullptr, 10);
    args.pop_back();
    std::vector<double> x;
    for (long i = 0; i < n && std::getline(std::cin, line); ++i) {
      x.push_back(std::strtod(line.c_str(), nullptr));
    }
    try {
      const std::vector<double> y = run_job(args, x);
      std::printf("%zu\n", y.size());
      print(y);
    } catch (const UsageError&) {
      std::printf("-1\n");
      std::fprintf(stderr, "poi_filter_tool: bad job: %s\n", line.c_str());
    } catch (const std::exception& e) {
      std::printf("-1\n");
      std::fprintf(stderr, "poi_filter_tool: %s\n", e.what());
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc == 2 && std::string(argv[1]) == "batch") return run_batch();
    std::vector<std::string> args(argv + 1, argv + argc);
    const bool reads_signal = !args.empty() && args[0] != "butter" && args[0] != "padlen";
    const std::vector<double> x = reads_signal ? read_signal() : std::vector<double>{};
    const std::vector<double> y = run_job(args, x);
    if (!args.empty() && args[0] == "butter" && args.size() >= 6 && args[5] == "ba") {
      std::printf("%zu\n", static_cast<std::size_t>(y[0]));
      print(std::vector<double>(y.begin() + 1, y.end()));
    } else if (!args.empty() && args[0] == "padlen") {
      std::printf("%zu\n%zu\n", static_cast<std::size_t>(y[0]), static_cast<std::size_t>(y[1]));
    } else {
      print(y);
    }
    return 0;
  } catch (const UsageError&) {
    return usage();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "poi_filter_tool: %s\n", e.what());
    return 2;
  }
}
