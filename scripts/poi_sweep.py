#!/usr/bin/python3
"""Design-space sweep of the closed loop on the single-process runner poi_run.

A sweep file (YAML, e.g. config/sweep_camera.yaml) names a base scenario file,
the parameters to vary (the scenario file's own keys, e.g. sensors.h_vision_ms)
and the Monte Carlo seeds.  Every point is the base scenario with the point's
values merged in, run as

    poi_run POINT.yaml --machine M --seed S --seeds N --json

and gives one row per die in ONE tidy table (CSV; Parquet beside it when
pyarrow is importable): the point's key and status, every swept parameter, the
seeds and every per-die statistic (SSE / MAE / ST mean, median, p95, the share
that never settles, the offset error spread against the filter's predicted
sigma, the statistical floor sigma_vision / sqrt(frames)).

usage:
  poi_sweep.py SWEEP.yaml [--out TABLE.csv] [--workers N] [--scheduler tcp://HOST:PORT | local]
               [--poi-run PATH] [--timeout S] [--dry-run] [--quiet]
  poi_sweep.py SWEEP.yaml --bench [--bench-points N] [--workers N]

Parallel: --workers N (default os.cpu_count()) runs N poi_run processes at
once on this machine; --scheduler tcp://HOST:PORT submits the same function
(run_point) to a Dask cluster through dask.distributed.Client, and
--scheduler local starts a dask.distributed.LocalCluster of --workers
single-threaded worker processes.  A worker needs only the Python standard
library and poi_run at the path given by --poi-run (the point's scenario text
travels with the task, so no shared file system is needed).

Resume: each point has a stable key (SHA-256 of the merged scenario, the
machine, the first seed and the number of seeds); points whose rows are
already in the output table are not run again, rows are appended as points
finish, so an interrupted sweep continues where it stopped when the same
command is run again.  A point poi_run refuses (exit code 2: a bad value or
combination, e.g. fusion larsen with tau_vision >= h_vision) is recorded with
status 'refused' and poi_run's message; a point that fails otherwise (crash,
timeout, unreadable output) is recorded as 'failed' and run again next time.

The table's columns, one row per (point, die):
  key, status (ok | refused | failed), error    the point's key; poi_run's message if not ok
  scenario, machine, seed, seeds                base scenario file, machine, first seed, seeds
  <every key of set, grid and zip>              e.g. sensors.h_vision_ms (lists as JSON)
  die, n_dies, offset_um                        the die, the point's dies, its offset Delta_i
  h_vision_ms, tau_vision_ms, fusion, bias      as poi_run ran them
  vision_sigma_um, frames_fused, floor_sigma_um the filter's vision sigma (synthetic:
                                                sensors.sigma_vision_um; full: localizer.sigma_um
                                                and a given sensors.sigma_vision_um in quadrature),
                                                frames fused for this die (single run at seed),
                                                sigma / sqrt(frames)
  sse_{mean,median,p95,std}_um, mae_..._um, st_{mean,median,p95,std}_ms, st_never_share
                                                over the seeds (ST median / p95 empty when more
                                                than half / 5 % of the runs never settle)
  offset_error_mean_um, offset_error_std_um, offset_sigma_predicted_um, offset_std_ratio
                                                Monte Carlo spread of the offset estimate against
                                                the filter's predicted sigma
  single_sse_um, single_mae_um, single_st_ms    the single run at seed
  run_frames_{received,fused,gated,stale_die,too_old}, run_slip_alarms
                                                the single run's estimator diagnostics (all dies)
  elapsed_s, host                               wall time of the point and where it ran

Exit codes: 0 done (refused points included), 1 bad sweep definition or
arguments, 3 some points failed (run again to retry them), 130 interrupted.
"""
import argparse
import concurrent.futures
import copy
import csv
import hashlib
import io
import itertools
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import time

PROG = "poi_sweep"
MACHINES = ("synthetic", "full")
SWEEP_KEYS = ("name", "base", "machine", "seed", "seeds", "output", "timeout_s", "set", "grid", "zip", "exclude")
SPECIAL_AXES = ("scenario", "machine")  # axis keys that are not scenario-file keys
SEEDS_RANGE = (1, 100000)
SEED_RANGE = (0, 2**31 - 1)
TIMEOUT_RANGE = (1.0, 86400.0)
DEFAULT_TIMEOUT_S = 600.0
NOT_HASHED = ("name", "seed_table1")  # scenario keys that do not change a result

# The per-die statistics of poi_run --json (variants[0].mc[i]) and their columns.
STAT_COLUMNS = []
for _m, _unit in (("sse", "um"), ("mae", "um"), ("st", "ms")):
    for _s in ("mean", "median", "p95", "std"):
        STAT_COLUMNS.append(("%s_%s_%s" % (_m, _s, _unit), "%s_%s" % (_m, _unit), _s))
DIE_COLUMNS = (["die", "n_dies", "offset_um", "h_vision_ms", "tau_vision_ms", "fusion", "bias", "vision_sigma_um",
                "frames_fused", "floor_sigma_um"]
               + [c for c, _, _ in STAT_COLUMNS]
               + ["st_never_share", "offset_error_mean_um", "offset_error_std_um", "offset_sigma_predicted_um",
                  "offset_std_ratio", "single_sse_um", "single_mae_um", "single_st_ms"])
RUN_COLUMNS = ["run_frames_received", "run_frames_fused", "run_frames_gated", "run_frames_stale_die",
               "run_frames_too_old", "run_slip_alarms", "elapsed_s", "host"]
