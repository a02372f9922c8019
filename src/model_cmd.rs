//! `updraft model`: evaluate the physics models on CSV rows, for checking them against
//! references and for plotting them.

use clap::Subcommand;
use std::io::{BufRead, Write};
use updraft_models::updraft::{self, RegionSink, ThermalGains, UpdraftModel};

use crate::CliResult;
use updraft_interfaces::files::clip_message;

#[derive(Subcommand)]
pub enum ModelCommand {
    /// Allen's updraft model: reads CSV on stdin, writes it with the model's outputs.
    ///
    /// Input header columns: `zi_m,wstar_mps,h_m,r_m` (any order), optional
    /// `n_thermals,area_m2` (area 0 or absent: no environmental sink); other columns
    /// are passed through. Output: the input columns, then
    /// `w_mps,r2_m,r1_m,wc_mps,we_mps,shape_row` (input columns of those names are
    /// replaced). A bad row stops with an error naming its line.
    Allen {
        /// Which form of the model to evaluate.
        #[arg(
            long,
            default_value_t = UpdraftModel::AllenReference,
            value_parser = crate::named_with_help(&UpdraftModel::ALL, UpdraftModel::name, model_help)
        )]
        model: UpdraftModel,
    },
}

/// The `--help` line of each model.
fn model_help(m: UpdraftModel) -> &'static str {
    match m {
        UpdraftModel::AllenReference => {
            "Allen's MATLAB reference function (the default; matches allen2006.csv)"
        }
        UpdraftModel::AllenPrinted => "The equations as printed in the AIAA paper",
        UpdraftModel::Gaussian => "Gaussian bell with the reference function's updraft flux",
    }
}

const OUTPUT_COLUMNS: [&str; 6] = ["w_mps", "r2_m", "r1_m", "wc_mps", "we_mps", "shape_row"];

pub fn run(cmd: ModelCommand) -> CliResult {
    match cmd {
        ModelCommand::Allen { model } => {
            let stdin = std::io::stdin().lock();
            let stdout = std::io::stdout().lock();
            allen_csv(model, stdin, stdout)
        }
    }
}

/// Largest boundary-layer depth (and |height|) the model is evaluated at, m.
const MAX_ZI_M: f64 = 2.0e4;
/// Largest convective velocity scale, m/s.
const MAX_WSTAR_MPS: f64 = 50.0;
/// Largest distance from the thermal's centre, m.
const MAX_R_M: f64 = 1.0e6;

/// Longest CSV line read, bytes: a longer one (or input without newlines, such as
/// `/dev/zero`) is an error naming its line, not unbounded memory.
pub const MAX_LINE_BYTES: u64 = 64 << 10;

/// The lines of `input`, each read with at most [`MAX_LINE_BYTES`]; a leading UTF-8
/// byte-order mark is dropped.
fn bounded_lines(mut input: impl BufRead) -> impl Iterator<Item = Result<String, String>> {
    let mut line_no = 0usize;
    let mut done = false;
    std::iter::from_fn(move || {
        if done {
            return None;
        }
        line_no += 1;
        let mut buf = Vec::new();
        let read =
            std::io::Read::take(input.by_ref(), MAX_LINE_BYTES + 1).read_until(b'\n', &mut buf);
        match read {
            Err(e) => {
                done = true;
                Some(Err(format!("line {line_no}: cannot read: {e}")))
            }
            Ok(0) => None,
            Ok(_) if buf.len() as u64 > MAX_LINE_BYTES && !buf.ends_with(b"\n") => {
                done = true;
                Some(Err(format!(
                    "line {line_no} is longer than {} KiB; is the input CSV?",
                    MAX_LINE_BYTES >> 10
                )))
            }
            Ok(_) => {
                if buf.ends_with(b"\n") {
                    buf.pop();
                    if buf.ends_with(b"\r") {
                        buf.pop();
                    }
                }
                if line_no == 1 && buf.starts_with(&[0xEF, 0xBB, 0xBF]) {
                    buf.drain(..3);
                }
                Some(String::from_utf8(buf).map_err(|_| format!("line {line_no} is not UTF-8")))
            }
        }
    })
}

