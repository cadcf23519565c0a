// Accuracy and latency of the die localiser on the camera renderer.
//
//   bench_vision [--frames N] [--seed S] [--canny LOW HIGH]
//
// Accuracy: for each read-noise level (4 grey = the default camera, then 2
// and 8), scene, motion and mode, N frames with the die centre uniform in
// +-30 um around the ROI centre and a fresh noise seed per frame; the error
// is x_m minus the die's mean position over the exposure, over the kFound
// frames.  Scenes: "die" = one die alone; "row" = the wafer row, the die
// with its neighbours at the 220 um pitch (20 um streets) filling the ROI.
// Motion: "rest", or 0.04 m/s (the table's peak speed) over the 50 us
// exposure = 2 um of motion blur.
// Latency: locate() alone (the frame is rendered outside the timed region),
// sub-pixel mode, N frames per ROI size and scene.
// Parameters: "tuned" (Canny 80/200, the rest the header's defaults; see
// main) for every row, and the header's defaults (Canny 30/90) for the
// default camera, to show what the tuning buys.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <vector>

#include "poi_motion/sim/camera.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/vision/die_localizer.hpp"

using namespace poi_motion;

namespace {

constexpr double kPitch = 220e-6;
constexpr double kRange = 30e-6;   // die centre uniform in +-kRange
constexpr double kSpeed = 0.04;    // [m/s] table peak speed

struct Scene {
  const char* name;
  bool neighbours;
};

// The dies of one frame: the die at x (moving by `blur` during the exposure)
// and, for the row scene, every neighbour that reaches into the ROI.
void make_scene(const Scene& sc, double x, double blur, double half_width_m,
                std::vector<SceneDie>& dies) {
  dies.clear();
  const int k_max =
      sc.neighbours ? static_cast<int>(std::ceil((half_width_m + 100e-6) / kPitch)) + 1 : 0;
  for (int k = -k_max; k <= k_max; ++k) {
    const double c = x + k * kPitch;
    dies.push_back({c - 0.5 * blur, c + 0.5 * blur, 0.0});
  }
}

struct Accuracy {
  int found = 0;
  double bias = 0.0, sd = 0.0, rms = 0.0, max_abs = 0.0;  // of x [m]
  double width_bias = 0.0, width_sd = 0.0;                // of the width [m]
};

Accuracy run_accuracy(const CameraParams& cam, const LocalizerParams& lp, const Scene& sc,
                      double speed, int frames, std::uint64_t seed) {
  CameraRenderer renderer(cam);
  DieLocalizer loc(lp);
  Rng pos_rng(derive_seed(seed, 1));
  Rng noise_rng(derive_seed(seed, 2));
  std::vector<SceneDie> dies;
  std::vector<double> err, werr;
  err.reserve(static_cast<std::size_t>(frames));
  werr.reserve(static_cast<std::size_t>(frames));
  cv::Mat img;
  const double blur = speed * cam.exposure_s;
  Accuracy a;
  for (int i = 0; i < frames; ++i) {
    const double x = (2.0 * pos_rng.uniform() - 1.0) * kRange;
    make_scene(sc, x, blur, 0.5 * cam.width_px * cam.pixel_m, dies);
    renderer.render(dies, noise_rng, img);
    const DieMeasurement m = loc.locate(img);
    if (m.status != DieStatus::kFound) continue;
    ++a.found;
    err.push_back(m.x_m - x);
    werr.push_back(m.width_m - cam.die_size_m);
  }
  if (!err.empty()) {
    a.bias = mean(err);
    a.sd = err.size() > 1 ? stddev(err) : 0.0;
    double s2 = 0.0;
    for (double e : err) {
      s2 += e * e;
      a.max_abs = std::max(a.max_abs, std::abs(e));
    }
    a.rms = std::sqrt(s2 / err.size());
    a.width_bias = mean(werr);
    a.width_sd = werr.size() > 1 ? stddev(werr) : 0.0;
  }
  return a;
}

struct Latency {
  double p50 = 0.0, p99 = 0.0, max = 0.0, mean = 0.0;
  int found = 0;
};

Latency run_latency(int size, const LocalizerParams& lp, const Scene& sc, int frames,
                    std::uint64_t seed) {
  CameraParams cam;
  cam.width_px = cam.height_px = size;
  CameraRenderer renderer(cam);
  DieLocalizer loc(lp);
  Rng pos_rng(derive_seed(seed, 3));
  Rng noise_rng(derive_seed(seed, 4));
  std::vector<SceneDie> dies;
  std::vector<double> t_ms;
  t_ms.reserve(static_cast<std::size_t>(frames));
  cv::Mat img;
  Latency l;
  for (int i = -20; i < frames; ++i) {  // 20 warm-up frames, not timed
    const double x = (2.0 * pos_rng.uniform() - 1.0) * kRange;
    make_scene(sc, x, 0.0, 0.5 * size * cam.pixel_m, dies);
    renderer.render(dies, noise_rng, img);
    const auto t0 = std::chrono::steady_clock::now();
    const DieMeasurement m = loc.locate(img);
    const auto t1 = std::chrono::steady_clock::now();
    if (i < 0) continue;
    t_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    if (m.status == DieStatus::kFound) ++l.found;
  }
  l.p50 = percentile(t_ms, 50.0);
  l.p99 = percentile(t_ms, 99.0);
  l.max = *std::max_element(t_ms.begin(), t_ms.end());
  l.mean = mean(t_ms);
  return l;
}

// Time of CameraRenderer::render per frame [ms] (default camera, row of
// dies, noise on), and beside it the time to read the frame once (the sum of
// its pixels): the floor any renderer that writes every pixel sits above.
struct RenderLatency {
  double p50 = 0.0, p99 = 0.0, read_p50 = 0.0;
};

RenderLatency run_render_latency(int size, int frames, std::uint64_t seed) {
  CameraParams cam;
  cam.width_px = cam.height_px = size;
  CameraRenderer renderer(cam);
  Rng pos_rng(derive_seed(seed, 5));
  Rng noise_rng(derive_seed(seed, 6));
  std::vector<SceneDie> dies;
  std::vector<double> t_ms, read_ms;
  t_ms.reserve(static_cast<std::size_t>(frames));
  read_ms.reserve(static_cast<std::size_t>(frames));
  cv::Mat img;
  volatile double sink = 0.0;
  for (int i = -20; i < frames; ++i) {
    const double x = (2.0 * pos_rng.uniform() - 1.0) * kRange;
    make_scene(Scene{"row", true}, x, 0.0, 0.5 * size * cam.pixel_m, dies);
    const auto t0 = std::chrono::steady_clock::now();
    renderer.render(dies, noise_rng, img);
    const auto t1 = std::chrono::steady_clock::now();
    sink = sink + cv::sum(img)[0];
    const auto t2 = std::chrono::steady_clock::now();
    if (i < 0) continue;
    t_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    read_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
  }
  RenderLatency r;
  r.p50 = percentile(t_ms, 50.0);
  r.p99 = percentile(t_ms, 99.0);
  r.read_p50 = percentile(read_ms, 50.0);
  return r;
}

int usage(const char* argv0) {
  std::fprintf(stderr, "usage: %s [--frames N] [--seed S] [--canny LOW HIGH]\n", argv0);
  return 2;
}

void print_params(const char* name, const LocalizerParams& p) {
  std::printf("  %-6s canny %.0f/%.0f, hough threshold %d votes, min length %.0f px, "
              "max gap %.0f px, vertical tolerance %.0f deg, size tolerance %.2f, "
              "ambiguity %.0f px\n",
              name, p.canny_low, p.canny_high, p.hough_threshold, p.hough_min_length_px,
              p.hough_max_gap_px, p.vertical_tolerance_deg, p.size_tolerance, p.ambiguity_px);
}

}  // namespace