HEAD_COLUMNS = ["key", "status", "error", "scenario", "machine", "seed", "seeds"]


class SweepError(Exception):
    """A bad sweep definition or argument: the message names the key, the value and the accepted range."""


# ---------------------------------------------------------------------------
# The function every worker runs (local threads and Dask workers alike).
# Standard library only: a Dask worker needs nothing else installed.

def run_point(task):
    """Runs one sweep point on poi_run and returns its outcome as a plain dict.

    task: key, yaml (the merged scenario text), poi_run (path on the worker),
    machine, seed, seeds, timeout_s.  Returns key, status ('ok', 'refused' or
    'failed'), error, result (the trimmed JSON of poi_run) or None, elapsed_s,
    host."""
    import json as _json
    import os as _os
    import shutil as _shutil
    import socket as _socket
    import subprocess as _subprocess
    import tempfile as _tempfile
    import time as _time

    t0 = _time.monotonic()
    out = {"key": task["key"], "status": "failed", "error": "", "result": None, "host": _socket.gethostname()}
    tmp = _tempfile.mkdtemp(prefix="poi_sweep_")
    try:
        path = _os.path.join(tmp, "point_%s.yaml" % task["key"])
        with open(path, "w") as f:
            f.write(task["yaml"])
        cmd = [task["poi_run"], path, "--machine", task["machine"], "--seed", str(task["seed"]),
               "--seeds", str(task["seeds"]), "--json"]
        try:
            p = _subprocess.run(cmd, capture_output=True, text=True, timeout=task["timeout_s"])
        except _subprocess.TimeoutExpired:
            out["error"] = "poi_run did not finish within %g s (timeout_s)" % task["timeout_s"]
            return out
        except OSError as e:
            out["error"] = "cannot run poi_run '%s' on host %s: %s" % (task["poi_run"], out["host"], e)
            return out
        msg = " ".join(p.stderr.strip().splitlines()[-3:])
        for prefix in ("poi_run: " + path + ": ", "poi_run: "):
            if msg.startswith(prefix):
                msg = msg[len(prefix):]
                break
        msg = msg.replace(path, "<point>")
        if p.returncode == 2:  # poi_run refuses the scenario: deterministic, recorded for good
            out["status"], out["error"] = "refused", msg or "refused by poi_run (exit code 2)"
            return out
        if p.returncode != 0:
            out["error"] = "poi_run exit code %d: %s" % (p.returncode, msg)
            return out
        try:
            d = _json.loads(p.stdout)
            v = d["variants"][0]
            out["result"] = {"machine": d.get("machine"), "h_vision_ms": d.get("h_vision_ms"),
                             "tau_vision_ms": d.get("tau_vision_ms"), "fusion": v.get("fusion"),
                             "bias": v.get("bias"), "mc_seeds": v.get("mc_seeds"), "single": v["single"],
                             "mc": v["mc"], "diagnostics": v.get("diagnostics", {})}
        except (ValueError, KeyError, IndexError, TypeError) as e:
            out["error"] = "cannot read poi_run's JSON output: %s" % e
            return out
        out["status"] = "ok"
        return out
    finally:
        out["elapsed_s"] = _time.monotonic() - t0
        _shutil.rmtree(tmp, ignore_errors=True)


def check_poi_run(path):
    """On a worker: None if poi_run is runnable at path, else the reason (used before a Dask sweep)."""
    import os as _os
    import socket as _socket
    if _os.path.isfile(path) and _os.access(path, _os.X_OK):
        return None
    return "%s: poi_run not found or not executable at '%s'" % (_socket.gethostname(), path)


# ---------------------------------------------------------------------------
# The sweep definition.

