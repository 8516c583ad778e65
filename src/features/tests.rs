//! Closed-form synthetic scenes: rays cast from the sensor origin against finite planar patches.

use super::*;
use crate::time::Stamp;

/// A finite planar patch: `center + a*u + b*v` for |a| <= half_u, |b| <= half_v.
struct Patch {
    center: Vector3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
    half_u: f64,
    half_v: f64,
}

impl Patch {
    fn new(center: [f64; 3], u: [f64; 3], v: [f64; 3], half_u: f64, half_v: f64) -> Patch {
        Patch {
            center: Vector3::from(center),
            u: Vector3::from(u).normalize(),
            v: Vector3::from(v).normalize(),
            half_u,
            half_v,
        }
    }

    fn normal(&self) -> Vector3<f64> {
        self.u.cross(&self.v).normalize()
    }

    /// Ray parameter of the hit, if any.
    fn hit(&self, dir: &Vector3<f64>) -> Option<f64> {
        let n = self.normal();
        let den = n.dot(dir);
        if den.abs() < 1e-12 {
            return None;
        }
        let t = n.dot(&self.center) / den;
        let d = dir * t - self.center;
        (t > 0.0 && d.dot(&self.u).abs() <= self.half_u && d.dot(&self.v).abs() <= self.half_v)
            .then_some(t)
    }

    fn distance(&self, p: &Vector3<f64>) -> f64 {
        (p - self.center).dot(&self.normal()).abs()
    }
}

