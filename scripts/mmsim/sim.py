"""Scenario generation: trajectory, sensors, ray casting, bag writing, ground truth."""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .geometry import rot_rpy
from .rosio import (CP_ROS1, IMU, LIVOX_MSG, LIVOX_PC2_DTYPE, PC2, VLP_DTYPE, BagSet, Serializer)
from .scenes import SCENARIOS
from .sensors import DEG, ImuModel, LivoxModel, Rig, VelodyneModel
from .trajectory import G, build_trajectory, quat_from_rot

BASE_NS = 1_700_000_000_000_000_000  # epoch of t = 0 in the reference (IMU/Livox) clock

STATIC_S = {"tiny": 2.5, "office": 4.0, "corridor": 4.0, "hall": 5.0, "street": 4.0}

VELO_RPY_DEG = (1.5, -2.0, 3.0)
VELO_T = (0.045, 0.015, 0.0703)  # 0.1 m above the Horizon origin (z = -0.0297)

LAT_VLP_S = 0.0020  # bag log time - sweep end (last packet + conversion)
LAT_LIVOX_S = 0.0010  # bag log time - message end
LAT_IMU_S = 0.0005


@dataclass
class Config:
    scenario: str = "office"
    out: str = "data/sim"
    name: str | None = None
    seed: int = 1
    duration_scale: float = 1.0
    speed_scale: float = 1.0  # street only (see scenes.design_street)
    points_scale: float = 1.0
    velodyne_points_scale: float | None = None
    livox_points_scale: float | None = None
    velodyne_clock_offset_s: float = 0.0
    livox_clock_offset_s: float = 0.0
    formats: tuple = ("ros1", "ros2", "mcap")
    livox_pointcloud2: bool = False
    static_s: float | None = None
    end_still_s: float = 1.0
    ros1_compression: str = "none"
    ros2_compress: bool = False
    threads: int = 2
    quiet: bool = False
    head_s: float | None = None  # formats in head_formats only get messages logged before t0 + head_s
    head_formats: tuple = ()


def _ns(t):
    return BASE_NS + int(round(t * 1e9))