def _fmt(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else repr(v) if isinstance(v, str) else str(v)


def _load_yaml(path, what):
    import yaml
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except OSError as e:
        raise SweepError("%s: cannot read %s '%s': %s" % (PROG, what, path, e.strerror or e))
    except yaml.YAMLError as e:
        raise SweepError("%s: %s '%s' is not valid YAML: %s" % (PROG, what, path, e))
    return data


def _int_in(where, key, value, lo, hi):
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise SweepError("%s: %s = %s: must be an integer in [%d, %d]" % (where, key, _fmt(value), lo, hi))
    return value


def _flatten(d, prefix=""):
    """Nested mapping -> {dotted.key: value} (lists and scalars are leaves)."""
    flat = {}
    for k, v in d.items():
        key = prefix + str(k)
        if isinstance(v, dict) and v:
            flat.update(_flatten(v, key + "."))
        else:
            flat[key] = v
    return flat


def set_key(scenario, key, value):
    """Sets a dotted key in a nested scenario mapping; value None removes it (poi_run's default)."""
    parts = key.split(".")
    node = scenario
    for p in parts[:-1]:
        if not isinstance(node.get(p), dict):
            node[p] = {}
        node = node[p]
    if value is None:
        node.pop(parts[-1], None)
    else:
        node[parts[-1]] = copy.deepcopy(value)


def _canonical(v):
    """Numbers as floats (1 and 1.0 are the same point), mappings sorted: a stable text for the key."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, dict):
        return {str(k): _canonical(x) for k, x in sorted(v.items(), key=lambda kv: str(kv[0]))}
    if isinstance(v, (list, tuple)):
        return [_canonical(x) for x in v]
    return str(v)


def point_key(scenario, machine, seed, seeds):
    s = {k: v for k, v in scenario.items() if k not in NOT_HASHED}
    text = json.dumps({"scenario": _canonical(s), "machine": machine, "seed": seed, "seeds": seeds},
                      sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class Sweep:
    """A parsed, validated sweep file: its points (dicts of parameter values) and their scenarios."""

    def __init__(self, path):
        self.path = path
        self.dir = os.path.dirname(os.path.abspath(path))
        data = _load_yaml(path, "sweep file")
        where = path
        if not isinstance(data, dict):
            raise SweepError("%s: must be a mapping with the keys %s" % (where, ", ".join(SWEEP_KEYS)))
        for k in data:
            if k not in SWEEP_KEYS:
                raise SweepError("%s: unknown key '%s' (accepted: %s)" % (where, k, ", ".join(SWEEP_KEYS)))
        self.name = str(data.get("name", os.path.splitext(os.path.basename(path))[0]))
        if "base" not in data and "scenario" not in (data.get("grid") or {}):
            raise SweepError("%s: base: missing (the scenario file every point starts from)" % where)
        self.base = data.get("base")
        if self.base is not None and not isinstance(self.base, str):
            raise SweepError("%s: base = %s: must be a scenario file name" % (where, _fmt(self.base)))
        self.machine = data.get("machine")
        if self.machine is not None and self.machine not in MACHINES:
            raise SweepError("%s: machine = %s: must be one of %s" % (where, _fmt(self.machine), ", ".join(MACHINES)))
        self.seed = _int_in(where, "seed", data.get("seed", 1), *SEED_RANGE)
        self.seeds = _int_in(where, "seeds", data.get("seeds", 50), *SEEDS_RANGE)
        t = data.get("timeout_s", DEFAULT_TIMEOUT_S)
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not TIMEOUT_RANGE[0] <= t <= TIMEOUT_RANGE[1]:
            raise SweepError("%s: timeout_s = %s: must be a number in [%g, %g]" % ((where, _fmt(t)) + TIMEOUT_RANGE))
        self.timeout_s = float(t)
        out = data.get("output")
        if out is not None and not isinstance(out, str):
            raise SweepError("%s: output = %s: must be a file name (.csv)" % (where, _fmt(out)))
        self.output = out or None  # relative to the current directory

        fixed = data.get("set") or {}
        if not isinstance(fixed, dict):
            raise SweepError("%s: set = %s: must be a mapping of scenario keys to values" % (where, _fmt(fixed)))
        self.fixed = _flatten(fixed)
        for k in self.fixed:
            if k in SPECIAL_AXES or k == "seed":
                raise SweepError("%s: set.%s: not a scenario key here (use the top-level '%s')" % (
                    where, k, "base" if k == "scenario" else k))

        # Axes: each is (keys, list of value tuples).
        self.axes = []
        grid = data.get("grid") or {}
        if not isinstance(grid, dict):
            raise SweepError("%s: grid = %s: must be a mapping of keys to lists of values" % (where, _fmt(grid)))
        for k, vals in grid.items():
            self._check_values(where, "grid." + str(k), vals)
            self.axes.append(((str(k),), [(v,) for v in vals]))
        zips = data.get("zip") or []
        if isinstance(zips, dict):
            zips = [zips]
        if not isinstance(zips, list):
            raise SweepError("%s: zip = %s: must be a mapping (or a list of mappings) of keys to lists" % (
                where, _fmt(zips)))
        for i, z in enumerate(zips):
            zw = "zip" if len(zips) == 1 else "zip[%d]" % i
            if not isinstance(z, dict) or not z:
                raise SweepError("%s: %s = %s: must be a mapping of keys to lists of equal length" % (
                    where, zw, _fmt(z)))
            lens = set()
            for k, vals in z.items():
                self._check_values(where, "%s.%s" % (zw, k), vals)
                lens.add(len(vals))
            if len(lens) != 1:
                raise SweepError("%s: %s: the lists have lengths %s: must be equal (the values vary together)" % (
                    where, zw, ", ".join(str(len(v)) for v in z.values())))
            keys = tuple(str(k) for k in z)
            self.axes.append((keys, list(zip(*[z[k] for k in z]))))
        self.params = [k for keys, _ in self.axes for k in keys]
        seen = set()
        for k in self.params + list(self.fixed):
            if k in seen:
                raise SweepError("%s: %s: set more than once (in set, grid or zip)" % (where, k))
            seen.add(k)
            if k == "seed":
                raise SweepError("%s: seed: the Monte Carlo seeds are the top-level 'seed' and 'seeds'" % where)

        ex = data.get("exclude") or []
        if not isinstance(ex, list) or not all(isinstance(e, dict) and e for e in ex):
            raise SweepError("%s: exclude = %s: must be a list of mappings {swept key: value}" % (where, _fmt(ex)))
        self.exclude = []
        for i, e in enumerate(ex):
            e = _flatten(e)
            for k in e:
                if k not in self.params:
                    raise SweepError("%s: exclude[%d].%s: not a swept key (swept: %s)" % (
                        where, i, k, ", ".join(self.params) or "none"))
            self.exclude.append(e)

        # Base scenarios (one, or one per value of a 'scenario' axis).
        self.bases = {}
        names = [self.base] if self.base is not None else []
        if "scenario" in self.params:
            for keys, vals in self.axes:
                if "scenario" in keys:
                    j = keys.index("scenario")
                    for v in vals:
                        if not isinstance(v[j], str):
                            raise SweepError("%s: scenario = %s: must be a scenario file name" % (where, _fmt(v[j])))
                        names.append(v[j])
        if "machine" in self.params:
            for keys, vals in self.axes:
                if "machine" in keys:
                    for v in vals:
                        if v[keys.index("machine")] not in MACHINES:
                            raise SweepError("%s: machine = %s: must be one of %s" % (
                                where, _fmt(v[keys.index("machine")]), ", ".join(MACHINES)))
        for n in names:
            p = n if os.path.isabs(n) else os.path.join(self.dir, n)
            try:
                s = _load_yaml(p, "scenario file")
            except SweepError as e:
                raise SweepError("%s: %s = '%s': %s" % (where, "base" if n == self.base else "scenario", n,
                                                        str(e).split(": ", 1)[1]))
            if s is None:
                s = {}
            if not isinstance(s, dict):
                raise SweepError("%s: scenario file '%s' must be a mapping" % (where, n))
            self.bases[n] = s
        self.points = self._expand()

    @staticmethod
    def _check_values(where, key, vals):
        if not isinstance(vals, list) or not vals:
            raise SweepError("%s: %s = %s: must be a non-empty list of values" % (where, key, _fmt(vals)))
        for v in vals:
            if isinstance(v, float) and not math.isfinite(v):
                raise SweepError("%s: %s = %s: values must be finite" % (where, key, _fmt(vals)))

    def _expand(self):
        """Every point in order (the first axis varies slowest): its values, scenario, machine and key."""
        points, keys_seen, self.duplicates = [], set(), 0
        for combo in itertools.product(*[vals for _, vals in self.axes]):
            values = {}
            for (keys, _), vals in zip(self.axes, combo):
                values.update(zip(keys, vals))
            if any(all(values.get(k) == v for k, v in e.items()) for e in self.exclude):
                continue
            base_name = values.get("scenario", self.base)
            scenario = copy.deepcopy(self.bases[base_name])
            for k, v in self.fixed.items():
                set_key(scenario, k, v)
            for k, v in values.items():
                if k not in SPECIAL_AXES:
                    set_key(scenario, k, v)
            machine = values.get("machine", self.machine)
            if machine is None:
                machine = (scenario.get("simulation") or {}).get("machine", "synthetic")
            scenario["seed"] = self.seed
            key = point_key(scenario, machine, self.seed, self.seeds)
            if key in keys_seen:
                self.duplicates += 1
                continue
            keys_seen.add(key)
            offsets = (scenario.get("dies") or {}).get("offsets_um", [20, 15, 10, 5, 0])
            points.append({"key": key, "values": values, "scenario": scenario, "machine": machine,
                           "base": base_name, "offsets": offsets if isinstance(offsets, list) else None})
        return points

    def columns(self):
        params = [k for k in list(self.fixed) + self.params if k not in SPECIAL_AXES]
        return HEAD_COLUMNS + params + DIE_COLUMNS + RUN_COLUMNS

    def task(self, point, poi_run):
        import yaml
        return {"key": point["key"], "yaml": yaml.safe_dump(point["scenario"], sort_keys=False),
                "poi_run": poi_run, "machine": point["machine"], "seed": self.seed, "seeds": self.seeds,
                "timeout_s": self.timeout_s}


def probe_keys(sweep, submit):
    """Refuses the sweep if a swept or fixed key is not a scenario key.

    Each key is set alone (to its first value) on the first base scenario and
    checked with `poi_run --print-model`; 'unknown key' there is a definition
    error, any other refusal is a point's business (recorded per point)."""
    first = {}
    for k, v in sweep.fixed.items():
        first[k] = ("set." + k, v)
    for keys, vals in sweep.axes:
        for j, k in enumerate(keys):
            if k not in SPECIAL_AXES:
                first[k] = ("%s.%s" % ("grid" if len(keys) == 1 else "zip", k), vals[0][j])
    if not first:
        return
    base = sweep.bases[sweep.points[0]["base"]] if sweep.points else next(iter(sweep.bases.values()))
    probes = []
    for k, (where, v) in first.items():
        s = copy.deepcopy(base)
        set_key(s, k, v)
        probes.append((k, where, v, s))
    outs = submit([(k, s) for k, _, _, s in probes])
    for (k, where, v, _), out in zip(probes, outs):
        if out["status"] == "refused" and "unknown key" in out["error"]:
            raise SweepError("%s: %s = %s: not a scenario key (poi_run: %s)" % (
                sweep.path, where, _fmt(v), out["error"]))
        if out["status"] == "failed" and out["error"].startswith("cannot run poi_run"):
            raise SweepError("%s: %s" % (PROG, out["error"]))


def probe_point(task):
    """Like run_point, with --print-model: parses and validates the scenario only."""
    import os as _os
    import subprocess as _subprocess
    import tempfile as _tempfile
    import shutil as _shutil
    tmp = _tempfile.mkdtemp(prefix="poi_sweep_probe_")
    try:
        path = _os.path.join(tmp, "probe.yaml")
        with open(path, "w") as f:
            f.write(task["yaml"])
        try:
            p = _subprocess.run([task["poi_run"], path, "--print-model"], capture_output=True, text=True,
                                timeout=task["timeout_s"])
        except (OSError, _subprocess.TimeoutExpired) as e:
            return {"status": "failed", "error": "cannot run poi_run '%s': %s" % (task["poi_run"], e)}
        msg = p.stderr.strip().replace("poi_run: " + path + ": ", "")
        return {"status": "ok" if p.returncode == 0 else "refused" if p.returncode == 2 else "failed",
                "error": msg}
    finally:
        _shutil.rmtree(tmp, ignore_errors=True)


# ---------------------------------------------------------------------------
# The table.

def _cell(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, (list, dict)):
        return json.dumps(v, separators=(",", ":"))
    return str(v)


def vision_sigma(scenario, machine):
    """The filter's vision noise sigma [um]: estimator.sigma_vision_um when given, else
    sensors.sigma_vision_um on the synthetic machine;
    on the full one localizer.sigma_um, with sensors.sigma_vision_um (added to the image when
    the file gives it) in quadrature; poi_run's defaults when absent."""
    sensors = scenario.get("sensors") or {}
    given = (scenario.get("estimator") or {}).get("sigma_vision_um")
    if given is not None:
        return given  # estimator.sigma_vision_um: the filter's R_v on either machine
    if machine == "full":
        loc = (scenario.get("localizer") or {}).get("sigma_um", 0.05)
        return math.hypot(loc, sensors["sigma_vision_um"]) if "sigma_vision_um" in sensors else loc
    return sensors.get("sigma_vision_um", 3.5)


def rows_for(sweep, point, out):
    """The table rows (dicts) of one finished point: one per die."""
    head = {"key": point["key"], "status": out["status"], "error": out.get("error", ""),
            "scenario": point["base"], "machine": point["machine"], "seed": sweep.seed, "seeds": sweep.seeds}
    for k, v in sweep.fixed.items():
        head[k] = v
    for k, v in point["values"].items():
        if k not in SPECIAL_AXES:
            head[k] = v
    tail = {"elapsed_s": round(out.get("elapsed_s", 0.0), 4), "host": out.get("host", "")}
    res = out.get("result")
    sigma_v = vision_sigma(point["scenario"], point["machine"])
    rows = []
    if out["status"] != "ok" or not res:
        offsets = point["offsets"]
        if offsets:
            for i, off in enumerate(offsets):
                rows.append(dict(head, die=i + 1, n_dies=len(offsets),
                                 offset_um=off if isinstance(off, (int, float)) else None, **tail))
        else:
            rows.append(dict(head, die=None, n_dies=1, **tail))
        return rows
    diag = res.get("diagnostics") or {}
    for k in ("frames_received", "frames_fused", "frames_gated", "frames_stale_die", "frames_too_old", "slip_alarms"):
        tail["run_" + k] = diag.get(k)
    n = len(res["mc"])
    for i, mc in enumerate(res["mc"]):
        single = res["single"][i] if i < len(res["single"]) else {}
        r = dict(head, die=mc.get("die", i + 1), n_dies=n, offset_um=single.get("offset_um"),
                 h_vision_ms=res.get("h_vision_ms"), tau_vision_ms=res.get("tau_vision_ms"),
                 fusion=res.get("fusion"), bias=res.get("bias"), vision_sigma_um=sigma_v,
                 frames_fused=single.get("frames_fused"))
        frames = single.get("frames_fused")
        r["floor_sigma_um"] = (sigma_v / math.sqrt(frames)) if frames else None
        for col, metric, stat in STAT_COLUMNS:
            r[col] = (mc.get(metric) or {}).get(stat)
        r["st_never_share"] = (mc.get("st_ms") or {}).get("never_share")
        for k in ("offset_error_mean_um", "offset_error_std_um", "offset_sigma_predicted_um"):
            r[k] = mc.get(k)
        if r["offset_error_std_um"] is not None and r["offset_sigma_predicted_um"]:
            r["offset_std_ratio"] = r["offset_error_std_um"] / r["offset_sigma_predicted_um"]
        r["single_sse_um"] = single.get("sse_um")
        r["single_mae_um"] = single.get("mae_um")
        r["single_st_ms"] = single.get("st_ms")
        r.update(tail)
        rows.append(r)
    return rows


def read_table(path):
    """(header, rows, clean): the rows of an existing table; clean is False when a torn last line
    (an interrupted write) or a malformed row was dropped."""
    if not os.path.exists(path):
        return None, [], True
    with open(path, newline="") as f:
        text = f.read()
    clean = True
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]  # the last line was cut by an interruption
        clean = False
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    rows = []
    if header is None:
        return None, [], clean
    for rec in reader:
        if len(rec) != len(header):
            clean = False
            continue
        rows.append(dict(zip(header, rec)))
    return header, rows, clean