/// Deterministic noise in [-1, 1] (SplitMix64).
struct Noise(u64);
impl Noise {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

fn cast(dir: Vector3<f64>, scene: &[Patch]) -> Option<Vector3<f64>> {
    let t = scene
        .iter()
        .filter_map(|p| p.hit(&dir))
        .min_by(|a, b| a.total_cmp(b))?;
    Some(dir * t)
}

fn point(p: Vector3<f64>, ring: u16, t_ns: i64) -> LidarPoint {
    LidarPoint {
        xyz: [p.x as f32, p.y as f32, p.z as f32],
        intensity: 10.0,
        t: Stamp(t_ns),
        ring,
    }
}

/// A spinning scan: rings at the given elevations (deg), azimuth `az0..az1` deg in `step` deg
/// steps, optional uniform range noise of +-`noise` m.
fn ring_scan(
    scene: &[Patch],
    elev_deg: &[f64],
    az: (f64, f64, f64),
    noise: f64,
) -> Vec<LidarPoint> {
    let mut rng = Noise(7);
    let mut out = Vec::new();
    let n = ((az.1 - az.0) / az.2).round() as usize;
    for (ring, el) in elev_deg.iter().enumerate() {
        let el = el.to_radians();
        for k in 0..=n {
            let a = (az.0 + az.2 * k as f64).to_radians();
            let dir = Vector3::new(el.cos() * a.cos(), el.cos() * a.sin(), el.sin());
            if let Some(p) = cast(dir, scene) {
                let p = p + dir * (noise * rng.next());
                out.push(point(p, ring as u16, k as i64 * 1000));
            }
        }
    }
    out
}

/// Concave corner at (4, 4): walls y = 4 (x <= 4) and x = 4 (y <= 4), 3 m high around z = 0.
fn corner_scene() -> Vec<Patch> {
    vec![
        Patch::new([-1.0, 4.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 5.0, 1.5),
        Patch::new([4.0, -1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], 5.0, 1.5),
    ]
}

fn dist_to_corner_line(p: &Vector3<f64>) -> f64 {
    ((p.x - 4.0).powi(2) + (p.y - 4.0).powi(2)).sqrt()
}

fn spinning(points: &[LidarPoint]) -> FeatureSet {
    extract_features(
        SensorId(1),
        LidarKind::Spinning,
        points,
        &FeatureParams::default(),
    )
}

#[test]
fn corner_gives_line_edges_at_the_corner_and_planes_on_the_faces() {
    let scene = corner_scene();
    // uniform +-5.2 cm along the beam = 3 cm sigma, the VLP-16 figure
    for noise in [0.0, 0.052] {
        let pts = ring_scan(&scene, &[-6.0, -2.0, 2.0, 6.0], (10.0, 80.0, 0.2), noise);
        let f = spinning(&pts);
        let lines: Vec<_> = f
            .edges
            .iter()
            .filter(|e| e.label == FeatureLabel::Line)
            .collect();
        // one edge per ring, at the corner: within 1.5 beam steps (2.8 cm each) without noise,
        // 5 steps with 3 cm noise (the bend maximum wanders)
        assert_eq!(lines.len(), 4, "noise {noise}: {lines:?}");
        let tol = if noise > 0.0 { 0.15 } else { 0.04 };
        for e in &lines {
            assert!(
                dist_to_corner_line(&e.xyz) < tol,
                "noise {noise}: edge at {:?}",
                e.xyz
            );
        }
        assert_eq!(f.stats.breaks, 0, "noise {noise}");
        // planes: many, on a face, not at the corner
        assert!(
            f.planes.len() > 600,
            "noise {noise}: {} planes",
            f.planes.len()
        );
        for p in &f.planes {
            let d = scene
                .iter()
                .map(|s| s.distance(&p.xyz))
                .fold(f64::INFINITY, f64::min);
            assert!(d < noise + 1e-3, "plane point off its face by {d}");
        }
        // none within 10 cm of the corner without noise; with 3 cm noise a slight bend near a
        // window's end passes as straight, for a few points
        let at_corner = f
            .planes
            .iter()
            .filter(|p| dist_to_corner_line(&p.xyz) < 0.1)
            .count();
        let allowed = if noise > 0.0 { f.planes.len() / 50 } else { 0 };
        assert!(
            at_corner <= allowed,
            "noise {noise}: {at_corner} plane points at the corner"
        );
        assert!(f.planes.iter().all(|p| p.sensor == SensorId(1)));
    }
}

#[test]
fn depth_jump_gives_a_break_on_the_near_side_only() {
    // near board x = 3, |y| <= 1 in front of a far wall x = 8
    let scene = vec![
        Patch::new([3.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], 1.0, 1.0),
        Patch::new([8.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], 10.0, 2.0),
    ];
    let pts = ring_scan(&scene, &[0.0], (-45.0, 45.0, 0.2), 0.0);
    let f = spinning(&pts);
    let breaks: Vec<_> = f
        .edges
        .iter()
        .filter(|e| e.label == FeatureLabel::Break)
        .collect();
    assert_eq!(breaks.len(), 2, "{breaks:?}");
    for b in &breaks {
        assert!(
            (b.xyz.x - 3.0).abs() < 1e-3,
            "break not on the near board: {:?}",
            b.xyz
        );
        assert!(
            (b.xyz.y.abs() - 1.0).abs() < 0.02,
            "break not at the board's end: {:?}",
            b.xyz
        );
    }
    assert!(
        f.edges.iter().all(|e| e.xyz.x < 3.5),
        "an edge on the far, occluded side"
    );
    assert_eq!(
        f.stats.occluded_points,
        2 * FeatureParams::default().spinning.occlusion_margin
    );
}

#[test]
fn grazing_plane_gives_no_edges_and_no_grazing_planes() {
    // a long wall y = 1 seen from x in [0.5, 60]: incidence from 63 deg down to ~1 deg
    let scene = vec![Patch::new(
        [30.25, 1.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        29.75,
        3.0,
    )];
    for noise in [0.0, 0.052] {
        let pts = ring_scan(&scene, &[-3.0, 0.0, 3.0], (0.5, 80.0, 0.2), noise);
        let f = spinning(&pts);
        assert!(f.edges.is_empty(), "noise {noise}: {:?}", f.edges);
        assert!(
            f.stats.grazing_points > 50,
            "noise {noise}: {}",
            f.stats.grazing_points
        );
        for p in &f.planes {
            // incidence angle between beam and wall >= 12 deg (15 deg bound minus window spread)
            let sin_inc = (p.xyz.y / p.xyz.norm()).abs();
            assert!(
                sin_inc > 12f64.to_radians().sin(),
                "grazing plane point {:?}",
                p.xyz
            );
        }
        assert!(f.planes.len() > 100, "noise {noise}: {}", f.planes.len());
    }
}

#[test]
fn out_of_range_and_non_finite_points_are_dropped() {
    let scene = corner_scene();
    let mut pts = ring_scan(&scene, &[0.0], (10.0, 80.0, 0.2), 0.0);
    let n = pts.len();
    pts.push(point(Vector3::new(f64::NAN, 0.0, 0.0), 0, 1));
    pts.push(point(Vector3::new(0.1, 0.0, 0.0), 0, 2));
    pts.push(point(Vector3::new(1e6, 0.0, 0.0), 0, 3));
    let f = spinning(&pts);
    assert_eq!(f.stats.input_points, n + 3);
    assert_eq!(f.stats.valid_points, n);
}

/// A Livox-like trace: `lines` lasers each following a Lissajous-like rosette in angle space,
/// sampled in time order; FOV about +-35 deg azimuth, +-12 deg elevation.
fn livox_scan(scene: &[Patch], lines: u16, samples: usize, noise: f64) -> Vec<LidarPoint> {
    let mut rng = Noise(9);
    let mut out = Vec::new();
    for l in 0..lines {
        let phase = l as f64 * 0.7;
        for k in 0..samples {
            let s = k as f64 / samples as f64;
            let az = (35f64).to_radians() * (2.0 * std::f64::consts::PI * 7.0 * s + phase).sin();
            let el = (12f64).to_radians()
                * (2.0 * std::f64::consts::PI * 5.0 * s * 1.13 + 2.0 * phase).sin();
            let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            if let Some(p) = cast(dir, scene) {
                out.push(point(p + dir * (noise * rng.next()), l, k as i64 * 10_000));
            }
        }
    }
    out
}

fn solid(points: &[LidarPoint]) -> FeatureSet {
    extract_features(
        SensorId(0),
        LidarKind::SolidState,
        points,
        &FeatureParams::default(),
    )
}

#[test]
fn solid_state_flat_wall_gives_planes_and_no_line_edges() {
    let scene = vec![Patch::new(
        [6.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        20.0,
        20.0,
    )];
    // uniform +-3.5 cm along the beam = 2 cm sigma, the Livox Horizon figure
    for noise in [0.0, 0.035] {
        let f = solid(&livox_scan(&scene, 6, 4000, noise));
        assert_eq!(
            f.stats.lines, 0,
            "noise {noise}: pattern turn-arounds taken for edges"
        );
        // (nearly) every sector of every line fills its plane cap
        let ss = FeatureParams::default().solid_state;
        let full = 6 * ss.sectors * ss.max_planes_per_sector;
        assert!(
            f.planes.len() * 10 >= full * 9,
            "noise {noise}: {} planes",
            f.planes.len()
        );
        assert!(
            f.planes
                .iter()
                .all(|p| (p.xyz.x - 6.0).abs() < noise + 1e-3)
        );
    }
}

#[test]
fn solid_state_corner_gives_edges_at_the_corner() {
    // a convex vertical corner at (5, 0) pointing at the sensor, faces at +-45 deg
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let scene = vec![
        Patch::new(
            [5.0 + 3.0 * s, 3.0 * s, 0.0],
            [s, s, 0.0],
            [0.0, 0.0, 1.0],
            3.0,
            3.0,
        ),
        Patch::new(
            [5.0 + 3.0 * s, -3.0 * s, 0.0],
            [s, -s, 0.0],
            [0.0, 0.0, 1.0],
            3.0,
            3.0,
        ),
    ];
    for noise in [0.0, 0.035] {
        let f = solid(&livox_scan(&scene, 6, 4000, noise));
        let lines: Vec<_> = f
            .edges
            .iter()
            .filter(|e| e.label == FeatureLabel::Line)
            .collect();
        assert!(
            lines.len() >= 20,
            "noise {noise}: only {} line edges",
            lines.len()
        );
        let near = lines.iter().filter(|e| e.xyz.y.abs() < 0.1).count();
        assert!(
            near * 10 >= lines.len() * 9,
            "noise {noise}: {near} of {} edges at the corner",
            lines.len()
        );
        assert!(
            f.planes.len() > 3000,
            "noise {noise}: {} planes",
            f.planes.len()
        );
    }
}

#[test]
fn extraction_is_deterministic_across_thread_counts() {
    let pts = ring_scan(
        &corner_scene(),
        &[-6.0, -2.0, 2.0, 6.0],
        (10.0, 80.0, 0.2),
        0.01,
    );
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let a = one.install(|| spinning(&pts));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let b = two.install(|| spinning(&pts));
    assert_eq!(a, b);
}

#[test]
fn extraction_does_not_depend_on_the_input_order() {
    // 16 rings of ~350 points: more than one of the grouping's 4 096-point parts
    let elev: Vec<f64> = (0..16).map(|r| -7.5 + r as f64).collect();
    let ring_major = ring_scan(&corner_scene(), &elev, (10.0, 80.0, 0.2), 0.01);
    assert!(ring_major.len() > 4096, "{} points", ring_major.len());
    let want = spinning(&ring_major);
    assert!(want.planes.len() > 2000, "{} planes", want.planes.len());
    assert!(!want.edges.is_empty(), "no edges");
    // as a spinning LiDAR fires: by time, the rings of one azimuth together
    let mut firing = ring_major.clone();
    firing.sort_by_key(|p| (p.t, p.ring));
    // the grouping's first part holds the last 4 096 points, the second the rest: each part in
    // time order, the two out of order
    let cut = firing.len() - 4096;
    let rotated: Vec<LidarPoint> = firing[cut..]
        .iter()
        .chain(&firing[..cut])
        .copied()
        .collect();
    // every ring backwards
    let reversed: Vec<LidarPoint> = ring_major.iter().rev().copied().collect();
    for (name, pts) in [
        ("firing", firing),
        ("rotated", rotated),
        ("reversed", reversed),
    ] {
        assert_eq!(spinning(&pts), want, "{name} order");
    }
}

fn with_refinement(refine: bool) -> FeatureParams {
    let mut params = FeatureParams::default();
    params.spinning.refine_edges = refine;
    params.solid_state.refine_edges = refine;
    params
}

#[test]
fn refined_line_edges_sit_on_the_corner_between_coarse_samples() {
    // 1-degree steps: about 10 cm between samples on the corner at 5.7 m, so the sharpest
    // sample is up to 5 cm off the corner; the arms' intersection is not
    let scene = corner_scene();
    let (mut raw_worst, mut refined_worst) = (0.0f64, 0.0f64);
    for phase in 0..10 {
        let az0 = 10.0 + 0.1 * phase as f64;
        let pts = ring_scan(&scene, &[-2.0, 0.0, 2.0], (az0, 80.0, 1.0), 0.0);
        for (refine, worst) in [(false, &mut raw_worst), (true, &mut refined_worst)] {
            let f = extract_features(
                SensorId(1),
                LidarKind::Spinning,
                &pts,
                &with_refinement(refine),
            );
            let lines: Vec<_> = f
                .edges
                .iter()
                .filter(|e| e.label == FeatureLabel::Line)
                .collect();
            assert_eq!(lines.len(), 3, "phase {phase}, refine {refine}: {lines:?}");
            for e in lines {
                *worst = worst.max(dist_to_corner_line(&e.xyz));
                // raw: the spacing (about 0.1 m) / sqrt(12); refined: none
                let spread = if refine { 0.0 } else { 0.1 / 12f64.sqrt() };
                assert!(
                    (f64::from(e.spread_m) - spread).abs() < 0.004,
                    "refine {refine}: spread {} m",
                    e.spread_m
                );
            }
        }
    }
    assert!(raw_worst > 0.03, "raw samples {raw_worst} m off the corner");
    assert!(
        refined_worst < 0.001,
        "refined edges {refined_worst} m off the corner (raw {raw_worst} m)"
    );
}

#[test]
fn refined_breaks_halve_the_offset_from_the_occluding_edge() {
    // a board x = 3, |y| <= 1 in front of a wall x = 8, 1-degree steps (5.5 cm at the board's
    // ends): the last sample on the board is 0 to 1 spacing inside its end, half a spacing on
    // average; the refined break is a quarter spacing off on average, and never a full one
    let scene = vec![
        Patch::new([3.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], 1.0, 1.0),
        Patch::new([8.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], 10.0, 2.0),
    ];
    let spacing = 3.162 * 1f64.to_radians();
    let (mut raw, mut refined, mut refined_worst, mut n) = (0.0, 0.0, 0.0f64, 0);
    for phase in 0..20 {
        let az0 = -45.0 + 0.05 * phase as f64;
        let pts = ring_scan(&scene, &[0.0], (az0, 45.0, 1.0), 0.0);
        for refine in [false, true] {
            let f = extract_features(
                SensorId(1),
                LidarKind::Spinning,
                &pts,
                &with_refinement(refine),
            );
            let breaks: Vec<_> = f
                .edges
                .iter()
                .filter(|e| e.label == FeatureLabel::Break)
                .collect();
            assert_eq!(
                breaks.len(),
                2,
                "phase {phase}, refine {refine}: {breaks:?}"
            );
            for b in breaks {
                assert!(
                    (b.xyz.x - 3.0).abs() < 1e-6,
                    "break off the board: {:?}",
                    b.xyz
                );
                let off = (b.xyz.y.abs() - 1.0).abs();
                // the edge is uniform over one spacing: s / sqrt(12) about the refined break,
                // s / sqrt(3) RMS about the raw sample
                let want = spacing / if refine { 12f64 } else { 3f64 }.sqrt();
                assert!(
                    (f64::from(b.spread_m) - want).abs() < 0.05 * want,
                    "refine {refine}: spread {} m, want {want} m",
                    b.spread_m
                );
                if refine {
                    refined += off;
                    refined_worst = refined_worst.max(off);
                    n += 1;
                } else {
                    raw += off;
                }
            }
        }
    }
    let (raw, refined) = (raw / n as f64, refined / n as f64);
    assert!(
        (raw - 0.5 * spacing).abs() < 0.15 * spacing,
        "raw mean offset {raw} m"
    );
    assert!(
        refined < 0.65 * raw && refined_worst < 0.6 * spacing,
        "refined mean offset {refined} m (worst {refined_worst} m), raw {raw} m"
    );
}

#[test]
fn breaks_off_keeps_the_segments_and_drops_only_the_breaks() {
    // a board in front of the wall x = 4 at 25 degrees azimuth, clear of the corner at 45
    let mut scene = corner_scene();
    scene.push(Patch::new(
        [2.5, 1.17, 0.0],
        [-0.423, 0.906, 0.0],
        [0.0, 0.0, 1.0],
        0.3,
        1.0,
    ));
    let pts = ring_scan(&scene, &[0.0], (10.0, 80.0, 0.2), 0.0);
    let on = spinning(&pts);
    let mut params = FeatureParams::default();
    params.spinning.use_breaks = false;
    let off = extract_features(SensorId(1), LidarKind::Spinning, &pts, &params);
    assert_eq!(on.stats.breaks, 2, "{:?}", on.edges);
    assert_eq!(off.stats.breaks, 0);
    assert_eq!(off.stats.lines, on.stats.lines);
    assert!(on.stats.lines >= 1);
    assert_eq!(off.planes, on.planes);
}

/// The simulator's Horizon pattern (docs/simulator.md 3.2.1): 6 lines, 240 000 points/s.
fn horizon_scan(scene: &[Patch], secs: f64, noise: f64, seed: u64) -> Vec<LidarPoint> {
    use std::f64::consts::PI;
    let mut rng = Noise(seed);
    let n = (240_000.0 * secs) as usize;
    let b = 25.1f64 / 6.0;
    let mut out = Vec::new();
    for k in 0..n {
        let t = k as f64 / 240_000.0;
        let l = (k % 6) as f64;
        let phi = 2.0 * PI * l / 6.0;
        let c = -12.55 + b * (l + 0.5);
        let az = (40.85 * (2.0 * PI * 24.37 * t + 1.7 * phi).sin()).to_radians();
        let el = (c + b / 2.0
            * (0.72 * (2.0 * PI * 211.3 * t + phi).sin()
                + 0.28 * (2.0 * PI * 1.713 * t + 2.3 * phi).sin()))
        .to_radians();
        let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        if let Some(p) = cast(dir, scene) {
            out.push(point(
                p + dir * (noise * rng.next()),
                l as u16,
                (t * 1e9) as i64,
            ));
        }
    }
    out
}

/// On planes alone the simulator's Horizon pattern gives no edges (its turn-arounds are smooth),
/// and at a floor-wall junction 12 m ahead the raw line edges all sit on the wall, 2-4 cm above
/// the corner: the wall is sampled densely, the floor at grazing incidence sparsely, so the
/// sharpest sample is the wall's first. A bias with one sign that grows with range, which a
/// forward-looking sensor turns into a height drift (`docs/estimator.md`); refinement puts the
/// edges on the corner.
#[test]
fn horizon_edges_sit_above_a_floor_junction_unless_refined() {
    let wall = |x: f64| Patch::new([x, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], 50.0, 50.0);
    let floor = || {
        Patch::new(
            [0.0, 0.0, -1.15],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            80.0,
            80.0,
        )
    };
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let oblique = Patch::new([6.0, 0.0, 0.0], [s, s, 0.0], [0.0, 0.0, 1.0], 50.0, 50.0);
    for scene in [
        vec![wall(3.0)],
        vec![wall(15.0)],
        vec![oblique],
        vec![floor()],
    ] {
        for noise in [0.0, 0.0346] {
            let f = solid(&horizon_scan(&scene, 0.1, noise, 3));
            assert_eq!((f.stats.lines, f.stats.breaks), (0, 0), "noise {noise}");
            assert!(f.planes.len() > 1500, "{} planes", f.planes.len());
        }
    }
    let scene = vec![floor(), wall(12.0)];
    let points = horizon_scan(&scene, 0.1, 0.0, 3);
    // height above the junction line x = 12, z = -1.15 (edges on the wall face)
    let heights = |f: &FeatureSet| -> Vec<f64> {
        f.edges
            .iter()
            .filter(|e| e.label == FeatureLabel::Line)
            .map(|e| e.xyz.z + 1.15)
            .collect()
    };
    let raw = heights(&solid(&points));
    assert!(raw.len() >= 8, "{} raw line edges", raw.len());
    assert!(
        raw.iter().all(|&h| (0.015..0.05).contains(&h)),
        "raw heights {raw:?}"
    );
    let refined = heights(&extract_features(
        SensorId(0),
        LidarKind::SolidState,
        &points,
        &with_refinement(true),
    ));
    assert!(refined.len() >= 8, "{} refined line edges", refined.len());
    let mean = refined.iter().sum::<f64>() / refined.len() as f64;
    // refined: 1-5 mm above (raw: 22-39 mm)
    assert!(
        refined.iter().all(|h| h.abs() < 0.006),
        "refined heights {refined:?}"
    );
    assert!(
        mean.abs() < 0.004,
        "refined mean height {mean}, {refined:?}"
    );
}
