#!/usr/bin/python3
"""The statistical-floor targets of issue 2, checked on the single-process runner.

A die offset seen in n frames of sigma_vision = 3.5 um cannot be known better
than sigma/sqrt(n).  The augmented-bias estimator must reach, for every die of
both scenarios (MISSION.md, issue 2):
  h_vision = 1 ms: SSE mean <= 0.45 um, p95 <= 1.1 um, MAE mean <= 0.85 um
                   (<= 1.2 um for a die whose offset is unknown until its first frame);
  h_vision = 8 ms: SSE mean <= 1.35 um, p95 <= 3.3 um, MAE mean <= 2.1 um
                   (<= 2.4 um where only 6 frames see the die);
and its predicted offset sigma must equal the Monte Carlo spread.  The means
are taken over 1000 seeds: with 200 the standard error of a mean SSE is ~5 %
of it, so a target set 12 % above the floor would be decided by luck.
These limits are tight already: at most 1.33x the measured 1000-seed values
(SSE mean 1.07-1.27x, p95 1.08-1.28x, MAE mean 1.04-1.33x), so unlike
test_full_machine_targets.py (Table I, 10-40x) no measured-value bands are added.

usage: test_floor_targets.py PATH/TO/poi_run CONFIG_DIR
"""
import json
import os
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import summary_main  # noqa: E402
import timed_run  # noqa: E402

POI_RUN = sys.argv[1] if len(sys.argv) > 1 else "poi_run"
CONFIG = sys.argv[2] if len(sys.argv) > 2 else os.path.join(HERE, "..", "config")
SEEDS = 1000


# One --compare run of 1000 seeds takes ~4 s on the shared 2-core machine; 60 s (15x)
# only stops a hung poi_run (timed_run names the command).
RUN_TIMEOUT_S = 60


def run(cfg):
    out = timed_run.run([POI_RUN, os.path.join(CONFIG, cfg + ".yaml"), "--compare", "--seeds", str(SEEDS), "--json"],
                        timeout=RUN_TIMEOUT_S, capture_output=True).stdout
    return json.loads(out)


RESULTS = {}


def results(cfg):
    if cfg not in RESULTS:
        RESULTS[cfg] = run(cfg)
    return RESULTS[cfg]


def variant(res, bias):
    for v in res["variants"]:
        if v["bias"] == bias:
            return v
    raise AssertionError("no variant with bias " + bias)


class FloorTargets(unittest.TestCase):
    def check(self, cfg, sse_mean, sse_p95, mae_mean, mae_unknown, mae_six):
        res = results(cfg)
        aug = variant(res, "augmented")
        self.assertEqual(aug["mc_seeds"], SEEDS)
        for single, mc in zip(aug["single"], aug["mc"]):
            die = mc["die"]
            where = "%s die %d" % (cfg, die)
            self.assertLessEqual(mc["sse_um"]["mean"], sse_mean, where)
            self.assertLessEqual(mc["sse_um"]["p95"], sse_p95, where)
            limit = mae_mean
            if die == 1 and abs(single["offset_um"]) > 1.0:
                limit = mae_unknown  # the prior (0) is wrong until the first frame
            if single["frames_fused"] <= 6:
                limit = mae_six
            self.assertLessEqual(mc["mae_um"]["mean"], limit, where)
            # Consistency: predicted sigma of the offset = Monte Carlo spread (+-10 %, ~4.5 standard errors).
            ratio = mc["offset_error_std_um"] / mc["offset_sigma_predicted_um"]
            self.assertAlmostEqual(ratio, 1.0, delta=0.10, msg=where)
            print("  %-14s die %d  SSE mean %.3f p95 %.3f  MAE mean %.3f  ST median %s never %.0f%%  "
                  "offset std %.3f / predicted %.3f um" % (
                      cfg, die, mc["sse_um"]["mean"], mc["sse_um"]["p95"], mc["mae_um"]["mean"],
                      "never" if mc["st_ms"]["median"] is None else "%.2f ms" % mc["st_ms"]["median"],
                      100 * mc["st_ms"]["never_share"], mc["offset_error_std_um"],
                      mc["offset_sigma_predicted_um"]))

    def test_scenario1_hv1(self):
        self.check("scenario1_hv1", 0.45, 1.1, 0.85, 1.2, 2.4)

    def test_scenario2_hv1(self):
        self.check("scenario2_hv1", 0.45, 1.1, 0.85, 1.2, 2.4)

    def test_scenario1_hv8(self):
        self.check("scenario1_hv8", 1.35, 3.3, 2.1, 2.4, 2.4)

    def test_scenario2_hv8(self):
        self.check("scenario2_hv8", 1.35, 3.3, 2.1, 2.4, 2.4)

    def test_encoder_only_misses_by_the_offset(self):
        for cfg in ("scenario1_hv1", "scenario2_hv8"):
            enc = variant(results(cfg), "none")
            for single, mc in zip(enc["single"], enc["mc"]):
                self.assertAlmostEqual(mc["sse_um"]["mean"], abs(single["offset_um"]), delta=0.1,
                                       msg="%s die %d" % (cfg, mc["die"]))

    def test_augmented_beats_the_paper_faithful_mode(self):
        for cfg in ("scenario1_hv1", "scenario1_hv8", "scenario2_hv1", "scenario2_hv8"):
            res = results(cfg)
            aug, paper = variant(res, "augmented"), variant(res, "threshold")
            for a, p in zip(aug["mc"], paper["mc"]):
                self.assertLess(a["sse_um"]["mean"], p["sse_um"]["mean"], "%s die %d" % (cfg, a["die"]))
                self.assertLess(a["mae_um"]["mean"], p["mae_um"]["mean"], "%s die %d" % (cfg, a["die"]))


if __name__ == "__main__":
    summary_main.run()
