//! Synthetic maps (a room with a pillar, a corridor) and scans taken from known poses.

use super::*;
use crate::calib::SensorId;
use crate::features::{FeatureLabel, FeaturePoint};
use crate::odometry::local_map::LocalMapParams;
use crate::time::Stamp;
use nalgebra::UnitQuaternion;

/// Deterministic uniform noise in [-1, 1] (SplitMix64).
struct Rng(u64);
impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// Axis-aligned box faces as (corner, edge vector a, edge vector b) parallelograms.
type Face = (Vector3<f64>, Vector3<f64>, Vector3<f64>);
type Segment = (Vector3<f64>, Vector3<f64>);

fn box_faces(lo: [f64; 3], hi: [f64; 3], skip_z: bool) -> Vec<Face> {
    let (l, h) = (Vector3::from(lo), Vector3::from(hi));
    let d = h - l;
    let (ex, ey, ez) = (Vector3::x() * d.x, Vector3::y() * d.y, Vector3::z() * d.z);
    let mut f = vec![(l, ey, ez), (l + ex, ey, ez), (l, ex, ez), (l + ey, ex, ez)];
    if !skip_z {
        f.push((l, ex, ey));
        f.push((l + ez, ex, ey));
    }
    f
}

fn box_edges(lo: [f64; 3], hi: [f64; 3], vertical_only: bool) -> Vec<Segment> {
    let (l, h) = (Vector3::from(lo), Vector3::from(hi));
    let c = |x: bool, y: bool, z: bool| {
        Vector3::new(
            if x { h.x } else { l.x },
            if y { h.y } else { l.y },
            if z { h.z } else { l.z },
        )
    };
    let mut e = Vec::new();
    for (x, y) in [(false, false), (true, false), (false, true), (true, true)] {
        e.push((c(x, y, false), c(x, y, true)));
    }
    if !vertical_only {
        for z in [false, true] {
            for a in [false, true] {
                e.push((c(false, a, z), c(true, a, z)));
                e.push((c(a, false, z), c(a, true, z)));
            }
        }
    }
    e
}

/// Random points on faces (one per `s` x `s` on average) and on segments (one per `s / 2`), as
/// an accumulation of scans would leave them (a regular grid would make mixed neighbourhoods
/// at corners exactly coplanar by coincidence).
fn sample_map(faces: &[Face], segs: &[Segment], s: f64) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let mut rng = Rng(3);
    let mut u = || (rng.unit() + 1.0) * 0.5;
    let mut planes = Vec::new();
    for (o, a, b) in faces {
        let n = (a.norm() * b.norm() / (s * s)) as usize;
        for _ in 0..n {
            planes.push(o + a * u() + b * u());
        }
    }
    let mut edges = Vec::new();
    for (p, q) in segs {
        let n = ((q - p).norm() / (s / 2.0)) as usize;
        edges.extend((0..n).map(|_| p + (q - p) * u()));
    }
    (edges, planes)
}

/// A scan: random points on faces and segments within `max_range` of the sensor, in the body
/// frame of `world_from_body`, with uniform noise of +-`noise` m per axis.
fn scan(
    faces: &[Face],
    segs: &[Segment],
    world_from_body: &Pose,
    counts: (usize, usize),
    max_range: f64,
    noise: f64,
) -> MergedFrame {
    let mut rng = Rng(42);
    let body_from_world = world_from_body.inverse();
    let centre = world_from_body.translation.vector;
    let make = |p_w: Vector3<f64>, rng: &mut Rng, label| {
        let n = Vector3::new(rng.unit(), rng.unit(), rng.unit()) * noise;
        ((p_w - centre).norm() < max_range).then(|| FeaturePoint {
            xyz: body_from_world.transform_point(&p_w.into()).coords + n,
            t: Stamp(0),
            intensity: 0.0,
            sensor: SensorId(0),
            channel: 0,
            label,
            spread_m: 0.0,
        })
    };
    let mut planes = Vec::new();
    while planes.len() < counts.1 {
        let k = ((rng.unit() + 1.0) * 0.5 * faces.len() as f64) as usize % faces.len();
        let (o, a, b) = faces[k];
        let p = o + a * (rng.unit() + 1.0) * 0.5 + b * (rng.unit() + 1.0) * 0.5;
        planes.extend(make(p, &mut rng, FeatureLabel::Plane));
    }
    let mut edges = Vec::new();
    while edges.len() < counts.0 {
        let k = ((rng.unit() + 1.0) * 0.5 * segs.len() as f64) as usize % segs.len();
        let (p, q) = segs[k];
        let e = p + (q - p) * (rng.unit() + 1.0) * 0.5;
        edges.extend(make(e, &mut rng, FeatureLabel::Line));
    }
    MergedFrame {
        t_ref: Stamp(0),
        edges,
        planes,
        per_sensor: Vec::new(),
        bad_frames: Vec::new(),
    }
}

fn map_of(faces: &[Face], segs: &[Segment]) -> LocalMap {
    map_with(faces, segs, &LocalMapParams::default())
}

