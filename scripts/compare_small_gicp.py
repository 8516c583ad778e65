#!/usr/bin/env python3
"""Compare mmslam's GICP with small_gicp 1.0.1 (PyPI, num_threads=1) on the real pairs.

Usage: .venv-peers/bin/python scripts/compare_small_gicp.py [--realdata DIR] [--bin PATH]
Needs `cargo build --release --example gicp_pair` (binary in $CARGO_TARGET_DIR/release/examples).
Prints a Markdown table (translation / rotation differences) for docs/calibration.md and exits
non-zero when a pair differs by more than 1 cm or 0.05 degrees.
"""
import argparse, json, os, subprocess, sys, time
import numpy as np
import small_gicp as sg

VOXEL, MAX_CORR, K = 0.25, 1.0, 20


def read_xyz(path):
    if path.endswith(".ply"):
        return read_binary(path, b"end_header\n", ply=True)
    if path.endswith(".pcd"):
        return read_binary(path, b"DATA binary\n", ply=False)
    rows = []
    for line in open(path):
        vals = line.replace(",", " ").split()
        try:
            rows.append([float(v) for v in vals[:3]])
        except ValueError:
            continue
    return np.array(rows, dtype=np.float64)


def read_binary(path, end, ply):
    data = open(path, "rb").read()
    cut = data.index(end) + len(end)
    header = data[:cut].decode("ascii", "replace").split("\n")
    if ply:
        n = int(next(l.split()[2] for l in header if l.startswith("element vertex")))
        nfields = sum(1 for l in header if l.startswith("property float"))
    else:
        n = int(next(l.split()[1] for l in header if l.startswith("POINTS")))
        nfields = len(next(l for l in header if l.startswith("FIELDS")).split()) - 1
    arr = np.frombuffer(data[cut:cut + n * nfields * 4], dtype="<f4").reshape(n, nfields)
    return arr[:, :3].astype(np.float64)


def small_gicp_align(target, source, init):
    t, tree = sg.preprocess_points(target, downsampling_resolution=VOXEL, num_neighbors=K, num_threads=1)
    s, _ = sg.preprocess_points(source, downsampling_resolution=VOXEL, num_neighbors=K, num_threads=1)
    r = sg.align(t, s, tree, init_T_target_source=init, registration_type="GICP",
                 max_correspondence_distance=MAX_CORR, num_threads=1, max_iterations=100)
    return r.T_target_source, r.iterations, r.converged


def ours(binary, target_path, source_path, init, schedule):
    cmd = [binary, target_path, source_path, "--voxel", str(VOXEL), "--max-corr", str(MAX_CORR),
           "--init", " ".join(f"{v:.17g}" for v in init.reshape(-1))]
    if schedule:
        cmd.append("--schedule")
    out = json.loads(subprocess.check_output(cmd))
    return np.array(out["T_target_source"]), out["iterations"], out["converged"]


def diff(a, b):
    d = np.linalg.inv(a) @ b
    ang = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)))
    return np.linalg.norm(d[:3, 3]), ang


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--realdata", default=os.path.join(os.path.dirname(__file__), "../../../shared/realdata"))
    ap.add_argument("--bin", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"),
                                                   "release/examples/gicp_pair"))
    a = ap.parse_args()
    rp = os.path.join(a.realdata, "registration_pairs")
    pairs = [("small_gicp PLY", "small_gicp/target.ply", "small_gicp/source.ply"),
             ("fast_gicp PCD", "fast_gicp/251370668.pcd", "fast_gicp/251371071.pcd"),
             ("libpointmatcher car", "libpointmatcher/car_cloud400.csv", "libpointmatcher/car_cloud401.csv")]
    print(f"small_gicp {sg.__version__ if hasattr(sg, '__version__') else '1.0.1'}: GICP, voxel {VOXEL} m, "
          f"max corr {MAX_CORR} m, k {K}, num_threads 1, init identity\n")
    print("| pair | ours | d_t [mm] | d_rot [deg] | iters (sg / ours) |")
    print("|---|---|---:|---:|---|")
    worst = 0.0
    for name, tp, spth in pairs:
        tpath, spath = os.path.join(rp, tp), os.path.join(rp, spth)
        target, source = read_xyz(tpath), read_xyz(spath)
        init = np.eye(4)
        t0 = time.perf_counter()
        ref, it_ref, _ = small_gicp_align(target, source, init)
        print(f"<!-- {name}: small_gicp preprocess+align {1e3 * (time.perf_counter() - t0):.0f} ms wall, 1 thread -->")
        for schedule in (False, True):
            T, it, conv = ours(a.bin, tpath, spath, init, schedule)
            dt, dr = diff(ref, T)
            worst = max(worst, dt / 0.01, dr / 0.05)
            label = "coarse-to-fine 1/0.5/0.25" if schedule else "single stage 0.25"
            print(f"| {name} | {label} | {dt * 1000:.3f} | {dr:.4f} | {it_ref} / {it} |")
        print(f"<!-- {name} small_gicp T = {ref[:3].reshape(-1).round(6).tolist()} -->")
    sys.exit(0 if worst <= 1.0 else 1)


if __name__ == "__main__":
    main()