int main(int argc, char** argv) {
  int frames = 2000;
  std::uint64_t seed = 1;
  // Tuned: the header's Canny thresholds (30/90) let the die's shot noise
  // (~8 grey) through: half of the die's interior becomes Canny pixels,
  // which costs ~1 ms per 256 px frame in Canny's hysteresis and HoughLinesP.
  // A 150-grey step blurred by 1 px gives a Canny gradient of ~375 (|gx| ~
  // 2.6 x contrast); 80/200 keeps steps down to ~75 grey and no noise.
  LocalizerParams tuned;
  tuned.canny_low = 80.0;
  tuned.canny_high = 200.0;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--frames") == 0 && i + 1 < argc) {
      frames = std::atoi(argv[++i]);
    } else if (std::strcmp(argv[i], "--seed") == 0 && i + 1 < argc) {
      seed = std::strtoull(argv[++i], nullptr, 10);
    } else if (std::strcmp(argv[i], "--canny") == 0 && i + 2 < argc) {
      tuned.canny_low = std::atof(argv[++i]);
      tuned.canny_high = std::atof(argv[++i]);
    } else {
      return usage(argv[0]);
    }
  }
  if (frames < 1) return usage(argv[0]);
  const LocalizerParams header;  // the defaults of die_localizer.hpp
  try {
    tuned.validate("tuned");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }

  const CameraParams cam0;
  std::printf("die localiser on the camera renderer: %d frames per row, die centre uniform in "
              "+-%.0f um, seed %llu\n",
              frames, kRange * 1e6, static_cast<unsigned long long>(seed));
  std::printf("camera: %d x %d px, %.1f um/px, grey %.0f/%.0f, blur sigma %.1f px, "
              "exposure %.0f us, shot noise %.0f e-/grey, illumination falloff %.2f, "
              "gradient %.2f\n",
              cam0.width_px, cam0.height_px, cam0.pixel_m * 1e6, cam0.background_grey,
              cam0.die_grey, cam0.optics_blur_sigma_px, cam0.exposure_s * 1e6,
              cam0.electrons_per_grey, cam0.illumination_falloff, cam0.illumination_gradient);
  std::printf("localiser parameters:\n");
  print_params("tuned", tuned);
  print_params("header", header);
  std::printf("scenes: die = one die alone; row = the die and its neighbours at the 220 um "
              "pitch\n\n");

  std::printf("ACCURACY of x (error = x_m - mean die position during the exposure, kFound frames; "
              "w_ = width - 200 um) [um]\n");
  std::printf("%-6s %-8s %-5s %-11s %5s %7s %9s %8s %8s %9s %8s %8s\n", "params", "mode", "scene",
              "motion", "read", "found%", "bias", "std", "rms", "max|e|", "w_bias", "w_std");
  struct Setting {
    const char* name;
    const LocalizerParams* p;
    double read;
  };
  const Setting settings[] = {{"tuned", &tuned, 4.0}, {"tuned", &tuned, 2.0},
                              {"tuned", &tuned, 8.0}, {"header", &header, 4.0}};
  const Scene scenes[] = {{"die", false}, {"row", true}};
  for (const Setting& st : settings) {
    CameraParams cam;
    cam.read_noise_grey = st.read;
    for (const Scene& sc : scenes) {
      for (double speed : {0.0, kSpeed}) {
        for (bool sub : {false, true}) {
          LocalizerParams lp = *st.p;
          lp.subpixel = sub;
          const Accuracy a = run_accuracy(cam, lp, sc, speed, frames, seed);
          char motion[32];
          if (speed == 0.0) {
            std::snprintf(motion, sizeof(motion), "rest");
          } else {
            std::snprintf(motion, sizeof(motion), "%.2fm/s=%.0fum", speed,
                          speed * cam.exposure_s * 1e6);
          }
          std::printf("%-6s %-8s %-5s %-11s %5.1f %7.2f %+9.4f %8.4f %8.4f %9.4f %+8.3f %8.3f\n",
                      st.name, sub ? "subpixel" : "pixel", sc.name, motion, st.read,
                      100.0 * a.found / frames, a.bias * 1e6, a.sd * 1e6, a.rms * 1e6,
                      a.max_abs * 1e6, a.width_bias * 1e6, a.width_sd * 1e6);
        }
      }
    }
  }

  std::printf("\nLATENCY of locate() per frame (sub-pixel, default camera, steady_clock; rendering "
              "not timed) [ms]\n");
  std::printf("%-6s %-5s %-9s %7s %9s %9s %9s %9s\n", "params", "scene", "roi_px", "found%", "p50",
              "p99", "max", "mean");
  struct LatencySetting {
    const char* name;
    const LocalizerParams* p;
    Scene scene;
  };
  const LatencySetting lsettings[] = {
      {"tuned", &tuned, {"die", false}}, {"tuned", &tuned, {"row", true}},
      {"header", &header, {"row", true}}};
  for (const LatencySetting& ls : lsettings) {
    for (int size : {128, 256, 512}) {
      const Latency l = run_latency(size, *ls.p, ls.scene, frames, seed);
      char roi[32];
      std::snprintf(roi, sizeof(roi), "%dx%d", size, size);
      std::printf("%-6s %-5s %-9s %7.2f %9.4f %9.4f %9.4f %9.4f\n", ls.name, ls.scene.name, roi,
                  100.0 * l.found / frames, l.p50, l.p99, l.max, l.mean);
    }
  }

  std::printf("\nRENDER time per frame (default camera with noise, row of dies, steady_clock) [ms]; "
              "read = one pass over the frame's pixels (cv::sum), the floor of any renderer\n");
  std::printf("%-9s %9s %9s %9s %7s\n", "roi_px", "p50", "p99", "read_p50", "ratio");
  for (int size : {128, 256, 512}) {
    const RenderLatency r = run_render_latency(size, frames, seed);
    char roi[32];
    std::snprintf(roi, sizeof(roi), "%dx%d", size, size);
    std::printf("%-9s %9.4f %9.4f %9.4f %7.1f\n", roi, r.p50, r.p99, r.read_p50, r.p50 / r.read_p50);
  }
  return 0;
}