def finished_keys(rows):
    """Keys whose rows are complete (one per die) and final (ok or refused), and the rows to keep."""
    by_key = {}
    for r in rows:
        by_key.setdefault(r.get("key", ""), []).append(r)
    done, keep = set(), []
    for key, rs in by_key.items():
        try:
            n = int(rs[0].get("n_dies") or 0)
        except ValueError:
            n = 0
        statuses = {r.get("status") for r in rs}
        dies = {r.get("die") for r in rs}
        if key and n == len(rs) == len(dies) and len(statuses) == 1 and statuses <= {"ok", "refused"}:
            done.add(key)
            keep.extend(rs)
    return done, keep


def write_table(path, header, rows):
    """Writes the whole table atomically (temporary file + rename)."""
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".poi_sweep_", suffix=".csv", dir=d)
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes it 0600
    with os.fdopen(fd, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        for r in rows:
            w.writerow([r.get(c, "") for c in header])
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_parquet(csv_path):
    """The same table as Parquet when pyarrow is importable; returns its path or None."""
    try:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
    except ImportError:
        return None
    pq_path = os.path.splitext(csv_path)[0] + ".parquet"
    try:
        pq.write_table(pacsv.read_csv(csv_path), pq_path)
    except Exception as e:  # noqa: BLE001 - the CSV is the table; Parquet is a convenience
        sys.stderr.write("%s: no Parquet copy (%s: %s); the CSV is complete\n" % (PROG, type(e).__name__, e))
        return None
    return pq_path


class Lock:
    """One sweep writes a table at a time (flock on TABLE.lock, removed at the end)."""

    def __init__(self, path):
        self.path = path + ".lock"
        self.f = None

    def __enter__(self):
        import fcntl
        self.f = open(self.path, "w")
        try:
            fcntl.flock(self.f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.f.close()
            raise SweepError("%s: another poi_sweep is writing '%s' (lock %s)" % (
                PROG, self.path[:-5], self.path))
        return self

    def __exit__(self, *exc):
        try:
            os.unlink(self.path)
        except OSError:
            pass
        self.f.close()


# ---------------------------------------------------------------------------
# Executors: the same function on local threads (each runs a poi_run process)
# or on a Dask cluster.

def _tag(future, task):
    future.poi_key = task["key"]
    return future


def _outcome(future):
    """The future's result; an exception in the worker (a worker that died, a lost connection)
    becomes a failed point, run again next time, instead of ending the sweep."""
    try:
        return future.result()
    except KeyboardInterrupt:
        raise
    except Exception as e:  # noqa: BLE001 - recorded as the point's error
        return {"key": future.poi_key, "status": "failed", "error": "worker error: %s: %s" % (type(e).__name__, e),
                "result": None, "host": "", "elapsed_s": 0.0}


class LocalExecutor:
    def __init__(self, workers):
        self.workers = workers
        self.pool = concurrent.futures.ThreadPoolExecutor(max_workers=workers)
        self.label = "local, %d worker%s" % (workers, "" if workers == 1 else "s")

    def submit_all(self, fn, tasks):
        return [_tag(self.pool.submit(fn, t), t) for t in tasks]

    def as_completed(self, futures):
        for f in concurrent.futures.as_completed(futures):
            yield _outcome(f)

    def map(self, fn, tasks):
        return list(self.pool.map(fn, tasks))

    def close(self, cancel=False):
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


class DaskExecutor:
    def __init__(self, scheduler, workers, quiet=False):
        try:
            import dask.distributed as dd
        except ImportError:
            raise SweepError("%s: --scheduler needs dask.distributed (Debian: apt-get install python3-distributed "
                             "python3-dask)" % PROG)
        self.dd = dd
        self.cluster = None
        # Ship this module's functions by value when it is imported (not __main__): the workers
        # need not have poi_sweep.py on their path.
        try:
            import cloudpickle
            mod = sys.modules.get(run_point.__module__)
            if mod is not None and mod.__name__ != "__main__":
                cloudpickle.register_pickle_by_value(mod)
        except (ImportError, AttributeError, ValueError):
            pass
        t0 = time.monotonic()
        if scheduler == "local":
            import logging
            import warnings
            warnings.filterwarnings("ignore", category=DeprecationWarning, module="tornado")
            logging.getLogger("distributed").setLevel(logging.WARNING if not quiet else logging.ERROR)
            self.cluster = dd.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           dashboard_address=None)
            self.client = dd.Client(self.cluster)
        else:
            if not scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://", "ws://", "wss://")):
                raise SweepError("%s: --scheduler = '%s': must be tcp://HOST:PORT (a dask scheduler) or 'local'" % (
                    PROG, scheduler))
            try:
                self.client = dd.Client(scheduler, timeout=30)
            except (OSError, TimeoutError) as e:
                raise SweepError("%s: --scheduler = '%s': cannot connect: %s" % (PROG, scheduler, e))
        self.start_s = time.monotonic() - t0
        info = self.client.scheduler_info()
        self.workers = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        self.label = "Dask %s, %d worker thread%s" % (
            "LocalCluster" if self.cluster else scheduler, self.workers, "" if self.workers == 1 else "s")

    def check_poi_run(self, path):
        bad = [r for r in self.client.run(check_poi_run, path).values() if r]
        if bad:
            raise SweepError("%s: --poi-run: %s" % (PROG, "; ".join(bad)))

    def submit_all(self, fn, tasks):
        return [_tag(self.client.submit(fn, t, pure=False, key="poi-%s-%s" % (fn.__name__, t["key"]), retries=0), t)
                for t in tasks]

    def as_completed(self, futures):
        by_key = {f.key: f for f in futures}  # dask's as_completed yields equal futures, not ours
        for f in self.dd.as_completed(futures):
            yield _outcome(by_key.get(f.key, f))

    def map(self, fn, tasks):
        futs = [self.client.submit(fn, t, pure=False) for t in tasks]
        return self.client.gather(futs)

    def close(self, cancel=False):
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


# ---------------------------------------------------------------------------

def default_poi_run():
    """poi_run beside this script (install tree), in the workspace's install tree, or on PATH."""
    env = os.environ.get("POI_RUN")
    if env:
        return env
    here = os.path.dirname(os.path.abspath(__file__))
    for cand in (os.path.join(here, "poi_run"),
                 os.path.join(here, "..", "install", "poi_motion", "lib", "poi_motion", "poi_run")):
        if os.path.isfile(cand) and os.access(cand, os.X_OK):
            return os.path.abspath(cand)
    return shutil.which("poi_run") or "poi_run"


class Progress:
    def __init__(self, total, skipped, quiet):
        self.total, self.done, self.quiet = total, skipped, quiet
        self.computed = self.refused = self.failed = 0
        self.t0 = time.monotonic()
        self.last = 0.0
        self.printed = None

    def rate(self):
        dt = time.monotonic() - self.t0
        return self.computed / dt if dt > 0 else 0.0

    def update(self, status, force=False):
        if status is not None:
            self.done += 1
            self.computed += 1
            self.refused += status == "refused"
            self.failed += status == "failed"
        now = time.monotonic()
        if self.quiet or self.printed == self.done or (not force and now - self.last < 1.0 and self.done < self.total):
            return
        self.last, self.printed = now, self.done
        r = self.rate()
        left = (self.total - self.done) / r if r > 0 else float("nan")
        sys.stderr.write("%s: %d / %d points  (%d refused, %d failed)  %.2f points/s  %s left\n" % (
            PROG, self.done, self.total, self.refused, self.failed, r,
            "%.0f s" % left if math.isfinite(left) else "?"))
        sys.stderr.flush()


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def run_sweep(sweep, out_path, executor, poi_run, quiet=False, dry_run=False):
    """Runs every point not yet in the table; returns the summary dict."""
    header_now = sweep.columns()
    with Lock(out_path):
        header, rows, clean = read_table(out_path)
        done, keep = finished_keys(rows)
        dropped = len(rows) - len(keep)
        if header is not None:
            union = header_now + [c for c in header if c not in header_now]
            if union != header or dropped or not clean:
                # torn / failed / incomplete rows are removed (their points run again), new columns added
                write_table(out_path, union, keep)
                header = union
        else:
            header = header_now
        todo = [p for p in sweep.points if p["key"] not in done]
        skipped = len(sweep.points) - len(todo)
        summary = {"points": len(sweep.points), "skipped": skipped, "computed": 0, "refused": 0, "failed": 0,
                   "dropped_rows": dropped, "out": out_path, "seconds": 0.0, "duplicates": sweep.duplicates}
        if not quiet:
            sys.stderr.write("%s: %s: %d points x %d seeds (%s machine%s), %d already in %s, %d to compute on %s\n" % (
                PROG, sweep.name, len(sweep.points), sweep.seeds,
                "/".join(sorted({p["machine"] for p in sweep.points})) or "-",
                (", %d duplicate point(s) computed once" % sweep.duplicates) if sweep.duplicates else "",
                skipped, out_path, len(todo), executor.label if executor else "-"))
            if dropped:
                sys.stderr.write("%s: dropped %d row(s) of unfinished or failed points; they run again\n" % (
                    PROG, dropped))
        if dry_run:
            try:
                for p in todo:
                    print("%s  %s  %s" % (p["key"], p["machine"], json.dumps(p["values"])))
                sys.stdout.flush()
            except BrokenPipeError:  # e.g. | head
                sys.stdout = open(os.devnull, "w")
            return summary
        if not os.path.exists(out_path):
            write_table(out_path, header, [])
        if not todo:
            return summary
        by_key = {p["key"]: p for p in sweep.points}
        progress = Progress(len(sweep.points), skipped, quiet)
        old = signal.signal(signal.SIGTERM, _raise_interrupt)
        futures = []
        try:
            futures = executor.submit_all(run_point, [sweep.task(p, poi_run) for p in todo])
            last_sync = time.monotonic()
            with open(out_path, "a", newline="") as f:
                for out in executor.as_completed(futures):
                    rs = rows_for(sweep, by_key[out["key"]], out)
                    buf = io.StringIO()
                    w = csv.writer(buf, lineterminator="\n")
                    for r in rs:
                        w.writerow([_cell(r.get(c)) for c in header])
                    f.write(buf.getvalue())  # one write per point
                    f.flush()
                    if time.monotonic() - last_sync > 1.0:
                        os.fsync(f.fileno())
                        last_sync = time.monotonic()
                    summary["computed"] += 1
                    if out["status"] == "failed" and not quiet:
                        sys.stderr.write("%s: point %s %s failed: %s\n" % (
                            PROG, out["key"], json.dumps(by_key[out["key"]]["values"]), out["error"]))
                    progress.update(out["status"])
                os.fsync(f.fileno())
        except KeyboardInterrupt:
            for fu in futures:
                try:
                    fu.cancel()
                except Exception:  # noqa: BLE001 - best effort on the way out
                    pass
            summary["interrupted"] = True
        finally:
            signal.signal(signal.SIGTERM, old)
            summary["seconds"] = time.monotonic() - progress.t0
            progress.update(None, force=True)
        summary["refused"] = progress.refused
        summary["failed"] = progress.failed
    return summary


def bench(sweep, poi_run, workers, n_points):
    """Points per second with 1 process, with every core and on a local Dask cluster (rows on stdout)."""
    points = sweep.points[:n_points]
    cores = os.cpu_count() or 1
    tasks = [sweep.task(p, poi_run) for p in points]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print("poi_sweep bench: %d points of %s (%d seeds each, %s machine), %d cores (os.cpu_count), "
          "load average %.2f at start" % (len(points), sweep.path, sweep.seeds,
                                          "/".join(sorted({p["machine"] for p in points})), cores, load))
    run_point(tasks[0])  # warm the file cache
    print("%-28s %7s %7s %8s %9s %8s" % ("mode", "workers", "points", "wall_s", "points/s", "speedup"))
    results, base_rate = {}, None
    modes = [("local, 1 process", lambda: LocalExecutor(1)),
             ("local, every core", lambda: LocalExecutor(workers or cores)),
             ("Dask LocalCluster", lambda: DaskExecutor("local", workers or cores, quiet=True))]
    for label, make in modes:
        ex = make()
        try:
            t0 = time.monotonic()
            outs = list(ex.as_completed(ex.submit_all(run_point, tasks)))
            dt = time.monotonic() - t0
        finally:
            ex.close()
        rate = len(tasks) / dt
        base_rate = base_rate or rate
        extra = "  (cluster start %.1f s, not counted)" % ex.start_s if isinstance(ex, DaskExecutor) else ""
        print("%-28s %7d %7d %8.2f %9.2f %8.2f%s" % (label, ex.workers, len(tasks), dt, rate, rate / base_rate, extra))
        sys.stdout.flush()
        results[label] = {o["key"]: json.dumps(o.get("result"), sort_keys=True) + o["status"] for o in outs}
    same = len({json.dumps(r, sort_keys=True) for r in results.values()}) == 1
    if hasattr(os, "getloadavg"):
        print("load average %.2f at the end (other processes share these cores)" % os.getloadavg()[0])
    print("identical results in every mode: %s" % ("yes" if same else "NO"))
    return 0 if same else 1


def main(argv=None):
    ap = argparse.ArgumentParser(prog="poi_sweep.py", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 1)[1] + "\nconfig/sweep_camera.yaml documents every "
                                 "sweep key.")
    ap.add_argument("sweep", help="sweep definition (YAML)")
    ap.add_argument("--out", help="output table (.csv); default: the sweep's 'output', else SWEEP.csv, both "
                    "relative to the current directory")
    ap.add_argument("--workers", type=int, default=None,
                    help="parallel poi_run processes here, or LocalCluster workers (default: os.cpu_count())")
    ap.add_argument("--scheduler", help="tcp://HOST:PORT of a Dask scheduler, or 'local' for a LocalCluster")
    ap.add_argument("--poi-run", default=None, help="poi_run path (on the workers too); default: beside this "
                    "script, the workspace install tree, $POI_RUN or PATH")
    ap.add_argument("--timeout", type=float, default=None, help="seconds per point (default: the sweep's "
                    "timeout_s, %g)" % DEFAULT_TIMEOUT_S)
    ap.add_argument("--dry-run", action="store_true", help="list the points still to compute and stop")
    ap.add_argument("--bench", action="store_true", help="measure points per second: 1 process, every core, "
                    "local Dask cluster")
    ap.add_argument("--bench-points", type=int, default=None, help="points in --bench (default 20 x cores)")
    ap.add_argument("--quiet", action="store_true", help="no progress on stderr")
    a = ap.parse_args(argv)
    try:
        cores = os.cpu_count() or 1
        if a.workers is not None and not 1 <= a.workers <= 4096:
            raise SweepError("%s: --workers = %d: must be an integer in [1, 4096]" % (PROG, a.workers))
        if a.timeout is not None and not TIMEOUT_RANGE[0] <= a.timeout <= TIMEOUT_RANGE[1]:
            raise SweepError("%s: --timeout = %g: must lie in [%g, %g] s" % ((PROG, a.timeout) + TIMEOUT_RANGE))
        sweep = Sweep(a.sweep)
        if a.timeout is not None:
            sweep.timeout_s = a.timeout
        if not sweep.points:
            raise SweepError("%s: no points (every combination is excluded)" % a.sweep)
        poi_run = a.poi_run or default_poi_run()
        if a.bench:
            n = a.bench_points or 20 * cores
            if not 1 <= n <= 100000:
                raise SweepError("%s: --bench-points = %d: must be an integer in [1, 100000]" % (PROG, n))
            probe_keys(sweep, lambda items: [probe_point({"yaml": _dump(s), "poi_run": poi_run, "timeout_s": 60})
                                             for _, s in items])
            return bench(sweep, poi_run, a.workers, n)
        out_path = a.out or sweep.output or os.path.splitext(os.path.basename(a.sweep))[0] + ".csv"
        if not out_path.endswith(".csv"):
            raise SweepError("%s: %s = '%s': must end in .csv" % (PROG, "--out" if a.out else "output", out_path))
        if os.path.dirname(out_path):
            os.makedirs(os.path.dirname(out_path), exist_ok=True)
        if a.scheduler:
            executor = DaskExecutor(a.scheduler, a.workers or cores, quiet=a.quiet)
        else:
            executor = LocalExecutor(a.workers or cores)
        try:
            if isinstance(executor, DaskExecutor):
                executor.check_poi_run(poi_run)
            probe_keys(sweep, lambda items: executor.map(
                probe_point, [{"yaml": _dump(s), "poi_run": poi_run, "timeout_s": 60} for _, s in items]))
            s = run_sweep(sweep, out_path, executor, poi_run, quiet=a.quiet, dry_run=a.dry_run)
        finally:
            executor.close(cancel=True)
    except SweepError as e:
        sys.stderr.write("%s\n" % e)
        return 1
    if a.dry_run:
        return 0
    if s.get("interrupted"):
        sys.stderr.write("%s: interrupted: %d of %d points in %s; run the same command again to continue\n" % (
            PROG, s["skipped"] + s["computed"], s["points"], out_path))
        return 130
    pq = None
    if s["computed"] or not os.path.exists(os.path.splitext(out_path)[0] + ".parquet"):
        pq = write_parquet(out_path)
    if not a.quiet:
        sys.stderr.write("%s: %d points: %d computed (%d refused, %d failed), %d already done; %.1f s%s -> %s%s\n" % (
            PROG, s["points"], s["computed"], s["refused"], s["failed"], s["skipped"], s["seconds"],
            (", %.2f points/s" % (s["computed"] / s["seconds"])) if s["computed"] and s["seconds"] > 0 else "",
            out_path, (" and " + pq) if pq else ""))
    return 3 if s["failed"] else 0


def _dump(scenario):
    import yaml
    return yaml.safe_dump(scenario, sort_keys=False)


if __name__ == "__main__":
    sys.exit(main())
