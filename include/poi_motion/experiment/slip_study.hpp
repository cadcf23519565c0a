// Monte Carlo study of the slip detector on the closed loop (issue 12).
//
// Three campaigns over the same seeds, each a full run of the scenario:
//  - slip: one die's offset changes by +-amount (the sign alternates with the
//    seed) at a fixed time; detected when the detector fires on one of the
//    first window_frames frames captured after the slip.  After it, the
//    spread of the die's offset error at the end of its iteration against
//    the filter's predicted sigma there.
//  - outliers: no slip, a share of the frames reports a neighbouring die
//    (+-pitch; the gate rejects them): runs with any alarm are false alarms.
//  - clean: no slip, no outliers: the detector's own false-alarm rate.
//
// Not real-time: it runs whole scenarios, in parallel threads; the result is
// independent of the number of threads (each seed's run is separate).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "poi_motion/experiment/scenario.hpp"

namespace poi_motion {

struct SlipStudyOptions {
  int seeds = 1000;                  //!< runs per campaign
  std::uint64_t first_seed = 1;      //!< seeds first_seed .. first_seed + seeds - 1
  int slip_die = 3;                  //!< 1-based die that slips
  double slip_time_in_die_s = 0.02;  //!< from the start of its iteration [s]
  double slip_amount_m = 5e-6;       //!< |change of the offset| [m]
  double outlier_probability = 0.05; //!< share of outlier frames in the outlier campaign
  int window_frames = 10;            //!< detection must come within this many frames
  int threads = 2;                   //!< the full machine (ODE) always runs in one

  //! Throws ConfigError naming the option, its value and the range.
  void validate(const Scenario& sc) const;
};

struct SlipStudyResult {
  int runs = 0;
  // slip campaign
  int detected_in_window = 0;        //!< an alarm on one of the first window_frames frames after the slip
  int detected_in_die = 0;           //!< an alarm after the slip before the die's iteration ended
  int early_alarms = 0;              //!< runs with an alarm before the slip
  std::vector<int> delay_frames;     //!< per detected run: frames from the slip to the alarm (1 = the first)
  double offset_error_mean_m = 0.0;  //!< slipped die, end of its iteration
  double offset_error_std_m = 0.0;   //!< spread over the runs
  double offset_sigma_rms_m = 0.0;   //!< the filter's predicted sigma there (RMS over runs)
  //! The same over the runs whose slip was detected before the die's end.
  double detected_error_std_m = 0.0, detected_sigma_rms_m = 0.0;
  // outlier and clean campaigns
  int outlier_runs_with_alarm = 0;
  std::uint64_t outlier_alarms = 0, outlier_frames_gated = 0;
  int clean_runs_with_alarm = 0;
  std::uint64_t clean_alarms = 0;

  double detection_rate() const { return runs ? static_cast<double>(detected_in_window) / runs : 0.0; }
  double outlier_false_alarm_rate() const { return runs ? static_cast<double>(outlier_runs_with_alarm) / runs : 0.0; }
  double clean_false_alarm_rate() const { return runs ? static_cast<double>(clean_runs_with_alarm) / runs : 0.0; }
  double spread_ratio() const { return offset_sigma_rms_m > 0.0 ? offset_error_std_m / offset_sigma_rms_m : 0.0; }
  double detected_spread_ratio() const {
    return detected_sigma_rms_m > 0.0 ? detected_error_std_m / detected_sigma_rms_m : 0.0;
  }
};

//! Not real-time safe.  The scenario's own slips are replaced; its outlier
//! probability is used by neither the slip nor the clean campaign (0 there).
SlipStudyResult run_slip_study(const Scenario& base, const SlipStudyOptions& opt);

//! The best any detector can do (a lower bound on what is achievable is not
//! claimed): the power of a one-sided z-test that knows the slip's time,
//! sign and size and compares the mean of the first `frames` frames after it
//! with the die's offset known exactly before it, at false-alarm probability
//! alpha, on white N(0, sigma^2) frames.  An upper bound on the detection
//! rate within `frames` frames of any detector with that false-alarm rate.
double known_time_detection_bound(double amount_m, double sigma_m, int frames, double alpha);

}  // namespace poi_motion
