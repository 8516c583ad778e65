#!/usr/bin/env python3
"""Whole-run benchmark of mmslam against its peers on one simulator scenario (issue 9).

Called by scripts/bench.sh (which builds mmslam and picks the Python); see that file for usage.

For every mmslam mode (fused = VLP-16 + Horizon + IMU, velodyne = VLP-16 + IMU, livox =
Horizon + IMU) it runs `mmslam run BAG --rig rig.toml --out DIR [--lidars NAME] [--config FILE]`
under `/usr/bin/time -v` (`--mmslam-config FILE` gives every mmslam run that configuration, e.g.
`[odometry] mode = "window"`; its text is kept in bench.json and bench.md; `--label TEXT` tags the
mmslam rows, e.g. "mmslam fused (V+H+IMU) [window]", so two script runs can be put side by
side), reads `run.json` (`timings.stages_s`, `status.sweeps`) and scores `trajectory.tum` with
`mmslam eval --gt gt.tum` (SE(3)-aligned ATE). Then it runs the peers on the same ROS 1 bag,
one at a time, each under `/usr/bin/time -v`:

- KISS-ICP 1.3.0 (`kiss_icp_pipeline`, VLP-16 topic only, scripts/peers/kiss_<--kiss-config>.yaml);
- RKO-LIO 0.4.0 (VLP-16 + IMU, scripts/peers/rko_lio_run.py: the CLI's pipeline with the IMU
  acceleration converted from g to m/s^2);
- GenZ-LIO 0.1.1 (`genz_lio_pipeline run`, VLP-16 + IMU, its default/velodyne.yaml with the
  rig's extrinsic).

Every peer trajectory is converted to world_from_body (body = IMU frame, the frame of gt.tum)
and scored with the same `mmslam eval --gt gt.tum` call as mmslam; as a frame check it is also
scored in the VLP-16 frame against gt_velodyne_sweeps.tum (both numbers must agree to a few mm;
a wrong extrinsic or frame convention shows up as a large difference on rotation-heavy data).

Outputs in --out: bench.json (everything: machine, commands, versions, per-run numbers),
bench.md (the tables) and bench_<scenario>.png (per-stage ms per sweep of mmslam as stacked
bars next to every tool's end-to-end ms per sweep). A failing tool gives a row saying so.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

REPO = Path(__file__).resolve().parent.parent
STAGES = ["decode", "sync", "deskew", "features", "merge", "odometry", "mapping", "loops", "output"]
MODES = {"fused": [], "velodyne": ["--lidars", "velodyne"], "livox": ["--lidars", "livox"]}
MODE_LABEL = {"fused": "mmslam fused (V+H+IMU)", "velodyne": "mmslam V+IMU", "livox": "mmslam H+IMU"}
PEER_LABEL = {"kiss": "KISS-ICP (V)", "rko": "RKO-LIO (V+IMU)", "genz": "GenZ-LIO (V+IMU)"}
G_M_S2 = 9.80665


# ---------------------------------------------------------------- small helpers

def log(msg: str) -> None:
    print(f"[bench {dt.datetime.now(dt.timezone.utc):%H:%M:%S}] {msg}", flush=True)


def loadavg() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def parse_time_v(path: Path) -> dict:
    """Wall, user, sys seconds and max RSS from a `/usr/bin/time -v` report."""
    out: dict = {}
    if not path.exists():
        return out
    for line in path.read_text().splitlines():
        key, _, val = line.strip().rpartition(": ")
        if key == "User time (seconds)":
            out["user_s"] = float(val)
        elif key == "System time (seconds)":
            out["sys_s"] = float(val)
        elif key.startswith("Elapsed (wall clock) time"):
            parts = [float(p) for p in val.split(":")]
            out["wall_s"] = sum(p * 60 ** i for i, p in enumerate(reversed(parts)))
        elif key == "Maximum resident set size (kbytes)":
            out["max_rss_mb"] = int(val) / 1024.0
        elif key == "Exit status":
            out["exit_status"] = int(val)
    if "user_s" in out and "sys_s" in out:
        out["cpu_s"] = out["user_s"] + out["sys_s"]
    return out


def sample_memory(proc: subprocess.Popen, period_s: float = 0.25) -> dict:
    """Waits for proc (nice -> /usr/bin/time -> tool) while sampling the tool's
    /proc/<pid>/status: peaks of VmRSS (what `time -v` reports as max RSS), RssAnon (heap,
    i.e. what the process holds) and RssFile (mapped file pages, e.g. a memory-mapped bag)."""
    peak = {"peak_vm_rss_mb": 0.0, "peak_rss_anon_mb": 0.0, "peak_rss_file_mb": 0.0}
    keys = {"VmRSS:": "peak_vm_rss_mb", "RssAnon:": "peak_rss_anon_mb", "RssFile:": "peak_rss_file_mb"}
    while proc.poll() is None:
        try:
            kids = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
            for line in Path(f"/proc/{kids[0]}/status").read_text().splitlines() if kids else []:
                k = keys.get(line.split(" ", 1)[0].split("\t", 1)[0])
                if k:
                    peak[k] = max(peak[k], int(line.split()[1]) / 1024.0)
        except (OSError, IndexError, ValueError):
            pass
        time.sleep(period_s)
    return peak


def timed(cmd: list[str], workdir: Path, name: str, nice: int, env: dict | None = None) -> dict:
    """Runs cmd under nice + /usr/bin/time -v; stdout+stderr go to workdir/<name>.log."""
    workdir.mkdir(parents=True, exist_ok=True)
    tfile = workdir / f"{name}.time"
    tfile.unlink(missing_ok=True)
    full = ["nice", "-n", str(nice), "/usr/bin/time", "-v", "-o", str(tfile), *cmd]
    load0 = loadavg()
    log(f"{name}: {' '.join(cmd)}")
    t0 = time.monotonic()
    with open(workdir / f"{name}.log", "w") as logf:
        proc = subprocess.Popen(full, stdout=logf, stderr=subprocess.STDOUT, cwd=workdir,
                                env={**os.environ, **(env or {})})
        mem = sample_memory(proc)
        rc = proc.returncode
    res = parse_time_v(tfile)
    res.update(mem)
    res.setdefault("wall_s", time.monotonic() - t0)
    res.update(rc=rc, command=" ".join(cmd), load_before=load0, load_after=loadavg())
    log(f"{name}: rc {rc}, wall {res['wall_s']:.1f} s, cpu {res.get('cpu_s', float('nan')):.1f} s, "
        f"max RSS {res.get('max_rss_mb', float('nan')):.0f} MB")
    return res


def log_tail(workdir: Path, name: str, n: int = 3) -> str:
    try:
        lines = [l for l in (workdir / f"{name}.log").read_text(errors="replace").splitlines() if l.strip()]
    except OSError:
        return ""
    return " / ".join(lines[-n:])[-400:]


def read_tum(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = [l.split() for l in path.read_text().splitlines() if l.strip() and not l.startswith("#")]
    a = np.array(rows, dtype=np.float64).reshape(-1, 8)
    return a[:, 0], a[:, 1:]


def tum_to_mats(p: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (len(p), 1, 1))
    T[:, :3, 3] = p[:, :3]
    T[:, :3, :3] = Rotation.from_quat(p[:, 3:7]).as_matrix()
    return T


def write_tum(path: Path, stamps, T: np.ndarray) -> None:
    q = Rotation.from_matrix(T[:, :3, :3]).as_quat()
    with open(path, "w") as f:
        for s, Ti, qi in zip(stamps, T, q):
            st = s if isinstance(s, str) else f"{s:.9f}"
            f.write(f"{st} {Ti[0, 3]:.9f} {Ti[1, 3]:.9f} {Ti[2, 3]:.9f} "
                    f"{qi[0]:.9f} {qi[1]:.9f} {qi[2]:.9f} {qi[3]:.9f}\n")


def mmslam_eval(binary: Path, gt: Path, est: Path) -> dict:
    """SE(3)-aligned APE/RPE/end-to-end from `mmslam eval --json` (the same call for every row)."""
    p = subprocess.run([str(binary), "eval", "--gt", str(gt), str(est), "--json"],
                       capture_output=True, text=True)
    if p.returncode != 0:
        return {"error": (p.stderr.strip() or p.stdout.strip())[-300:]}
    r = json.loads(p.stdout)["results"][0]
    keys = ["ape.trans.rmse", "ape.trans.max", "ape.rot_deg.rmse", "rpe.trans.rmse",
            "end_to_end.m", "n_matched", "n_est"]
    return {k: r.get(k) for k in keys}


# ---------------------------------------------------------------- scenario facts

class Scenario:
    def __init__(self, d: Path):
        self.dir = d.resolve()
        self.name = self.dir.name
        self.bag = self.dir / f"{self.name}.bag"
        self.rig_path = self.dir / "rig.toml"
        self.gt = self.dir / "gt.tum"
        self.gt_velo = self.dir / "gt_velodyne_sweeps.tum"
        for p in (self.bag, self.rig_path, self.gt, self.gt_velo):
            if not p.exists():
                raise SystemExit(f"bench: {p} is missing (is {d} a simulator scenario directory?)")
        rig = tomllib.loads(self.rig_path.read_text())["sensors"]
        self.velodyne = rig["velodyne"]
        self.imu = rig["imu"]
        ext = self.velodyne["body_from_sensor"]
        self.body_from_velodyne = np.eye(4)
        self.body_from_velodyne[:3, :3] = Rotation.from_quat(ext["rotation_xyzw"]).as_matrix()
        self.body_from_velodyne[:3, 3] = ext["translation"]
        if any(abs(s["time_offset_s"]) > 0 for s in rig.values()):
            log("note: the rig has non-zero clock offsets; the peers get none of them")
        self.accel_scale = G_M_S2 if self.imu.get("accel_unit", "m/s^2") == "g" else 1.0
        stamps, _ = read_tum(self.gt)
        self.duration_s = float(stamps[-1] - stamps[0])
        self.velo_stamps = [l.split()[0] for l in self.gt_velo.read_text().splitlines()
                            if l.strip() and not l.startswith("#")]
        self.n_velodyne = len(self.velo_stamps)
        self.bag_mb = self.bag.stat().st_size / 1e6


# ---------------------------------------------------------------- mmslam

def mmslam_label(mode: str, a) -> str:
    """The row label of an mmslam mode, with the --label tag if one was given."""
    return f"{MODE_LABEL[mode]} [{a.label}]" if getattr(a, "label", None) else MODE_LABEL[mode]


def run_mmslam(binary: Path, sc: Scenario, mode: str, out: Path, a) -> dict:
    wd = out / f"mmslam_{mode}"
    shutil.rmtree(wd, ignore_errors=True)
    cmd = [str(binary), "run", str(sc.bag), "--rig", str(sc.rig_path), "--out", str(wd / "run"),
           *MODES[mode]]
    if a.threads:
        cmd += ["--threads", str(a.threads)]
    if a.no_loops:
        cmd.append("--no-loops")
    if a.mmslam_config:
        cmd += ["--config", str(a.mmslam_config)]
    row = {"tool": "mmslam", "mode": mode, "label": mmslam_label(mode, a),
           **timed(cmd, wd, "mmslam", a.nice)}
    rj = wd / "run" / "run.json"
    if row["rc"] != 0 or not rj.exists():
        row["error"] = f"mmslam run failed (rc {row['rc']}): {log_tail(wd, 'mmslam')}"
        return row
    doc = json.loads(rj.read_text())
    t = doc.get("timings", {})
    sweeps = doc.get("status", {}).get("sweeps") or len(doc.get("frames", []))
    row["sweeps"] = sweeps
    row["verdict"] = doc.get("status", {}).get("verdict")
    row["stages_ms_per_sweep"] = {k: t.get("stages_s", {}).get(f"{k}_s", 0.0) * 1e3 / max(sweeps, 1)
                                  for k in STAGES}
    row["window_ms_per_sweep"] = t.get("stages_s", {}).get("window_s", 0.0) * 1e3 / max(sweeps, 1)
    row["inproc_ms_per_sweep"] = t.get("ms_per_sweep")
    row["eval"] = mmslam_eval(binary, sc.gt, wd / "run" / "trajectory.tum")
    return row


# ---------------------------------------------------------------- peers

def venv_version(py: Path, dist: str) -> str:
    p = subprocess.run([str(py), "-c", f"import importlib.metadata as m; print(m.version('{dist}'))"],
                       capture_output=True, text=True)
    return p.stdout.strip() if p.returncode == 0 else "not installed"


def score_peer(binary: Path, sc: Scenario, stamps, world_from_x: np.ndarray, x_is_body: bool, wd: Path) -> dict:
    """Writes the trajectory in the body and VLP-16 frames and scores both."""
    bv = sc.body_from_velodyne
    if x_is_body:
        wb, wv = world_from_x, world_from_x @ bv
    else:
        wv, wb = world_from_x, world_from_x @ np.linalg.inv(bv)
    write_tum(wd / "est_body.tum", stamps, wb)
    write_tum(wd / "est_velodyne.tum", stamps, wv)
    ev = mmslam_eval(binary, sc.gt, wd / "est_body.tum")
    ev_v = mmslam_eval(binary, sc.gt_velo, wd / "est_velodyne.tum")
    ev["velodyne_frame_ape.trans.rmse"] = ev_v.get("ape.trans.rmse", ev_v.get("error"))
    return ev


def peer_start(out: Path, tool: str, py: Path, dist: str) -> tuple[Path, dict]:
    """A fresh work folder for the tool and the start of its row (with the installed version)."""
    wd = out / tool
    shutil.rmtree(wd, ignore_errors=True)
    wd.mkdir(parents=True)
    return wd, {"tool": tool, "label": PEER_LABEL[tool], "version": venv_version(py, dist)}


def run_kiss(binary: Path, sc: Scenario, out: Path, a) -> dict:
    wd, row = peer_start(out, "kiss", a.venv_peers / "bin" / "python", "kiss-icp")
    cfg = REPO / "scripts" / "peers" / f"kiss_{a.kiss_config}.yaml"
    exe = a.venv_peers / "bin" / "kiss_icp_pipeline"
    row["config"] = str(cfg.relative_to(REPO))
    if not exe.exists():
        return {**row, "error": f"{exe} missing (install .venv-peers, docs/benchmarks.md)"}
    cmd = [str(exe), "--config", str(cfg), "--topic", str(sc.velodyne["topic"]), str(sc.bag)]
    row.update(timed(cmd, wd, "kiss", a.nice, env={"kiss_icp_out_dir": str(wd / "runs"), "COLUMNS": "120"}))
    npys = sorted((wd / "runs").glob("*/*_poses.npy"))
    if row["rc"] != 0 or not npys:
        return {**row, "error": f"KISS-ICP failed (rc {row['rc']}): {log_tail(wd, 'kiss')}"}
    T = np.load(npys[-1])  # world(first scan)_from_velodyne at each sweep end, in message order
    if len(T) != sc.n_velodyne:
        return {**row, "error": f"KISS-ICP gave {len(T)} poses for {sc.n_velodyne} sweeps"}
    row["sweeps"] = len(T)
    m = re.search(r"Average Runtime\D*([\d.]+)", (npys[-1].parent / "result_metrics.log").read_text()
                  if (npys[-1].parent / "result_metrics.log").exists() else "")
    if m:
        row["self_reported_ms_per_sweep"] = float(m.group(1))
    # Stamp pose i with the header stamp of sweep i (KISS's own TUM has bag log times, 4 decimals).
    row["eval"] = score_peer(binary, sc, sc.velo_stamps, T, x_is_body=False, wd=wd)
    return row


def run_rko(binary: Path, sc: Scenario, out: Path, a) -> dict:
    py = a.venv_peers / "bin" / "python"
    wd, row = peer_start(out, "rko", py, "rko_lio")
    if row["version"] == "not installed":
        return {**row, "error": "rko_lio is not installed in .venv-peers"}
    bv = sc.body_from_velodyne
    q = Rotation.from_matrix(bv[:3, :3]).as_quat()
    # base = body (the IMU frame): imu2base = identity, lidar2base = base_from_lidar = body_from_velodyne.
    cfg = {
        "extrinsic_imu2base_quat_xyzw_xyz": [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        "extrinsic_lidar2base_quat_xyzw_xyz": [*map(float, q), *map(float, bv[:3, 3])],
        "lidar_timestamps": {"force_relative": True},
        "lio": {"initialization_phase": True, "max_num_threads": a.peer_threads},
    }
    if a.rko_config == "indoor":  # peers.md's room config; the 1 m default voxel drifts in the office
        cfg["lio"].update(voxel_size=0.5, max_range=30.0)
    (wd / "rko.yaml").write_text(json.dumps(cfg, indent=1))  # JSON is YAML
    bagdir = wd / "bag"
    bagdir.mkdir()
    (bagdir / sc.bag.name).symlink_to(sc.bag)  # RKO-LIO reads a folder of ROS 1 bags
    cmd = [str(py), str(REPO / "scripts" / "peers" / "rko_lio_run.py"), "--config", str(wd / "rko.yaml"),
           "--imu", str(sc.imu["topic"]), "--lidar", str(sc.velodyne["topic"]),
           "--accel-scale", repr(sc.accel_scale), "--log-dir", str(wd / "results"), "--run-name", sc.name,
           str(bagdir)]
    row["config"] = cfg
    row.update(timed(cmd, wd, "rko", a.nice))
    tums = sorted((wd / "results").glob("*/*_tum.txt"))
    if row["rc"] != 0 or not tums:
        return {**row, "error": f"RKO-LIO failed (rc {row['rc']}): {log_tail(wd, 'rko')}"}
    stamps, p = read_tum(tums[-1])  # world_from_base(=body) at each scan end (header + last point time)
    row["sweeps"] = len(stamps)
    m = re.search(r"Register Scan - Profiling results:\s*Execution count: \d+\s*Average time: ([\d.]+)\s*ms",
                  (wd / "rko.log").read_text(errors="replace"))
    if m:
        row["self_reported_ms_per_sweep"] = float(m.group(1))
    row["eval"] = score_peer(binary, sc, stamps, tum_to_mats(p), x_is_body=True, wd=wd)
    return row


def run_genz(binary: Path, sc: Scenario, out: Path, a) -> dict:
    wd, row = peer_start(out, "genz", a.venv_genz / "bin" / "python", "genz-lio")
    exe = a.venv_genz / "bin" / "genz_lio_pipeline"
    if not exe.exists():
        return {**row, "error": f"{exe} missing (install .venv-genz, docs/benchmarks.md)"}
    base = wd / "velodyne_default.yaml"
    subprocess.run([str(exe), "export-config", "default/velodyne.yaml", str(base)], check=False,
                   capture_output=True)
    if not base.exists():
        return {**row, "error": "genz_lio_pipeline export-config default/velodyne.yaml failed"}
    import yaml  # available in .venv-peers (PyYAML)
    cfg = yaml.safe_load(base.read_text())
    bv = sc.body_from_velodyne
    cfg["common"]["lidar_topic"] = str(sc.velodyne["topic"])
    cfg["common"]["imu_topic"] = str(sc.imu["topic"])
    cfg["runtime"]["max_threads"] = a.peer_threads
    # "LiDAR pose in the IMU body frame" = body_from_velodyne; R row-major.
    cfg["mapping"]["extrinsic_t"] = [float(x) for x in bv[:3, 3]]
    cfg["mapping"]["extrinsic_r"] = [float(x) for x in bv[:3, :3].reshape(-1)]
    (wd / "genz.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    row["config"] = {"base": "default/velodyne.yaml", "common": cfg["common"], "runtime": cfg["runtime"],
                     "extrinsic_t": cfg["mapping"]["extrinsic_t"], "extrinsic_r": cfg["mapping"]["extrinsic_r"]}
    cmd = [str(exe), "run", str(sc.bag), "-c", str(wd / "genz.yaml"), "-o", str(wd / "out"),
           "--max-threads", str(a.peer_threads)]
    row.update(timed(cmd, wd, "genz", a.nice, env={"COLUMNS": "120"}))
    tum = wd / "out" / f"{sc.bag.stem}_tum.txt"
    if row["rc"] != 0 or not tum.exists():
        return {**row, "error": f"GenZ-LIO failed (rc {row['rc']}): {log_tail(wd, 'genz')}"}
    stamps, p = read_tum(tum)  # world_from_IMU/body at each scan end
    row["sweeps"] = len(stamps)
    m = re.search(r"frame time\s*│?\s*([\d.]+) ms mean", (wd / "genz.log").read_text(errors="replace"))
    if m:
        row["self_reported_ms_per_sweep"] = float(m.group(1))
    row["eval"] = score_peer(binary, sc, stamps, tum_to_mats(p), x_is_body=True, wd=wd)
    return row


PEERS = {"kiss": run_kiss, "rko": run_rko, "genz": run_genz}


# ---------------------------------------------------------------- derived numbers, report

def derive(row: dict, sc: Scenario) -> None:
    """End-to-end numbers from the process measurements (decode and start-up included)."""
    n = row.get("sweeps") or (sc.n_velodyne if row.get("tool") != "mmslam" else 0)
    if row.get("error") or not n or "wall_s" not in row:
        return
    row["ms_per_sweep_wall"] = row["wall_s"] * 1e3 / n
    row["ms_per_sweep_cpu"] = row.get("cpu_s", float("nan")) * 1e3 / n
    row["sweeps_per_s"] = n / row["wall_s"]
    row["realtime_factor"] = sc.duration_s / row["wall_s"]
    row["realtime_factor_cpu"] = sc.duration_s / row["cpu_s"] if row.get("cpu_s") else None


def median_row(rows: list[dict]) -> dict:
    """The run with the median wall time (the lower middle one for an even count), with every
    run's wall and CPU seconds; a failed run wins only if all failed."""
    ok = sorted((r for r in rows if r.get("ms_per_sweep_wall") and not r.get("error")),
                key=lambda r: r["wall_s"])
    if not ok:
        return rows[-1]
    row = dict(ok[(len(ok) - 1) // 2])
    if len(rows) > 1:
        row["repeats"] = [{"round": r.get("round"), "wall_s": r.get("wall_s"), "cpu_s": r.get("cpu_s"),
                           "error": r.get("error")} for r in rows]
    return row


def fmt(v, p=1):
    return f"{v:.{p}f}" if isinstance(v, (int, float)) and v == v else "–"


def machine_info() -> dict:
    model = ""
    try:
        model = next(l.split(":", 1)[1].strip() for l in subprocess.run(
            ["lscpu"], capture_output=True, text=True).stdout.splitlines() if l.startswith("Model name"))
    except StopIteration:
        pass
    mem = ""
    try:
        mem = next(l.split(":", 1)[1].strip() for l in open("/proc/meminfo") if l.startswith("MemTotal"))
    except (OSError, StopIteration):
        pass
    git = subprocess.run(["git", "-C", str(REPO), "describe", "--always", "--dirty"], capture_output=True,
                         text=True).stdout.strip()
    return {"cpu": model, "cores": os.cpu_count(), "mem": mem, "kernel": os.uname().release,
            "mmslam_commit": git, "python": sys.version.split()[0]}


def markdown(res: dict) -> str:
    sc = res["scenario"]
    L = [f"### {sc['name']}: {sc['duration_s']:.1f} s, {sc['n_velodyne']} VLP-16 sweeps, ROS 1 bag "
         f"{sc['bag_mb']:.0f} MB",
         "",
         f"Date {res['date_utc']}, machine: {res['machine']['cpu']}, {res['machine']['cores']} cores, "
         f"mmslam `{res['machine']['mmslam_commit']}`; load average before / after: "
         f"{res['load_start']} / {res['load_end']}. Command: `{res['command']}`",
         ""]
    cfg = res["settings"].get("mmslam_config")
    if cfg:
        L += [f"mmslam configuration (`--config {cfg['path']}`):", "", "```toml",
              cfg["text"].rstrip("\n"), "```", ""]
    L += ["| tool | wall [s] | CPU user+sys [s] | ms/sweep (wall) | ms/sweep (CPU) | sweeps/s | real-time factor "
         "(wall / CPU) | peak RSS [MB] (anon / file) | ATE RMSE [cm] | end-to-end [cm] | ATE in VLP-16 frame [cm] | note |",
         "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in res["runs"]:
        ev = r.get("eval", {})
        ate = ev.get("ape.trans.rmse")
        e2e = ev.get("end_to_end.m")
        av = ev.get("velodyne_frame_ape.trans.rmse")
        note = r.get("error") or ev.get("error") or (f"verdict {r['verdict']}" if r.get("verdict") else "")
        if r.get("version"):
            note = f"{r['version']}; {note}" if note else r["version"]
        if r.get("repeats"):
            walls = "/".join(fmt(x.get("wall_s")) for x in r["repeats"])
            rep = f"median of {len(r['repeats'])} (wall {walls} s)"
            note = f"{note}; {rep}" if note else rep
        L.append(f"| {r['label']} | {fmt(r.get('wall_s'))} | {fmt(r.get('cpu_s'))} | "
                 f"{fmt(r.get('ms_per_sweep_wall'), 2)} | {fmt(r.get('ms_per_sweep_cpu'), 2)} | "
                 f"{fmt(r.get('sweeps_per_s'))} | {fmt(r.get('realtime_factor'))} / "
                 f"{fmt(r.get('realtime_factor_cpu'))} | {fmt(r.get('max_rss_mb'), 0)} "
                 f"({fmt(r.get('peak_rss_anon_mb'), 0)} / {fmt(r.get('peak_rss_file_mb'), 0)}) | "
                 f"{fmt(ate * 100 if isinstance(ate, float) else None, 2)} | "
                 f"{fmt(e2e * 100 if isinstance(e2e, float) else None, 1)} | "
                 f"{fmt(av * 100 if isinstance(av, float) else None, 2)} | {note} |")
    mm = [r for r in res["runs"] if r["tool"] == "mmslam" and "stages_ms_per_sweep" in r]
    if mm:
        L += ["", "mmslam per stage, ms per sweep (busy time of each stage on its thread, from "
              "`run.json` `timings`: decode and sync run on the reader thread, mapping and loops "
              "partly on the back end, beside the estimator, so the sum exceeds the wall time; "
              "`window` is part of `odometry`):", "",
              "| mode | " + " | ".join(STAGES) + " | sum | (window) |",
              "|---|" + "---:|" * (len(STAGES) + 2)]
        for r in mm:
            s = r["stages_ms_per_sweep"]
            L.append(f"| {r['label']} | " + " | ".join(fmt(s[k], 2) for k in STAGES) +
                     f" | {fmt(sum(s.values()), 2)} | {fmt(r['window_ms_per_sweep'], 2)} |")
    if res.get("ratios"):
        L += ["", "Peer time / mmslam fused time (> 1: mmslam is faster):", "",
              "| peer | wall ratio | CPU ratio |", "|---|---:|---:|"]
        for k, v in res["ratios"].items():
            L.append(f"| {PEER_LABEL[k]} | {fmt(v['wall'], 1)} | {fmt(v['cpu'], 1)} |")
    return "\n".join(L) + "\n"


def plot(res: dict, path: Path) -> str | None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "matplotlib missing: no plot"
    runs = res["runs"]
    mm = [r for r in runs if r["tool"] == "mmslam" and "stages_ms_per_sweep" in r]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [1, 1.3]})
    bottom = np.zeros(len(mm))
    colors = plt.cm.tab10(np.arange(len(STAGES)))
    for i, k in enumerate(STAGES):
        v = np.array([r["stages_ms_per_sweep"][k] for r in mm])
        ax1.bar([r["mode"] for r in mm], v, bottom=bottom, color=colors[i], label=k)
        bottom += v
    for x, r in enumerate(mm):
        if r.get("ms_per_sweep_wall"):
            ax1.plot([x - 0.4, x + 0.4], [r["ms_per_sweep_wall"]] * 2, "k--", lw=1)
    ax1.axhline(5.0, color="r", lw=1, ls=":")
    ax1.text(-0.45, 5.0, " 5 ms target", color="r", va="bottom", fontsize=8)
    ax1.set_ylabel("ms per sweep")
    ax1.set_title("mmslam stages (bars, in-process) and end-to-end wall (dashed)", fontsize=9)
    ax1.legend(fontsize=7, ncol=3)
    ok = [r for r in runs if r.get("ms_per_sweep_wall")]
    x = np.arange(len(ok))
    ax2.bar(x - 0.2, [r["ms_per_sweep_wall"] for r in ok], 0.4, label="wall", color="tab:blue")
    ax2.bar(x + 0.2, [r["ms_per_sweep_cpu"] for r in ok], 0.4, label="CPU (user+sys)", color="tab:orange")
    ax2.set_yscale("log")
    ax2.axhline(5.0, color="r", lw=1, ls=":")
    ax2.axhline(100.0, color="gray", lw=1, ls=":")
    ax2.text(len(ok) - 0.5, 100.0, "real time (10 Hz)", color="gray", ha="right", va="bottom", fontsize=8)
    ax2.set_xticks(x, [r["label"].replace(" (", "\n(") for r in ok], fontsize=7)
    ax2.set_ylabel("ms per sweep, end to end (log)")
    ax2.set_title("end to end incl. decoding, /usr/bin/time", fontsize=9)
    ax2.legend(fontsize=8)
    sc = res["scenario"]
    fig.suptitle(f"{sc['name']} ({sc['duration_s']:.0f} s, {sc['n_velodyne']} sweeps), {res['date_utc']}, "
                 f"{res['machine']['cores']} cores, load {res['load_start'][0]}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario_dir", type=Path)
    ap.add_argument("--bin", type=Path, required=True, help="the mmslam binary")
    ap.add_argument("--modes", default="fused,velodyne,livox")
    ap.add_argument("--peers", default="kiss,rko,genz", help="any of kiss,rko,genz; empty for none")
    ap.add_argument("--out", type=Path, default=None, help="default results/bench/<scenario>")
    ap.add_argument("--threads", type=int, default=None, help="mmslam --threads (default: all cores)")
    ap.add_argument("--peer-threads", type=int, default=2, help="thread limit given to each peer")
    ap.add_argument("--kiss-config", default="default", choices=["default", "indoor"],
                    help="scripts/peers/kiss_<cfg>.yaml: KISS-ICP defaults, or voxel 0.3 m / range 30 m")
    ap.add_argument("--rko-config", default="default", choices=["default", "indoor"],
                    help="RKO-LIO defaults, or voxel 0.5 m / range 30 m (peers.md's room config). "
                         "GenZ-LIO always uses its default/velodyne.yaml")
    ap.add_argument("--no-loops", action="store_true", help="mmslam --no-loops")
    ap.add_argument("--mmslam-config", type=Path, default=None, metavar="FILE",
                    help="passed as --config FILE to every mmslam run (its text goes into bench.json/md)")
    ap.add_argument("--label", default=None, help="tag for the mmslam rows, e.g. window: "
                    "'mmslam fused (V+H+IMU) [window]'")
    ap.add_argument("--nice", type=int, default=10, help="niceness of every measured process")
    ap.add_argument("--repeat", type=int, default=1,
                    help="rounds of all tools, round robin; each row is the tool's median-wall run")
    ap.add_argument("--venv-peers", type=Path, default=REPO / ".venv-peers")
    ap.add_argument("--venv-genz", type=Path, default=REPO / ".venv-genz")
    ap.add_argument("--command", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    a.venv_peers, a.venv_genz = a.venv_peers.absolute(), a.venv_genz.absolute()
    if a.mmslam_config:
        a.mmslam_config = a.mmslam_config.absolute()
        if not a.mmslam_config.is_file():
            raise SystemExit(f"bench: --mmslam-config {a.mmslam_config} is not a file")
    modes = [m for m in a.modes.split(",") if m]
    peers = [p for p in a.peers.split(",") if p]
    for m in modes:
        if m not in MODES:
            raise SystemExit(f"bench: unknown mode {m!r} (fused, velodyne, livox)")
    if a.repeat < 1:
        raise SystemExit("bench: --repeat must be at least 1")
    for p in peers:
        if p not in PEERS:
            raise SystemExit(f"bench: unknown peer {p!r} (kiss, rko, genz)")
    sc = Scenario(a.scenario_dir)
    out = (a.out or REPO / "results" / "bench" / sc.name).absolute()
    out.mkdir(parents=True, exist_ok=True)
    binary = a.bin.absolute()
    res = {"date_utc": f"{dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M} UTC", "machine": machine_info(),
           "command": a.command or " ".join(sys.argv), "load_start": loadavg(),
           "scenario": {"name": sc.name, "dir": str(sc.dir), "bag": str(sc.bag), "bag_mb": sc.bag_mb,
                        "duration_s": sc.duration_s, "n_velodyne": sc.n_velodyne},
           "settings": {"nice": a.nice, "mmslam_threads": a.threads, "peer_threads": a.peer_threads,
                        "no_loops": a.no_loops, "kiss_config": a.kiss_config, "repeat": a.repeat,
                        "rko_config": a.rko_config}, "runs": []}
    if a.mmslam_config:  # only with the option, so the default bench.json is unchanged
        res["settings"]["mmslam_config"] = {"path": str(a.mmslam_config),
                                            "text": a.mmslam_config.read_text()}
    if a.label:
        res["settings"]["label"] = a.label
    jobs = [(m, lambda m=m: run_mmslam(binary, sc, m, out, a)) for m in modes]
    jobs += [(p, lambda p=p: PEERS[p](binary, sc, out, a)) for p in peers]
    # Round robin: every tool once per round, so a drift of the machine's speed within the
    # script run (tens of percent on a VM) hits all tools alike; each row is its median run.
    rounds: dict[str, list[dict]] = {key: [] for key, _ in jobs}
    for rnd in range(a.repeat):
        for key, job in jobs:
            try:
                r = job()
            except Exception as e:  # a broken tool gives a row, not a crash
                r = {"tool": key if key in PEERS else "mmslam",
                     "label": PEER_LABEL[key] if key in PEERS else mmslam_label(key, a),
                     "error": f"{type(e).__name__}: {e}"}
            derive(r, sc)
            r["round"] = rnd + 1
            rounds[key].append(r)
            res["runs"] = [median_row(rs) for rs in rounds.values() if rs]
            res["load_end"] = loadavg()
            (out / "bench.json").write_text(json.dumps(res, indent=1))  # partial results survive an abort
    fused = next((r for r in res["runs"] if r.get("mode") == "fused" and r.get("ms_per_sweep_wall")), None)
    res["ratios"] = {}
    if fused:
        for r in res["runs"]:
            if r["tool"] in PEERS and r.get("ms_per_sweep_wall"):
                res["ratios"][r["tool"]] = {"wall": r["ms_per_sweep_wall"] / fused["ms_per_sweep_wall"],
                                            "cpu": r["ms_per_sweep_cpu"] / fused["ms_per_sweep_cpu"]}
    (out / "bench.json").write_text(json.dumps(res, indent=1))
    md = markdown(res)
    (out / "bench.md").write_text(md)
    err = plot(res, out / f"bench_{sc.name}.png")
    print(md)
    if err:
        print(err)
    for k, v in res["ratios"].items():
        print(f"RATIO {sc.name} {k}/mmslam-fused: wall {v['wall']:.1f}x, CPU {v['cpu']:.1f}x")
    if fused:
        print(f"FUSED {sc.name}: {fused['ms_per_sweep_wall']:.2f} ms/sweep wall, "
              f"{fused['ms_per_sweep_cpu']:.2f} ms/sweep CPU, real-time factor {fused['realtime_factor']:.1f}x "
              f"(target >= 20x, <= 5 ms/sweep)")
    print(f"wrote {out}/bench.json, bench.md, bench_{sc.name}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
