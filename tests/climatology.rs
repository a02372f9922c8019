//! Thermals drawn from the climatology, through the real binary: `updraft scenario
//! list` names the embedded scenarios, `updraft sim --scenario climatology` reports
//! what its seed drew, a bad draw key is refused with the key named, and a campaign
//! writes the drawn columns and splits its table with `--by`.

mod common;

use common::updraft;
use std::process::{Command, Stdio};

fn sim_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec![
        "sim",
        "--scenario",
        "climatology",
        "--duration",
        "60",
        "--json",
    ];
    all.extend(args);
    serde_json::from_slice(&updraft(&all).stdout).unwrap()
}

#[test]
fn scenario_list_names_both_embedded_scenarios() {
    let out = String::from_utf8(updraft(&["scenario", "list"]).stdout).unwrap();
    let names: Vec<&str> = out
        .lines()
        .map(|l| l.split_whitespace().next().unwrap())
        .collect();
    assert_eq!(
        names,
        ["default", "climatology", "soaring", "replay"],
        "{out}"
    );
    assert!(
        out.lines().all(|l| l.split_whitespace().count() > 3),
        "{out}"
    );
    let shown = String::from_utf8(updraft(&["scenario", "show", "climatology"]).stdout).unwrap();
    assert!(shown.contains("[thermal_field.draw]"), "{shown}");
    assert!(shown.contains("zi_gamma_shape = 8.0"), "{shown}");
}

#[test]
fn sim_reports_what_the_seed_drew() {
    let a = sim_json(&[]);
    let d = &a["drawn"];
    for key in [
        "zi_m",
        "wstar_mps",
        "height_m",
        "drift_mps",
        "drift_dir_deg",
        "gain_sigma",
        "gain_tau_s",
    ] {
        assert!(d[key].as_f64().is_some(), "{key} in {d}");
    }
    assert!(d["radius_gains"][0].as_f64().is_some(), "{d}");
    assert!(d["strength_gains"][0].as_f64().is_some(), "{d}");
    assert!(d["truth_model"].as_str().is_some(), "{d}");
    assert_eq!(a["scenario"], "climatology");
    let h = d["height_m"].as_f64().unwrap();
    assert!(h >= 150.0 && h <= 0.5 * d["zi_m"].as_f64().unwrap(), "{d}");
    assert!(d["drift_mps"].as_f64().unwrap() <= 4.0, "{d}");
    // The same seed draws the same; another seed draws another thermal.
    assert_eq!(sim_json(&[]), a);
    let b = sim_json(&["--seed", "2"]);
    assert_ne!(b["drawn"]["zi_m"], d["zi_m"]);
    // The text summary says it too; the default scenario draws nothing.
    let text = String::from_utf8(
        updraft(&["sim", "--scenario", "climatology", "--duration", "60"]).stdout,
    )
    .unwrap();
    assert!(text.contains("\n  drawn                zi "), "{text}");
    let default: serde_json::Value =
        serde_json::from_slice(&updraft(&["sim", "--duration", "60", "--json"]).stdout).unwrap();
    assert!(default.get("drawn").is_none(), "{default}");
}

#[test]
fn a_bad_draw_key_is_refused_with_the_key_named() {
    let dir = std::env::temp_dir().join(format!("updraft-clim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(&file, "[thermal_field.draw]\nheight_max_frac_zi = 2\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args(["sim", "--scenario"])
        .arg(&file)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("thermal_field.draw.height_max_frac_zi must be in [0.05, 0.9], got 2"),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args(["sim", "--scenario", "climatologie"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(
            "neither an embedded scenario (default, climatology, soaring, replay) nor a file"
        ),
        "{err}"
    );
}

#[test]
fn a_campaign_writes_the_drawn_columns_and_splits_its_table_by_them() {
    let dir = std::env::temp_dir().join(format!("updraft-clim-c-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.to_string_lossy().into_owned();
    updraft(&[
        "campaign",
        "--scenario",
        "climatology",
        "--filters",
        "rapf,centroid",
        "--particles",
        "200",
        "--runs",
        "4",
        "--duration",
        "60",
        "--by",
        "thermal.wstar_mps:2",
        "--quiet",
        "--out",
        &out,
    ]);
    let csv = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    let table = std::fs::read_to_string(dir.join("table.md")).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header[22], "update_us_median",
        "the old columns keep their places"
    );
    assert_eq!(&header[23..25], ["thermal.zi_m", "thermal.wstar_mps"]);
    assert_eq!(header.last(), Some(&"thermal.truth_model"));
    // Every run drew its own w*: four distinct values, each row filled.
    let mut wstar: Vec<&str> = lines.map(|l| l.split(',').nth(24).unwrap()).collect();
    assert_eq!(wstar.len(), 8);
    assert!(wstar.iter().all(|w| w.parse::<f64>().is_ok()), "{wstar:?}");
    wstar.dedup();
    assert_eq!(wstar.len(), 4, "{wstar:?}");
    // The overall table, then one per bin of two flights each.
    assert!(
        table.contains("## Split by `thermal.wstar_mps:2`"),
        "{table}"
    );
    let bins: Vec<&str> = table.lines().filter(|l| l.starts_with("### ")).collect();
    assert_eq!(bins.len(), 2, "{table}");
    assert!(bins[0].starts_with("### thermal.wstar_mps < ") && bins[0].ends_with("(2 flights)"));
    assert!(bins[1].starts_with("### thermal.wstar_mps ≥ ") && bins[1].ends_with("(2 flights)"));
    assert_eq!(table.matches("| rapf | 200 |").count(), 3, "{table}");

    // Without a draw there is nothing to split by.
    let out = Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args(["campaign", "--runs", "1", "--duration", "30", "--quiet"])
        .args(["--by", "thermal.wstar_mps", "--out"])
        .arg(dir.join("none"))
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--by thermal.wstar_mps") && err.contains("\"paper-default\" draws nothing"),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args(["campaign", "--by", "thermal.w", "--out", "/nonexistent"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("\"thermal.w\" is not a drawn value"), "{err}");
}