/// Evaluates `model` on every CSV row of `input`; writes the rows with the outputs. An
/// error names the line and the column; a quoted cell or header of any length is cut
/// ([`clip_message`]).
pub fn allen_csv(model: UpdraftModel, input: impl BufRead, out: impl Write) -> CliResult {
    allen_rows(model, input, out).map_err(|e| clip_message(&e.to_string()).into())
}

fn allen_rows(model: UpdraftModel, input: impl BufRead, mut out: impl Write) -> CliResult {
    let mut lines = bounded_lines(input).enumerate();
    let header = loop {
        match lines.next() {
            Some((_, line)) => {
                let line = line?;
                if !line.trim().is_empty() {
                    break line;
                }
            }
            None => {
                return Err(
                    "empty input: expected a CSV header with zi_m,wstar_mps,h_m,r_m".into(),
                );
            }
        }
    };
    let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) {
            return Err(format!("line 1: the header has the column {n:?} twice").into());
        }
    }
    let find = |name: &str| names.iter().position(|n| n == name);
    let required = |name: &str| {
        find(name).ok_or_else(|| {
            format!("line 1: the header has no {name} column (need zi_m,wstar_mps,h_m,r_m)")
        })
    };
    let (i_zi, i_ws, i_h, i_r) = (
        required("zi_m")?,
        required("wstar_mps")?,
        required("h_m")?,
        required("r_m")?,
    );
    let (i_n, i_a) = (find("n_thermals"), find("area_m2"));
    let keep: Vec<usize> = (0..names.len())
        .filter(|&i| !OUTPUT_COLUMNS.contains(&names[i].as_str()))
        .collect();

    let mut head: Vec<&str> = keep.iter().map(|&i| names[i].as_str()).collect();
    head.extend(OUTPUT_COLUMNS);
    writeln!(out, "{}", head.join(","))?;

    for (idx, line) in lines {
        let line_no = idx + 1;
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(format!(
                "line {line_no}: {} fields, the header has {}",
                cells.len(),
                names.len()
            )
            .into());
        }
        let num = |i: usize| -> Result<f64, String> {
            let v: f64 = cells[i].parse().map_err(|_| {
                format!(
                    "line {line_no}: {} = {:?} is not a number",
                    names[i], cells[i]
                )
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("line {line_no}: {} = {v} is not finite", names[i]))
            }
        };
        let (zi, ws, h, r) = (num(i_zi)?, num(i_ws)?, num(i_h)?, num(i_r)?);
        if zi <= 0.0 {
            return Err(format!("line {line_no}: zi_m must be > 0, got {zi}").into());
        }
        if ws < 0.0 {
            return Err(format!("line {line_no}: wstar_mps must be >= 0, got {ws}").into());
        }
        if r < 0.0 {
            return Err(
                format!("line {line_no}: r_m is a distance and must be >= 0, got {r}").into(),
            );
        }
        // The models are fits to the convective boundary layer: beyond these bounds
        // their formulas return numbers that mean nothing (1e300 m gave -1.1e8 m/s).
        for (name, v, max) in [
            ("zi_m", zi, MAX_ZI_M),
            ("wstar_mps", ws, MAX_WSTAR_MPS),
            ("h_m", h.abs(), MAX_ZI_M),
            ("r_m", r, MAX_R_M),
        ] {
            if v > max {
                return Err(format!(
                    "line {line_no}: {name} = {v:e} is beyond the model's range (|{name}| <= {max})"
                )
                .into());
            }
        }
        let area = i_a.map(num).transpose()?.unwrap_or(0.0);
        let sink = if area > 0.0 {
            let n = match i_n {
                Some(i) => num(i)?,
                None => {
                    return Err(
                        format!("line {line_no}: area_m2 > 0 needs an n_thermals column").into(),
                    );
                }
            };
            let sink = RegionSink::new(n, area).map_err(|e| format!("line {line_no}: {e}"))?;
            updraft::check_sink(zi, h, sink).map_err(|e| format!("line {line_no}: {e}"))?;
            Some(sink)
        } else if area < 0.0 {
            return Err(
                format!("line {line_no}: area_m2 must be >= 0 (0: no sink), got {area}").into(),
            );
        } else {
            None
        };
        let s = updraft::evaluate(model, r, h, zi, ws, ThermalGains::default(), sink);
        let mut row: Vec<String> = keep.iter().map(|&i| cells[i].to_string()).collect();
        row.extend([
            format!("{:.9}", s.w_mps),
            format!("{:.9}", s.r2_m),
            format!("{:.9}", s.r1_m),
            format!("{:.9}", s.wc_mps),
            format!("{:.9}", s.we_mps),
            s.shape_row.to_string(),
        ]);
        writeln!(out, "{}", row.join(","))?;
    }
    out.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_csv(text: &str) -> Result<String, String> {
        let mut out = Vec::new();
        allen_csv(UpdraftModel::AllenReference, text.as_bytes(), &mut out)
            .map_err(|e| e.to_string())?;
        Ok(String::from_utf8(out).unwrap())
    }

    #[test]
    fn reproduces_the_reference_csv() {
        let reference = include_str!("../models/tests/data/allen2006.csv");
        let out = run_csv(reference).unwrap();
        let ref_lines: Vec<&str> = reference.lines().collect();
        let out_lines: Vec<&str> = out.lines().collect();
        assert_eq!(ref_lines[0], out_lines[0], "same header layout");
        assert_eq!(ref_lines.len(), out_lines.len());
        for (a, b) in ref_lines[1..].iter().zip(&out_lines[1..]) {
            let a: Vec<f64> = a.split(',').map(|v| v.parse().unwrap()).collect();
            let b: Vec<f64> = b.split(',').map(|v| v.parse().unwrap()).collect();
            for c in 6..11 {
                assert!((a[c] - b[c]).abs() <= 1e-6, "{a:?} vs {b:?} column {c}");
            }
            assert_eq!(a[11], b[11]);
        }
    }

    #[test]
    fn bad_rows_name_their_line() {
        let e = run_csv("zi_m,wstar_mps,h_m,r_m\n1401,2.56,300,0\n1401,x,300,5\n").unwrap_err();
        assert!(e.contains("line 3") && e.contains("wstar_mps"), "{e}");
        let e = run_csv("zi_m,wstar_mps,h_m,r_m\n1401,2.56,300\n").unwrap_err();
        assert!(e.contains("line 2"), "{e}");
        let e = run_csv("zi_m,wstar_mps,h_m\n").unwrap_err();
        assert!(e.contains("r_m"), "{e}");
        let e = run_csv("zi_m,wstar_mps,h_m,r_m\n-5,2.56,300,0\n").unwrap_err();
        assert!(e.contains("zi_m must be > 0"), "{e}");
        let e = run_csv("zi_m,wstar_mps,h_m,r_m,n_thermals,area_m2\n1401,2.56,300,0,1000,10000\n")
            .unwrap_err();
        assert!(e.contains("line 2"), "{e}");
    }

    #[test]
    fn endless_lines_duplicate_columns_and_a_bom() {
        let mut out = Vec::new();
        let e = allen_csv(
            UpdraftModel::AllenReference,
            std::io::BufReader::new(std::io::repeat(0)),
            &mut out,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("line 1 is longer than 64 KiB"), "{e}");
        let e = run_csv("zi_m,wstar_mps,h_m,r_m\n1e300,2.56,300,0\n").unwrap_err();
        assert!(
            e.contains("line 2: zi_m = 1e300 is beyond the model's range"),
            "{e}"
        );
        let e = run_csv("zi_m,wstar_mps,h_m,r_m,h_m\n1401,2.56,300,0,1\n").unwrap_err();
        assert!(e.contains("\"h_m\" twice"), "{e}");
        let out = run_csv("\u{feff}zi_m,wstar_mps,h_m,r_m\r\n1401,2.56,300,0\r\n").unwrap();
        assert!(out.starts_with("zi_m,"), "{out}");
    }

    #[test]
    fn minimal_columns_work_without_sink() {
        let out = run_csv("r_m,h_m,zi_m,wstar_mps\n0,300,1401,2.56\n").unwrap();
        let row: Vec<&str> = out.lines().nth(1).unwrap().split(',').collect();
        assert!((row[4].parse::<f64>().unwrap() - 2.740963).abs() < 1e-6);
    }
}
