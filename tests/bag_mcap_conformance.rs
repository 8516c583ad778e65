//! The official MCAP conformance inputs (shared/realdata/mcap_conformance, 416 files: chunked or
//! not, compressed or not, with or without indexes, summary, statistics, padding, repeated
//! records): every message comes out with its channel's topic, its log time and its exact bytes,
//! in log-time order (ties in file order), for every variant.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use mmslam::bag;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// (topic, log_time, data) of every Message record in the expected listing, in log-time order.
fn expected_messages(json: &Value) -> Vec<(String, i64, Vec<u8>)> {
    let mut topics = BTreeMap::new();
    let mut out = Vec::new();
    for rec in json["records"].as_array().unwrap() {
        let fields: BTreeMap<&str, &Value> = rec["fields"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| (f[0].as_str().unwrap(), &f[1]))
            .collect();
        let num = |k: &str| fields[k].as_str().unwrap().parse::<i64>().unwrap();
        match rec["type"].as_str().unwrap() {
            "Channel" => {
                topics.insert(num("id"), fields["topic"].as_str().unwrap().to_string());
            }
            "Message" => {
                let data = fields["data"].as_array().unwrap();
                let data = data
                    .iter()
                    .map(|b| b.as_str().unwrap().parse().unwrap())
                    .collect();
                out.push((topics[&num("channel_id")].clone(), num("log_time"), data));
            }
            _ => {}
        }
    }
    out.sort_by_key(|m| m.1);
    out
}

fn read_all(path: &Path) -> Vec<(String, i64, Vec<u8>)> {
    let src = bag::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let all: Vec<usize> = (0..src.topics().len()).collect();
    src.messages(&all)
        .map(|m| {
            let m = m.unwrap();
            (
                src.topics()[m.topic].name.clone(),
                m.log_time.0,
                m.data.to_vec(),
            )
        })
        .collect()
}

#[test]
fn every_conformance_input_yields_the_expected_messages() {
    let Some(root) = common::realdata_file("mcap_conformance") else {
        return;
    };
    let (mut files, mut with_messages, mut messages) = (0, 0, 0);
    for case in std::fs::read_dir(root.join("inputs")).unwrap() {
        let case = case.unwrap().path();
        for input in std::fs::read_dir(&case).unwrap() {
            let input = input.unwrap().path();
            let stem = input.file_stem().unwrap().to_str().unwrap();
            let exp_path = root
                .join("expected")
                .join(case.file_name().unwrap())
                .join(format!("{stem}.json"));
            let exp: Value =
                serde_json::from_str(&std::fs::read_to_string(&exp_path).unwrap()).unwrap();
            let want = expected_messages(&exp);
            let got = read_all(&input);
            assert_eq!(got, want, "{}", input.display());
            files += 1;
            with_messages += usize::from(!want.is_empty());
            messages += got.len();
        }
    }
    assert_eq!(files, 416);
    // OneMessage, OneSchemalessMessage and TenMessages variants carry messages.
    assert!(with_messages >= 200, "{with_messages}");
    assert!(messages >= 1500, "{messages}");
}