def _fmt_ns(ns):
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def run(cfg: Config):
    t_wall0 = time.time()
    t_cpu0 = time.process_time()
    from .geometry import set_threads

    set_threads(cfg.threads)
    name = cfg.name or cfg.scenario
    out = Path(cfg.out) / name
    out.mkdir(parents=True, exist_ok=True)
    ss = np.random.SeedSequence([cfg.seed, sum(map(ord, cfg.scenario))])
    rs = [np.random.default_rng(s) for s in ss.spawn(8)]
    r_scene, r_traj, r_vlp, r_lvx, r_imu, r_phase = rs[:6]

    build, design = SCENARIOS[cfg.scenario]
    scene = build(r_scene).finalize()
    t_static = cfg.static_s if cfg.static_s is not None else STATIC_S[cfg.scenario]
    if cfg.speed_scale != 1.0 and cfg.scenario != "street":
        raise ValueError(f"--speed-scale is only implemented for the street scenario, not {cfg.scenario}")
    designer, mount_h, sway = design(scene, t_static, scale=cfg.speed_scale)
    traj = build_trajectory(designer, scene, mount_h, sway, t_end_still=cfg.end_still_s, rng=r_traj)
    T_full = traj.duration
    if cfg.duration_scale >= 1.0:
        T = T_full
    else:
        T = t_static + cfg.duration_scale * (T_full - t_static)
    log = (lambda *a: None) if cfg.quiet else (lambda *a: print(*a, flush=True))
    log(f"[mmsim] {name}: scene {scene.n_prims} primitives, trajectory {T_full:.1f} s, simulating {T:.1f} s")

    vps = cfg.velodyne_points_scale if cfg.velodyne_points_scale is not None else cfg.points_scale
    lps = cfg.livox_points_scale if cfg.livox_points_scale is not None else cfg.points_scale
    n_az = max(24, int(round(1800 * vps)))
    # a packet keeps its real duration (~1.33 ms = 24 of 1800 columns) when points are scaled
    vlp = VelodyneModel(n_azimuth=n_az, columns_per_packet=max(1, int(round(24 * n_az / 1800))),
                        azimuth0=float(r_phase.uniform(0, 2 * math.pi)))
    lvx = LivoxModel(points_per_second=240000.0 * lps)
    imu = ImuModel()
    rig = Rig(R_bv=rot_rpy(*(np.array(VELO_RPY_DEG) * DEG)), t_bv=np.array(VELO_T),
              velodyne_offset_s=cfg.velodyne_clock_offset_s, livox_offset_s=cfg.livox_clock_offset_s)

    # frame phases (not hardware-synchronised)
    phase_imu = float(r_phase.uniform(0.0, 0.005))
    phase_lvx = float(r_phase.uniform(0.0, 0.1))
    phase_vlp = float((phase_lvx + r_phase.uniform(0.02, 0.08)) % 0.1)
    phase_imu_ns = int(round(phase_imu * 1e9))
    phase_lvx_ns = int(round(phase_lvx * 1e9))

    # ---------------------------------------------------------------- IMU
    n_imu = int(math.floor((T - phase_imu) * imu.rate_hz)) + 1
    t_imu_ns_rel = phase_imu_ns + np.arange(n_imu, dtype=np.int64) * int(round(1e9 / imu.rate_hz))
    t_imu = t_imu_ns_rel * 1e-9
    gyro_true, acc_true = traj.imu(t_imu)
    gyro_m, acc_m, bg, ba = imu.simulate(t_imu, gyro_true, acc_true, r_imu)
    acc_g = acc_m / G

    # ---------------------------------------------------------------- events
    topics = {"/velodyne_points": PC2, "/livox/lidar": LIVOX_MSG, "/livox/imu": IMU}
    if cfg.livox_pointcloud2:
        topics["/livox/points"] = PC2
    events = []  # (log_ns, kind, index)
    k = 0
    while True:
        ts = phase_vlp + k * vlp.period
        if ts + vlp.period > T:
            break
        events.append((_ns(ts + vlp.period + LAT_VLP_S), 0, k))
        k += 1
    n_vlp = k
    m = 0
    while True:
        ts = (phase_lvx_ns + m * 100_000_000) * 1e-9
        if ts + lvx.period > T:
            break
        events.append((_ns(ts + lvx.period + LAT_LIVOX_S), 1, m))
        m += 1
    n_lvx = m
    for i in range(n_imu):
        events.append((BASE_NS + int(t_imu_ns_rel[i]) + int(LAT_IMU_S * 1e9), 2, i))
    events.sort()

    ser = Serializer()
    ser.check_custom_roundtrip()
    bags = BagSet(out, name, cfg.formats, ser, topics, ros1_compression=cfg.ros1_compression,
                  ros2_compress=cfg.ros2_compress, head_formats=cfg.head_formats,
                  head_until_ns=None if cfg.head_s is None else _ns(cfg.head_s))

    stats = dict(vlp_points=0, vlp_rays=0, livox_points=0, livox_valid=0, t_cast=0.0, t_ser=0.0)
    vlp_sweeps = []  # (stamp_true_s, t_last_point_s)
    R_bv, t_bv, R_bl, t_bl = rig.R_bv, rig.t_bv, rig.R_bl, rig.t_bl
    d_v = rig.velodyne_offset_s
    d_l = rig.livox_offset_s

    def cast(times, dirs_s, R_bs, t_bs):
        R_wb, p_wb = traj.pose(times)
        o = p_wb + np.einsum("nij,j->ni", R_wb, t_bs)
        R_ws = R_wb @ R_bs
        d = np.einsum("nij,nj->ni", R_ws, dirs_s)
        t0 = time.time()
        r, hid, nrm = scene.raycast(o, d, 1e3)
        stats["t_cast"] += time.time() - t0
        return r, hid, nrm, o, d

    def returns(r, hid, nrm, o, d, model, rng):
        n = len(r)
        hit = hid >= 0
        rr = np.where(hit, r, 0.0)
        p = o + d * rr[:, None]
        cosi = np.abs(np.einsum("ni,ni->n", nrm, d))
        refl = np.zeros(n)
        if hit.any():
            refl[hit] = scene.surface_reflectivity(hid[hit], p[hit])
        eff = refl * np.maximum(cosi, 0.05)
        r_lim = np.minimum(model.max_range, model.max_range * np.sqrt(np.maximum(eff, 1.0) / 100.0))
        noise = rng.normal(0.0, model.range_sigma, n)
        rm = rr + noise
        drop = rng.uniform(size=n) < model.dropout_prob
        ok = hit & (rm >= model.min_range) & (rr <= r_lim) & (cosi >= model.grazing_cos_min) & ~drop
        inten = np.clip(np.round(refl * (0.35 + 0.65 * cosi) + rng.normal(0, 2.0, n)), 0, 255)
        return ok, rm, inten

    for (log_ns, kind, idx) in events:
        if kind == 0:  # ------------------------------------------------ VLP-16 sweep
            t0 = phase_vlp + idx * vlp.period
            times, dirs, rings, col = vlp.sweep_rays(t0)
            r, hid, nrm, o, d = cast(times, dirs, R_bv, t_bv)
            ok, rm, inten = returns(r, hid, nrm, o, d, vlp, r_vlp)
            pk = vlp.packet_stamps(t0)
            stamp_true = pk[-1]
            stamp_ns = _ns(stamp_true - d_v)
            stamp_sensor_s = (stamp_ns - BASE_NS) * 1e-9
            arr = np.empty(int(ok.sum()), VLP_DTYPE)
            ps = dirs[ok] * rm[ok, None]
            arr["x"], arr["y"], arr["z"] = ps[:, 0], ps[:, 1], ps[:, 2]
            arr["intensity"] = inten[ok]
            arr["ring"] = rings[ok]
            arr["time"] = (times[ok] - d_v) - stamp_sensor_s
            t1 = time.time()
            pay = ser.pointcloud2(arr, stamp_ns, vlp.frame_id, idx)
            bags.write("/velodyne_points", log_ns, pay)
            stats["t_ser"] += time.time() - t1
            stats["vlp_points"] += len(arr)
            stats["vlp_rays"] += len(times)
            vlp_sweeps.append((stamp_true, float(times[ok][-1]) if len(arr) else stamp_true, len(arr)))
        elif kind == 1:  # ---------------------------------------------- Livox message
            tb_true_ns = phase_lvx_ns + idx * 100_000_000
            offs = lvx.offsets_ns()
            times = (tb_true_ns + offs) * 1e-9
            line = (np.arange(len(offs)) % lvx.n_lines).astype(np.uint8)
            dirs = lvx.pattern(times, line)
            r, hid, nrm, o, d = cast(times, dirs, R_bl, t_bl)
            ok, rm, inten = returns(r, hid, nrm, o, d, lvx, r_lvx)
            pts = np.zeros(len(offs), CP_ROS1)
            pts["offset_time"] = offs
            ps = dirs * np.where(ok, rm, 0.0)[:, None]
            ps[~ok] = 0.0  # +0.0 (not -0.0) for points without a return
            pts["x"], pts["y"], pts["z"] = ps[:, 0], ps[:, 1], ps[:, 2]
            pts["reflectivity"] = np.where(ok, inten, 0).astype(np.uint8)
            pts["tag"] = 0
            pts["line"] = line
            timebase = BASE_NS + tb_true_ns - int(round(d_l * 1e9))
            t1 = time.time()
            pay = ser.custom(timebase, timebase, pts, lvx.frame_id, idx, lvx.lidar_id)
            bags.write("/livox/lidar", log_ns, pay)
            if cfg.livox_pointcloud2:
                a = np.empty(int(ok.sum()), LIVOX_PC2_DTYPE)
                a["x"], a["y"], a["z"] = pts["x"][ok], pts["y"][ok], pts["z"][ok]
                a["intensity"] = pts["reflectivity"][ok]
                a["tag"] = 0
                a["line"] = line[ok]
                a["timestamp"] = (timebase + offs[ok]).astype(np.float64)
                bags.write("/livox/points", log_ns, ser.pointcloud2(a, timebase, lvx.frame_id, idx, "livox"))
            stats["t_ser"] += time.time() - t1
            stats["livox_points"] += len(pts)
            stats["livox_valid"] += int(ok.sum())
        else:  # ---------------------------------------------------------- IMU
            pay = ser.imu(BASE_NS + int(t_imu_ns_rel[idx]), gyro_m[idx], acc_g[idx], imu.frame_id, idx)
            bags.write("/livox/imu", log_ns, pay)
    bags.close()

    # ---------------------------------------------------------------- ground truth
    R_wb, p_wb = traj.pose(t_imu)
    q = quat_from_rot(R_wb)
    with open(out / "gt.tum", "w") as f:
        f.write("# world_from_body (body = IMU frame), IMU clock; t x y z qx qy qz qw\n")
        for i in range(n_imu):
            f.write(f"{_fmt_ns(BASE_NS + int(t_imu_ns_rel[i]))} {p_wb[i,0]:.6f} {p_wb[i,1]:.6f} {p_wb[i,2]:.6f} "
                    f"{q[i,0]:.9f} {q[i,1]:.9f} {q[i,2]:.9f} {q[i,3]:.9f}\n")
    # velodyne frame pose at the last point of each sweep, stamped with the sweep header stamp
    ts_v = np.array([s[1] for s in vlp_sweeps])
    R_wb, p_wb = traj.pose(ts_v)
    R_wv = R_wb @ R_bv
    p_wv = p_wb + R_wb @ t_bv
    qv = quat_from_rot(R_wv)
    with open(out / "gt_velodyne_sweeps.tum", "w") as f:
        f.write("# world_from_velodyne at the last point of each sweep; stamp = header stamp "
                "converted to the IMU clock (stamp + time_offset_s); one line per /velodyne_points msg\n")
        for i, s in enumerate(vlp_sweeps):
            f.write(f"{_fmt_ns(_ns(s[0]))} {p_wv[i,0]:.6f} {p_wv[i,1]:.6f} {p_wv[i,2]:.6f} "
                    f"{qv[i,0]:.9f} {qv[i,1]:.9f} {qv[i,2]:.9f} {qv[i,3]:.9f}\n")
    step = max(1, int(imu.rate_hz / 20))
    with open(out / "gt_bias.csv", "w") as f:
        f.write("t,bg_x,bg_y,bg_z,ba_x,ba_y,ba_z\n")
        for i in range(0, n_imu, step):
            f.write(f"{_fmt_ns(BASE_NS + int(t_imu_ns_rel[i]))},{bg[i,0]:.9e},{bg[i,1]:.9e},{bg[i,2]:.9e},"
                    f"{ba[i,0]:.9e},{ba[i,1]:.9e},{ba[i,2]:.9e}\n")
    write_rig(out / "rig.toml", rig, imu, vlp.range_sigma, lvx.range_sigma)

    wall = time.time() - t_wall0
    meta = dict(
        generator=f"mmsim {__version__}", scenario=cfg.scenario, name=name, seed=cfg.seed,
        config={k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
        epoch_ns_of_t0=BASE_NS,
        duration_s=T, trajectory_duration_s=T_full, static_start_s=t_static, still_end_s=cfg.end_still_s,
        returns_to_start=bool(cfg.duration_scale >= 1.0),
        motion_legs=[list(l) for l in designer.legs],
        mount_height_m=mount_h, sway=sway,
        phases_s=dict(imu_first_sample=phase_imu, livox_first_msg=phase_lvx, velodyne_first_sweep=phase_vlp,
                      velodyne_minus_livox=(phase_vlp - phase_lvx) % 0.1),
        clock_offsets_s=dict(velodyne=d_v, livox=d_l, imu=0.0,
                             convention="t_imu = t_sensor_stamp + time_offset_s"),
        bag_log_latency_s=dict(velodyne=LAT_VLP_S, livox=LAT_LIVOX_S, imu=LAT_IMU_S,
                               note="log time = true end of message (host clock = IMU clock) + latency"),
        velodyne=dict(asdict(vlp), layout="x,y,z,intensity f32 @0/4/8/12, ring u16 @16, time f32 @18, step 22",
                      stamp="last packet stamp (time of its first firing)", packets_per_sweep=len(vlp.packet_stamps(0)),
                      range_noise="gaussian along the beam, sigma = range_sigma"),
        livox=dict(asdict(lvx), point_interval_ns=lvx.point_interval_ns, packet_interval_ns=lvx.packet_interval_ns,
                   points_per_msg=lvx.points_per_msg,
                   no_return="points without a return are kept as x=y=z=0, reflectivity 0 (as the driver)",
                   pointcloud2_layout="x,y,z,intensity f32 @0/4/8/12, tag u8 @16, line u8 @17, timestamp f64 @18 "
                                      "(absolute ns), step 26; only returns" if cfg.livox_pointcloud2 else None),
        imu=dict(asdict(imu), accel_unit="g", orientation="all zero quaternion, covariances zero",
                 bias_gyro_start=bg[0].tolist(), bias_gyro_end=bg[-1].tolist(),
                 bias_accel_start_m_s2=ba[0].tolist(), bias_accel_end_m_s2=ba[-1].tolist(),
                 white_noise_per_sample=dict(gyro=imu.gyro_noise_density * math.sqrt(imu.rate_hz),
                                             accel=imu.accel_noise_density * math.sqrt(imu.rate_hz))),
        extrinsics=dict(body_from_velodyne=dict(translation=list(VELO_T), rpy_deg=list(VELO_RPY_DEG),
                                               rotation_xyzw=quat_from_rot(rig.R_bv[None])[0].tolist()),
                        body_from_livox=dict(translation=rig.t_bl.tolist(), rotation_xyzw=[0, 0, 0, 1])),
        counts={**bags.counts},
        head=None if cfg.head_s is None else dict(
            formats=list(cfg.head_formats), until_log_time_s=cfg.head_s, counts={**bags.head_counts},
            note="these formats hold only the messages logged before t0 + head_s (a prefix of the same stream)"),
        points=dict(velodyne_total=stats["vlp_points"], velodyne_rays=stats["vlp_rays"],
                    velodyne_mean_per_sweep=stats["vlp_points"] / max(n_vlp, 1),
                    livox_total=stats["livox_points"], livox_returns=stats["livox_valid"]),
        scene=dict(primitives=scene.n_prims, **scene.description),
        timing_s=dict(total=wall, cpu=time.process_time() - t_cpu0, ray_casting=stats["t_cast"],
                      serialisation_and_writing=stats["t_ser"]),
    )
    with open(out / "meta.json", "w") as f:
        json.dump(meta, f, indent=1, default=float)
    log(f"[mmsim] {name}: {n_vlp} sweeps, {n_lvx} livox msgs, {n_imu} imu; "
        f"{stats['vlp_points']/max(n_vlp,1):.0f} vlp pts/sweep, "
        f"{stats['livox_valid']/max(n_lvx,1):.0f}/{lvx.points_per_msg} livox returns/msg; "
        f"{wall:.1f} s wall (cast {stats['t_cast']:.1f} s)")
    return meta


def write_rig(path, rig: Rig, imu: ImuModel, velodyne_range_sigma: float, livox_range_sigma: float):
    qv = quat_from_rot(rig.R_bv[None])[0]
    ql = quat_from_rot(rig.R_bl[None])[0]

    def v(a):
        return "[" + ", ".join(repr(float(round(x, 12))) for x in a) + "]"  # always a TOML float

    txt = f"""# mmslam rig: body = IMU frame; translation in metres; quaternion x,y,z,w; t_imu = t_sensor + time_offset_s
# written by mmsim (ground truth of the simulation)
[sensors.imu]
topic = "/livox/imu"
kind = "imu"
time_offset_s = 0.0
body_from_sensor = {{ translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }}
accel_unit = "g"
gravity_m_s2 = {G}
gyro_noise_density = {imu.gyro_noise_density:.6g}
accel_noise_density = {imu.accel_noise_density:.6g}
gyro_random_walk = {imu.gyro_random_walk:.6g}
accel_random_walk = {imu.accel_random_walk:.6g}
rate_hz = {imu.rate_hz:.1f}

[sensors.velodyne]
topic = "/velodyne_points"
kind = "spinning"
time_offset_s = {rig.velodyne_offset_s!r}
body_from_sensor = {{ translation = {v(rig.t_bv)}, rotation_xyzw = {v(qv)} }}
range_sigma_m = {float(velodyne_range_sigma)!r}

[sensors.livox]
topic = "/livox/lidar"
kind = "solid_state"
time_offset_s = {rig.livox_offset_s!r}
body_from_sensor = {{ translation = {v(rig.t_bl)}, rotation_xyzw = {v(ql)} }}
range_sigma_m = {float(livox_range_sigma)!r}
"""
    Path(path).write_text(txt)
