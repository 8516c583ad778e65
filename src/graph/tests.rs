//! Pose graph, candidate search, verification and re-rendering on synthetic data.

use super::loops::{Candidate, Measurement, find_candidate, verify};
use super::pose_graph::PoseGraph;
use super::*;
use nalgebra::{Translation3, UnitQuaternion};

fn pose(x: f64, y: f64, yaw: f64) -> Pose {
    Pose::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    )
}

/// True poses on a circle of radius 10 m, one per second, `n` of them (closing the loop).
fn circle(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / (n - 1) as f64;
            pose(10.0 * a.sin(), 10.0 * (1.0 - a.cos()), a)
        })
        .collect()
}

/// Odometry with a constant yaw bias per step (drift).
fn drifted(truth: &[Pose], yaw_bias: f64) -> Vec<Pose> {
    let mut out = vec![truth[0]];
    for w in truth.windows(2) {
        let inc = w[0].inverse() * w[1];
        let biased = inc * pose(0.0, 0.0, yaw_bias);
        let last = *out.last().unwrap();
        out.push(last * biased);
    }
    out
}

/// A room: walls, floor, ceiling and a few boxes, sampled on a 0.1 m grid (world frame).
fn room() -> Vec<Vector3<f64>> {
    let mut p = Vec::new();
    let s = 0.1;
    for i in 0..300 {
        for j in 0..40 {
            let (u, v) = (i as f64 * s - 15.0, j as f64 * s);
            p.push(Vector3::new(u, -8.0, v));
            p.push(Vector3::new(u, 12.0, v));
            p.push(Vector3::new(-15.0, u * 0.67 + 2.0, v));
            p.push(Vector3::new(15.0, u * 0.67 + 2.0, v));
        }
    }
    for i in 0..150 {
        for j in 0..100 {
            p.push(Vector3::new(
                i as f64 * 0.2 - 15.0,
                j as f64 * 0.2 - 8.0,
                0.0,
            ));
        }
    }
    for (cx, cy) in [(3.0, 2.0), (-5.0, 6.0), (8.0, -3.0), (-9.0, -4.0)] {
        for i in 0..15 {
            for j in 0..15 {
                let (u, v) = (i as f64 * 0.1, j as f64 * 0.1);
                p.push(Vector3::new(cx + u, cy, v));
                p.push(Vector3::new(cx, cy + u, v));
                p.push(Vector3::new(cx + u, cy + v, 1.5));
            }
        }
    }
    p
}

fn body_cloud(world: &[Vector3<f64>], world_from_body: &Pose) -> Vec<Vector3<f64>> {
    let inv = world_from_body.inverse();
    world
        .iter()
        .map(|w| (inv * nalgebra::Point3::from(*w)).coords)
        .filter(|b| b.norm() < 20.0)
        .collect()
}

/// A graph whose nodes (30 s apart) hold the `believed` poses, and each node's body cloud of
/// `room()` seen from its `truth` pose, voxel-downsampled.
fn graph_with_clouds(
    truth: &[Pose],
    believed: &[Pose],
    voxel_m: f64,
) -> (PoseGraph, Vec<Vec<Vector3<f64>>>) {
    let world = room();
    let mut g = PoseGraph::default();
    let mut clouds = Vec::new();
    for (k, (t, b)) in truth.iter().zip(believed).enumerate() {
        g.add_node(Stamp::from_secs_f64(30.0 * k as f64), b);
        clouds.push(voxel::downsample(&body_cloud(&world, t), voxel_m));
    }
    g.set_estimates(believed);
    (g, clouds)
}

#[test]
fn loop_edge_pulls_drifted_chain_back() {
    let truth = circle(41);
    // 1 sigma of the odometry edge model per step, all in one direction.
    let odom = drifted(&truth, 0.001);
    let mut g = PoseGraph::default();
    let gp = GraphParams::default();
    for (k, o) in odom.iter().enumerate() {
        let (i, inc) = g.add_node(Stamp::from_secs_f64(k as f64), o);
        if let Some(inc) = inc {
            g.odometry_edges.push(pose_graph::Edge {
                from: i - 1,
                to: i,
                from_from_to: inc,
                sqrt_info: diagonal_sqrt_info(1e-3, 1e-2),
            });
        }
    }
    let end_err = |g: &PoseGraph| {
        (g.nodes[40].estimate.translation.vector - truth[40].translation.vector).norm()
    };
    let before = end_err(&g);
    g.loop_edges.push(pose_graph::Edge {
        from: 0,
        to: 40,
        from_from_to: truth[0].inverse() * truth[40],
        sqrt_info: diagonal_sqrt_info(1e-3, 1e-2),
    });
    let rep = optimize::optimize(&mut g, &gp).unwrap().unwrap();
    assert!(rep.final_cost < rep.initial_cost * 0.02, "{rep:?}");
    let after = end_err(&g);
    assert!(before > 0.3, "drift {before}");
    assert!(after < 0.01, "after {after} (before {before})");
    // Every node improves or stays close to the truth.
    let worst = (0..41)
        .map(|k| (g.nodes[k].estimate.translation.vector - truth[k].translation.vector).norm())
        .fold(0.0, f64::max);
    assert!(worst < 0.5 * before, "worst {worst}");
}