fn map_with(faces: &[Face], segs: &[Segment], params: &LocalMapParams) -> LocalMap {
    let (edges, planes) = sample_map(faces, segs, 0.1);
    let fp = |p: Vector3<f64>, label| FeaturePoint {
        xyz: p,
        t: Stamp(0),
        intensity: 0.0,
        sensor: SensorId(0),
        channel: 0,
        label,
        spread_m: 0.0,
    };
    let frame = MergedFrame {
        t_ref: Stamp(0),
        edges: edges
            .into_iter()
            .map(|p| fp(p, FeatureLabel::Line))
            .collect(),
        planes: planes
            .into_iter()
            .map(|p| fp(p, FeatureLabel::Plane))
            .collect(),
        per_sensor: Vec::new(),
        bad_frames: Vec::new(),
    };
    let mut map = LocalMap::new(params);
    map.insert(&Pose::identity(), &frame);
    map
}

fn pose(t: [f64; 3], rpy_deg: [f64; 3]) -> Pose {
    let r = UnitQuaternion::from_euler_angles(
        rpy_deg[0].to_radians(),
        rpy_deg[1].to_radians(),
        rpy_deg[2].to_radians(),
    );
    Pose::from_parts(Translation3::from(Vector3::from(t)), r)
}

fn room() -> (Vec<Face>, Vec<Segment>) {
    let mut faces = box_faces([-6.0, -4.0, 0.0], [6.0, 4.0, 3.0], false);
    faces.extend(box_faces([2.0, 1.0, 0.0], [2.6, 1.6, 3.0], true));
    let mut segs = box_edges([-6.0, -4.0, 0.0], [6.0, 4.0, 3.0], false);
    segs.extend(box_edges([2.0, 1.0, 0.0], [2.6, 1.6, 3.0], true));
    (faces, segs)
}

fn errors(a: &Pose, b: &Pose) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), d.rotation.angle().to_degrees())
}

/// The room's map, a scan of it (600 edges, 4,000 planes, +-5 mm noise) from the true pose,
/// and a prediction 0.34 m / 3.2 deg off.
struct RoomScan {
    map: LocalMap,
    truth: Pose,
    frame: MergedFrame,
    prediction: Pose,
}

fn room_scan() -> RoomScan {
    let (faces, segs) = room();
    let truth = pose([0.8, -0.5, 1.2], [2.0, -1.0, 30.0]);
    RoomScan {
        map: map_of(&faces, &segs),
        truth,
        frame: scan(&faces, &segs, &truth, (600, 4000), 40.0, 0.005),
        prediction: truth * pose([0.25, -0.2, 0.1], [1.0, 0.0, 3.0]),
    }
}

#[test]
fn room_scan_is_registered_within_a_millimetre() {
    let RoomScan {
        map,
        truth,
        frame,
        prediction,
    } = room_scan();
    // every plane registered (the budget's thinning has its own test below): the match counts
    // check the correspondence search
    let params = ScanToMapParams {
        max_planes: 0,
        ..Default::default()
    };
    let res = scan_to_map(&frame, &map, &prediction, &params);
    let (dt, dr) = errors(&truth, &res.world_from_body);
    assert!(dt < 1e-3, "translation error {dt} m");
    assert!(dr < 0.01, "rotation error {dr} deg");
    assert!(res.converged && !res.degenerate, "{res:?}");
    assert!(
        res.min_eigenvalue > 0.02,
        "min eigenvalue {}",
        res.min_eigenvalue
    );
    // uniform +-5 mm per axis: rms 2.9 mm along a normal, 4.1 mm across a line, plus
    // corner-ambiguous matches inside the outlier gate
    assert!(res.rmse_m < 0.006, "rmse {}", res.rmse_m);
    assert!(
        res.num_plane_matches > 1500 && res.num_edge_matches > 400,
        "{res:?}"
    );
}

