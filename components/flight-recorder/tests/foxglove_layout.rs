//! The Foxglove layout in `foxglove/updraft-layout.json` names only fields that exist:
//! every message path resolves to a number (or bool) in a recorded message.

use updraft_flight_recorder::FlightLog;
use updraft_flight_recorder::synthetic::synthetic_run;

/// Resolves `a.b[0].c` / `a[:].c` (all elements) in `v`; returns the leaves.
fn resolve<'a>(v: &'a serde_json::Value, path: &str) -> Vec<&'a serde_json::Value> {
    let mut cur = vec![v];
    for part in path.split('.') {
        let (name, index) = match part.find('[') {
            Some(i) => (&part[..i], Some(&part[i + 1..part.len() - 1])),
            None => (part, None),
        };
        cur = cur.into_iter().filter_map(|x| x.get(name)).collect();
        if let Some(ix) = index {
            cur = cur
                .into_iter()
                .flat_map(|x| match (ix, x.as_array()) {
                    (":", Some(a)) => a.iter().collect::<Vec<_>>(),
                    (i, Some(a)) => a.get(i.parse::<usize>().unwrap()).into_iter().collect(),
                    _ => vec![],
                })
                .collect();
        }
    }
    cur
}

#[test]
fn every_layout_path_names_a_recorded_field() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../foxglove/updraft-layout.json"),
    )
    .unwrap();
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let log = FlightLog::from_bytes(&synthetic_run(3.0, 1).to_mcap_bytes()).unwrap();
    let mut checked = 0;
    for (id, panel) in layout["configById"].as_object().unwrap() {
        let mut paths: Vec<String> = panel["paths"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["value"].as_str().unwrap().to_string())
            .collect();
        if let Some(x) = panel.get("xAxisPath") {
            paths.push(x["value"].as_str().unwrap().to_string());
        }
        for p in paths {
            let (topic, field) = p.split_once('.').unwrap();
            let msg = log
                .raw_messages(topic)
                .next()
                .unwrap_or_else(|| panic!("{id}: no messages on topic {topic:?}"));
            let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
            let leaves = resolve(&v, field);
            assert!(!leaves.is_empty(), "{id}: {p} resolves to nothing");
            assert!(
                leaves.iter().all(|l| l.is_number() || l.is_boolean()),
                "{id}: {p} is not numeric"
            );
            checked += 1;
        }
    }
    assert!(checked >= 15, "{checked}");
}
