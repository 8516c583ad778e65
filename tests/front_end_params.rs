//! The front-end parameter sections round-trip through TOML, fill omitted keys from their
//! `Default`, and reject unknown keys (so a typo in `mmslam.toml` is an error, not a default).

use mmslam::features::FeatureParams;
use mmslam::merge::MergeParams;
use mmslam::odometry::{LocalMapParams, RobustKernel, ScanToMapParams};

#[test]
fn defaults_round_trip_through_toml() {
    let f = FeatureParams::default();
    assert_eq!(
        toml::from_str::<FeatureParams>(&toml::to_string(&f).unwrap()).unwrap(),
        f
    );
    let m = MergeParams::default();
    assert_eq!(
        toml::from_str::<MergeParams>(&toml::to_string(&m).unwrap()).unwrap(),
        m
    );
    let l = LocalMapParams::default();
    assert_eq!(
        toml::from_str::<LocalMapParams>(&toml::to_string(&l).unwrap()).unwrap(),
        l
    );
    let s = ScanToMapParams::default();
    assert_eq!(
        toml::from_str::<ScanToMapParams>(&toml::to_string(&s).unwrap()).unwrap(),
        s
    );
}

#[test]
fn partial_sections_keep_the_other_defaults_and_typos_fail() {
    let f: FeatureParams = toml::from_str("[solid_state]\nnoise_m = 0.05\n").unwrap();
    assert_eq!(f.solid_state.noise_m, 0.05);
    // the other fields of that section keep the *solid-state* defaults, not the spinning ones
    assert_eq!(
        f.solid_state.cell_m,
        FeatureParams::default().solid_state.cell_m
    );
    assert_eq!(f.spinning, FeatureParams::default().spinning);
    assert!(toml::from_str::<FeatureParams>("[spinning]\nnoise = 0.05\n").is_err());
    let s: ScanToMapParams = toml::from_str("kernel = \"cauchy\"\n").unwrap();
    assert_eq!(s.kernel, RobustKernel::Cauchy);
    assert!(toml::from_str::<ScanToMapParams>("max_iter = 3\n").is_err());
    assert!(toml::from_str::<MergeParams>("min_edge = 3\n").is_err());
    assert!(toml::from_str::<LocalMapParams>("knn = 3\n").is_err());
}