#[test]
fn corridor_is_flagged_degenerate_along_its_axis_and_keeps_the_prediction_there() {
    let faces = box_faces([-20.0, -1.0, 0.0], [20.0, 1.0, 2.5], false)
        .into_iter()
        .filter(|(_, a, b)| a.x.abs() > 1.0 || b.x.abs() > 1.0) // no end walls
        .collect::<Vec<_>>();
    let segs: Vec<Segment> = box_edges([-20.0, -1.0, 0.0], [20.0, 1.0, 2.5], false)
        .into_iter()
        .filter(|(p, q)| (q - p).x.abs() > 1.0) // only the 4 axial edges
        .collect();
    assert_eq!((faces.len(), segs.len()), (4, 4));
    let map = map_of(&faces, &segs);
    let truth = pose([0.3, 0.1, 1.0], [0.0, 0.0, 5.0]);
    let frame = scan(&faces, &segs, &truth, (400, 4000), 15.0, 0.005);
    // 0.5 m off along the axis, 5 cm across, 1 deg yaw
    let mut prediction = truth * pose([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]);
    prediction.translation.vector += Vector3::new(0.5, 0.05, 0.0);
    let res = scan_to_map(&frame, &map, &prediction, &ScanToMapParams::default());
    assert!(res.degenerate, "{res:?}");
    assert_eq!(res.degenerate_directions, 1);
    assert!(
        res.min_eigenvalue < 1e-3,
        "min eigenvalue {}",
        res.min_eigenvalue
    );
    let got = res.world_from_body.translation.vector;
    let pred = prediction.translation.vector;
    let want = truth.translation.vector;
    // the truth is 0.5 m away along the axis; the remapped solution stays at the prediction
    // (up to the slight mixing of the near-null eigenvector with rotation)
    assert!(
        (got.x - pred.x).abs() < 1e-3,
        "moved along the axis: {} vs {}",
        got.x,
        pred.x
    );
    assert!(
        (got.y - want.y).abs() < 1e-3 && (got.z - want.z).abs() < 1e-3,
        "{got:?}"
    );
    let dr = (truth.rotation.inverse() * res.world_from_body.rotation)
        .angle()
        .to_degrees();
    assert!(dr < 0.01, "rotation error {dr} deg");
}

#[test]
fn result_is_identical_with_one_and_two_threads() {
    let (faces, segs) = room();
    let map = map_of(&faces, &segs);
    let truth = pose([0.8, -0.5, 1.2], [2.0, -1.0, 30.0]);
    let frame = scan(&faces, &segs, &truth, (600, 4000), 40.0, 0.005);
    let prediction = truth * pose([0.25, -0.2, 0.1], [1.0, 0.0, 3.0]);
    let params = ScanToMapParams {
        chunk_size: 100,
        ..Default::default()
    };
    let run = |n| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap();
        pool.install(|| scan_to_map(&frame, &map, &prediction, &params))
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn an_empty_map_keeps_the_prediction() {
    let (faces, segs) = room();
    let truth = pose([0.8, -0.5, 1.2], [2.0, -1.0, 30.0]);
    let frame = scan(&faces, &segs, &truth, (60, 400), 40.0, 0.005);
    let map = LocalMap::new(&LocalMapParams::default());
    let res = scan_to_map(&frame, &map, &truth, &ScanToMapParams::default());
    assert_eq!(res.world_from_body, truth);
    assert_eq!(
        (res.iterations, res.converged, res.num_plane_matches),
        (0, false, 0)
    );
    assert!(res.degenerate);
}

/// A 20 m x 20 m floor sampled every 0.1 m (40,000 planes): a budget of 1,000 registers at most
/// 1,000 of them (0.5 m leaf: 1,600 -> 0.63 m -> 0.79 m, each step on the previous step's
/// planes); no budget, or one above the count, registers the frame as it is; an unreachable
/// budget stops at four times the first leaf (2 m: at most 10 x 10 voxels).
#[test]
fn plane_budget_thins_the_registered_planes_evenly() {
    let fp = |x: f64, y: f64| FeaturePoint {
        xyz: Vector3::new(x, y, -1.0),
        t: Stamp(0),
        intensity: 1.0,
        sensor: SensorId(0),
        channel: 0,
        label: FeatureLabel::Plane,
        spread_m: 0.0,
    };
    let frame = MergedFrame {
        t_ref: Stamp(0),
        edges: Vec::new(),
        planes: (0..40_000)
            .map(|i| fp((i % 200) as f64 * 0.1 + 0.05, (i / 200) as f64 * 0.1 + 0.05))
            .collect(),
        per_sensor: Vec::new(),
        bad_frames: Vec::new(),
    };
    let with = |max_planes| ScanToMapParams {
        max_planes,
        ..Default::default()
    };
    assert!(within_plane_budget(&frame, &with(0)).is_none());
    assert!(within_plane_budget(&frame, &with(40_000)).is_none());
    let thinned = within_plane_budget(&frame, &with(1_000)).map(|f| f.planes.len());
    assert_eq!(thinned, Some(576));
    let few = within_plane_budget(&frame, &with(1)).map_or(0, |f| f.planes.len());
    assert!((1..=100).contains(&few), "{few}");
}

/// The room of `room_scan_is_registered_within_a_millimetre` (4,000 dense planes) with the
/// default budget: the thinned planes (0.5 m leaf) register as precisely.
#[test]
fn room_scan_within_the_plane_budget_is_registered_within_a_millimetre() {
    let RoomScan {
        map,
        truth,
        frame,
        prediction,
    } = room_scan();
    let params = ScanToMapParams::default();
    assert!(frame.planes.len() > params.max_planes);
    let res = scan_to_map(&frame, &map, &prediction, &params);
    let (dt, dr) = errors(&truth, &res.world_from_body);
    assert!(dt < 1e-3 && dr < 0.01, "error {dt} m, {dr} deg");
    assert!(res.converged && !res.degenerate, "{res:?}");
    assert!(
        (500..3_000).contains(&res.num_plane_matches),
        "{}",
        res.num_plane_matches
    );
}