#[test]
fn candidates_respect_radius_and_gaps() {
    let truth = circle(41);
    let mut g = PoseGraph::default();
    for (k, t) in truth.iter().enumerate() {
        g.add_node(Stamp::from_secs_f64(k as f64), t);
    }
    let p = LoopParams::default();
    // Node 40 coincides with node 0 (61 m of travel, 40 s later).
    let c = find_candidate(&g, 40, &p).unwrap();
    assert_eq!(c.index, 0);
    // Node 10 has only recent neighbours (gap < 25 s).
    assert!(find_candidate(&g, 10, &p).is_none());
    let strict = LoopParams {
        min_time_gap_s: 50.0,
        ..LoopParams::default()
    };
    assert!(find_candidate(&g, 40, &strict).is_none());
}

#[test]
fn verification_accepts_true_loop_and_rejects_wrong_place() {
    let world = room();
    let truth = [
        pose(0.0, 0.0, 0.0),
        pose(0.5, 0.3, 0.02),
        pose(0.2, 0.1, 0.05),
    ];
    // The graph believes the query is 0.3 m and 1.5 degrees off.
    let believed = [truth[0], truth[1], truth[2] * pose(0.25, -0.15, 0.025)];
    let mut p = LoopParams {
        submap_half_width: 1,
        ..LoopParams::default()
    };
    p.registration.stages.truncate(3);
    let (g, mut clouds) = graph_with_clouds(&truth, &believed, p.voxel_m);
    let c = Candidate {
        index: 0,
        distance_m: 0.3,
    };
    // Only the candidate itself in the submap (node 1 is newer than the query's predecessor? no:
    // newest = 1, so nodes 0..=1 form it; both are consistent with the truth).
    let rec = verify(&g, &clouds[..], &clouds[2], 2, &c, &p, Measurement::Submap).unwrap();
    assert!(rec.accepted, "{rec:?}");
    let m = loops::measured(&rec);
    let err = (truth[0].inverse() * truth[2]).inverse() * m;
    assert!(err.translation.vector.norm() < 0.02, "{err:?}");
    assert!(err.rotation.angle() < 0.2f64.to_radians(), "{err:?}");
    // A query from a different room (all points shifted and the layout mirrored) fails.
    let other: Vec<Vector3<f64>> = world
        .iter()
        .map(|w| Vector3::new(-w.y * 1.3 + 3.0, w.x * 0.7, w.z))
        .collect();
    clouds[2] = voxel::downsample(&body_cloud(&other, &truth[2]), p.voxel_m);
    let bad = verify(&g, &clouds[..], &clouds[2], 2, &c, &p, Measurement::Submap).unwrap();
    assert!(!bad.accepted, "{bad:?}");
    assert!(bad.reason.is_some());
}

#[test]
fn rerender_keeps_keyframes_exact_and_interpolates_between() {
    let mut lc = LoopClosure::new(&LoopParams::default(), &GraphParams::default());
    let odo = [pose(0.0, 0.0, 0.0), pose(1.0, 0.0, 0.0)];
    for (k, o) in odo.iter().enumerate() {
        lc.graph.add_node(Stamp::from_secs_f64(k as f64), o);
    }
    let opt = [pose(0.0, 0.0, 0.0), pose(1.0, 0.2, 0.0)];
    lc.graph.set_estimates(&opt);
    let traj = vec![
        (Stamp::from_secs_f64(0.0), odo[0]),
        (Stamp::from_secs_f64(0.5), pose(0.5, 0.0, 0.0)),
        (Stamp::from_secs_f64(1.0), odo[1]),
        (Stamp::from_secs_f64(2.0), pose(2.0, 0.0, 0.0)),
    ];
    let r = lc.rerender(&traj);
    assert!((r[0].1.translation.vector - opt[0].translation.vector).norm() < 1e-12);
    assert!((r[2].1.translation.vector - opt[1].translation.vector).norm() < 1e-12);
    // Halfway: half of the 0.2 m correction.
    assert!((r[1].1.translation.vector - Vector3::new(0.5, 0.1, 0.0)).norm() < 1e-9);
    // After the last keyframe: rigidly attached to it.
    assert!((r[3].1.translation.vector - Vector3::new(2.0, 0.2, 0.0)).norm() < 1e-9);
}

#[test]
fn finish_verifies_the_last_keyframe_inside_a_cooldown() {
    // Out along x and back to the start, one keyframe per second; the odometry drifts 5 mm
    // sideways per keyframe. After the first accepted loop the (long) cooldown holds until the
    // end, so only `finish` can tie the last keyframe to the start.
    let world = room();
    let truth: Vec<Pose> = (0..=64)
        .map(|k| {
            let s = f64::from(k.min(32) - (k - 32).max(0));
            pose(-8.0 + 0.5 * s, 0.0, 0.0)
        })
        .collect();
    let params = LoopParams {
        cooldown_keyframes: 100,
        ..LoopParams::default()
    };
    let mut lc = LoopClosure::new(&params, &GraphParams::default());
    for (k, t) in truth.iter().enumerate() {
        let odometry = pose(0.0, 0.005 * k as f64, 0.0) * t;
        let cloud = voxel::downsample(&body_cloud(&world, t), params.voxel_m);
        lc.add_keyframe(Stamp::from_secs_f64(k as f64), &odometry, cloud)
            .unwrap();
    }
    let last_error = |lc: &LoopClosure| {
        (lc.poses()[64].translation.vector - truth[64].translation.vector).norm()
    };
    let report = lc.report();
    assert_eq!(report.accepted, 1, "{report:?}");
    assert!(report.loops[0].query < 64);
    let before = last_error(&lc);
    let recs = lc.finish().unwrap();
    // The closest candidate (the start, here) only: keyframe 0 is not verified twice.
    assert_eq!(recs.len(), 1, "{recs:?}");
    let rec = &recs[0];
    assert!(rec.accepted && rec.query == 64, "{rec:?}");
    let after = last_error(&lc);
    println!("last keyframe error {before:.3} m -> {after:.4} m");
    // The graph spreads the loop over the chain (loop and odometry edges of 1 cm): 0.20 ->
    // 0.03 m when this was written.
    assert!(before > 0.1, "{before}");
    assert!(after < 0.2 * before, "{after} (before {before})");
    // Already queried: a second call does nothing.
    assert!(lc.finish().unwrap().is_empty());
}

#[test]
fn finish_also_closes_the_end_to_the_start() {
    // Out and back twice; the last keyframe's closest candidate is the end of the first
    // return (keyframe 64, corrected by the loops of that pass), `finish` also verifies the
    // start (keyframe 0).
    let world = room();
    let along = |k: i32| {
        let s = k % 64;
        f64::from(s.min(32) - (s - 32).max(0))
    };
    let truth: Vec<Pose> = (0..=128)
        .map(|k| pose(-8.0 + 0.5 * along(k), 0.0, 0.0))
        .collect();
    let params = LoopParams {
        cooldown_keyframes: 100,
        ..LoopParams::default()
    };
    let mut lc = LoopClosure::new(&params, &GraphParams::default());
    for (k, t) in truth.iter().enumerate() {
        let odometry = pose(0.0, 0.005 * k as f64, 0.0) * t;
        let cloud = voxel::downsample(&body_cloud(&world, t), params.voxel_m);
        lc.add_keyframe(Stamp::from_secs_f64(k as f64), &odometry, cloud)
            .unwrap();
    }
    let recs = lc.finish().unwrap();
    let candidates: Vec<usize> = recs.iter().map(|r| r.candidate).collect();
    println!("final candidates {candidates:?}");
    assert!(
        recs.iter().all(|r| r.accepted && r.query == 128),
        "{recs:?}"
    );
    assert_eq!(candidates.last(), Some(&0), "{candidates:?}");
    assert_eq!(candidates.len(), 2, "{candidates:?}");
    // The closure to the start is measured against keyframe 0 alone, the other on its submap.
    let measurements: Vec<Measurement> = recs.iter().map(|r| r.measurement).collect();
    assert_eq!(
        measurements,
        [Measurement::Submap, Measurement::CandidateKeyframe],
        "{recs:?}"
    );
    let err = (lc.poses()[128].translation.vector - truth[128].translation.vector).norm();
    assert!(err < 0.05, "{err}");
}

#[test]
fn measurement_on_the_candidate_alone_avoids_a_blurred_submap() {
    // The candidate's neighbour is placed 2.5 cm off by the graph (mutually inconsistent submap
    // keyframes): the submap registration is pulled part of the way, the registration to the
    // candidate keyframe alone is not.
    let truth = [
        pose(0.0, 0.0, 0.0),
        pose(0.6, 0.4, 0.03),
        pose(0.3, 0.2, 0.04),
    ];
    let believed = [
        truth[0],
        pose(0.02, -0.015, 0.0) * truth[1],
        truth[2] * pose(0.1, -0.05, 0.01),
    ];
    let base = LoopParams {
        submap_half_width: 1,
        ..LoopParams::default()
    };
    let (g, clouds) = graph_with_clouds(&truth, &believed, base.voxel_m);
    let c = Candidate {
        index: 0,
        distance_m: 0.35,
    };
    let error_m = |measure: Measurement| {
        let rec = verify(&g, &clouds[..], &clouds[2], 2, &c, &base, measure).unwrap();
        assert_eq!(rec.measurement, measure);
        assert!(rec.accepted, "{rec:?}");
        let err = (truth[0].inverse() * truth[2]).inverse() * loops::measured(&rec);
        err.translation.vector.norm()
    };
    let on_submap = error_m(Measurement::Submap);
    let on_candidate = error_m(Measurement::CandidateKeyframe);
    println!("loop error on the submap {on_submap:.4} m, on the candidate {on_candidate:.4} m");
    assert!(on_submap > 0.005, "{on_submap}");
    assert!(on_candidate < 0.002, "{on_candidate}");
}
