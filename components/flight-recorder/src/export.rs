//! A topic of a flight log as CSV or JSON lines, for spreadsheets and scripts.
//!
//! JSON lines: one object per message, `{"log_time_ns":…,"publish_time_ns":…,"message":…}`
//! with the message exactly as recorded. CSV: one row per message, columns
//! `log_time_ns, publish_time_ns`, then every leaf of the message in field order
//! (`header.seq`, `position_ned_m[0]`, …). An array of objects (the particle cloud's
//! `particles`) becomes one row per element, its fields prefixed with the array's name
//! and the rest of the message repeated, so a cloud is a table of particles. Fields
//! are quoted as RFC 4180 says (by the `csv` crate): a field holding a comma, a double
//! quote, CR or LF is enclosed in double quotes, its quotes doubled; rows end in LF.

use std::collections::HashMap;
use std::fmt;
use std::io::Write;

use serde::Deserialize;
use serde::de::{MapAccess, SeqAccess, Visitor};

use crate::reader::{FlightLog, RawMessage};

/// Output formats of [`export_topic`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    Csv,
    Jsonl,
}

/// Why an export failed.
#[derive(Debug)]
pub enum ExportError {
    /// The log has no channel with that topic; the topics it has are listed.
    NoSuchTopic {
        topic: String,
        available: Vec<String>,
    },
    Io(std::io::Error),
}

impl fmt::Display for ExportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoSuchTopic { topic, available } => write!(
                f,
                "the log has no topic {topic:?}; it has: {}",
                if available.is_empty() {
                    "no topics at all".to_string()
                } else {
                    available.join(", ")
                }
            ),
            Self::Io(e) => write!(f, "cannot write the export: {e}"),
        }
    }
}

impl std::error::Error for ExportError {}

impl From<std::io::Error> for ExportError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

/// What an export wrote.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ExportStats {
    /// Messages exported.
    pub messages: u64,
    /// Rows (CSV) or lines (JSON lines) written, header row excluded.
    pub rows: u64,
    /// Messages skipped because their payload is not JSON.
    pub skipped: u64,
}

/// Writes every message of `topic` to `out`.
pub fn export_topic<W: Write>(
    log: &FlightLog,
    topic: &str,
    format: ExportFormat,
    out: &mut W,
) -> Result<ExportStats, ExportError> {
    if log.channel(topic).is_none() {
        return Err(ExportError::NoSuchTopic {
            topic: topic.to_string(),
            available: log.channels().iter().map(|c| c.topic.clone()).collect(),
        });
    }
    match format {
        ExportFormat::Jsonl => export_jsonl(log, topic, out),
        ExportFormat::Csv => export_csv(log, topic, out),
    }
}

fn export_jsonl<W: Write>(
    log: &FlightLog,
    topic: &str,
    out: &mut W,
) -> Result<ExportStats, ExportError> {
    let mut stats = ExportStats::default();
    for m in log.raw_messages(topic) {
        // Re-parse so that a damaged payload never yields a broken line.
        match serde_json::from_slice::<serde_json::Value>(&m.data) {
            Ok(v) => {
                writeln!(
                    out,
                    "{{\"log_time_ns\":{},\"publish_time_ns\":{},\"message\":{}}}",
                    m.log_time_ns, m.publish_time_ns, v
                )?;
                stats.messages += 1;
                stats.rows += 1;
            }
            Err(_) => stats.skipped += 1,
        }
    }
    Ok(stats)
}

/// A JSON value that keeps its object keys in document order (serde_json's `Value`
/// sorts them), so CSV columns follow the struct's field order.
#[derive(Debug, Clone, PartialEq)]
enum Ordered {
    Scalar(String),
    Array(Vec<Ordered>),
    Object(Vec<(String, Ordered)>),
}

impl<'de> Deserialize<'de> for Ordered {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Ordered;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("any JSON value")
            }
            fn visit_bool<E>(self, v: bool) -> Result<Ordered, E> {
                Ok(Ordered::Scalar(v.to_string()))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Ordered, E> {
                Ok(Ordered::Scalar(v.to_string()))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Ordered, E> {
                Ok(Ordered::Scalar(v.to_string()))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Ordered, E> {
                // serde_json's float formatting is the shortest that round-trips.
                Ok(Ordered::Scalar(
                    serde_json::Number::from_f64(v).map_or_else(String::new, |n| n.to_string()),
                ))
            }
            fn visit_str<E>(self, v: &str) -> Result<Ordered, E> {
                Ok(Ordered::Scalar(v.to_string()))
            }
            fn visit_unit<E>(self) -> Result<Ordered, E> {
                Ok(Ordered::Scalar(String::new()))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Ordered, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = a.next_element()? {
                    v.push(x);
                }
                Ok(Ordered::Array(v))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Ordered, A::Error> {
                let mut v = Vec::new();
                while let Some((k, x)) = a.next_entry::<String, Ordered>()? {
                    v.push((k, x));
                }
                Ok(Ordered::Object(v))
            }
        }
        d.deserialize_any(V)
    }
}

/// Flattens `v` into `(column, value)` pairs; the first array of objects met is
/// returned separately (with its path) so the caller can explode it into rows.
fn flatten<'a>(
    prefix: &str,
    v: &'a Ordered,
    out: &mut Vec<(String, String)>,
    rows: &mut Option<(String, &'a [Ordered])>,
) {
    match v {
        Ordered::Scalar(s) => out.push((prefix.to_string(), s.clone())),
        Ordered::Object(fields) => {
            for (k, x) in fields {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&p, x, out, rows);
            }
        }
        Ordered::Array(items) => {
            let objects =
                !items.is_empty() && items.iter().all(|i| matches!(i, Ordered::Object(_)));
            if objects && rows.is_none() {
                *rows = Some((prefix.to_string(), items));
            } else {
                for (i, x) in items.iter().enumerate() {
                    flatten(&format!("{prefix}[{i}]"), x, out, rows);
                }
            }
        }
    }
}

/// The rows of one message: `(column, value)` lists.
fn message_rows(v: &Ordered) -> Vec<Vec<(String, String)>> {
    let mut base = Vec::new();
    let mut rows = None;
    flatten("", v, &mut base, &mut rows);
    match rows {
        None => vec![base],
        Some((path, items)) => items
            .iter()
            .map(|item| {
                let mut row = base.clone();
                let mut nested = None;
                flatten(&path, item, &mut row, &mut nested);
                row
            })
            .collect(),
    }
}

fn export_csv<W: Write>(
    log: &FlightLog,
    topic: &str,
    out: &mut W,
) -> Result<ExportStats, ExportError> {
    Ok(write_csv(|| log.raw_messages(topic), out)?)
}

/// The CSV of `messages` (their JSON payloads) on `out`. Two passes, so that only the
/// column set is held, not the messages: the columns, then the rows.
fn write_csv<W: Write, I: Iterator<Item = RawMessage>>(
    mut messages: impl FnMut() -> I,
    out: &mut W,
) -> std::io::Result<ExportStats> {
    let mut stats = ExportStats::default();
    // Pass 1: the columns, in order of first appearance over all messages (a foreign
    // file's messages need not all have the same fields).
    let mut columns: Vec<String> = vec!["log_time_ns".into(), "publish_time_ns".into()];
    let mut index: HashMap<String, usize> = columns
        .iter()
        .enumerate()
        .map(|(i, c)| (c.clone(), i))
        .collect();
    for m in messages() {
        let Ok(v) = serde_json::from_slice::<Ordered>(&m.data) else {
            stats.skipped += 1;
            continue;
        };
        for row in &message_rows(&v) {
            for (k, _) in row {
                if !index.contains_key(k) {
                    index.insert(k.clone(), columns.len());
                    columns.push(k.clone());
                }
            }
        }
    }
    // The `csv` writer quotes only the fields that need it and ends rows in LF.
    let mut w = csv::Writer::from_writer(out);
    w.write_record(&columns).map_err(std::io::Error::from)?;
    let mut line = vec![String::new(); columns.len()];
    for m in messages() {
        let Ok(v) = serde_json::from_slice::<Ordered>(&m.data) else {
            continue;
        };
        stats.messages += 1;
        for row in message_rows(&v) {
            line.iter_mut().for_each(String::clear);
            line[0] = m.log_time_ns.to_string();
            line[1] = m.publish_time_ns.to_string();
            for (k, v) in row {
                // A column first seen in pass 2 (the file changed between the passes)
                // is dropped rather than misplaced.
                if let Some(&i) = index.get(&k) {
                    line[i] = v;
                }
            }
            w.write_record(&line).map_err(std::io::Error::from)?;
            stats.rows += 1;
        }
    }
    w.flush()?;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_quotes_commas_quotes_and_newlines() {
        let text = "line one\nsays \"a, b\"";
        let msg = |t: u64, note: &str| RawMessage {
            channel_id: 1,
            sequence: t as u32,
            log_time_ns: t,
            publish_time_ns: t + 1,
            data: serde_json::json!({ "note": note, "x": 1.5 })
                .to_string()
                .into_bytes(),
        };
        let messages = [msg(7, text), msg(8, "plain"), msg(9, "cr\rhere")];
        let mut out = Vec::new();
        let stats = write_csv(|| messages.iter().cloned(), &mut out).unwrap();
        assert_eq!(stats.rows, 3);
        let csv = String::from_utf8(out).unwrap();
        assert_eq!(
            csv,
            "log_time_ns,publish_time_ns,note,x\n\
             7,8,\"line one\nsays \"\"a, b\"\"\",1.5\n\
             8,9,plain,1.5\n\
             9,10,\"cr\rhere\",1.5\n"
        );
        // And a CSV reader gets the fields back as they were.
        let mut r = csv::Reader::from_reader(csv.as_bytes());
        let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
        assert_eq!(&rows[0][2], text);
        assert_eq!(&rows[2][2], "cr\rhere");
    }

    #[test]
    fn columns_keep_field_order_and_arrays_become_rows() {
        let v: Ordered = serde_json::from_str(
            r#"{"header":{"seq":3,"tick":1},"total":2,"p":[{"x":1.5,"y":"a,b"},{"x":-2,"y":"c"}]}"#,
        )
        .unwrap();
        let rows = message_rows(&v);
        assert_eq!(rows.len(), 2);
        let cols: Vec<&str> = rows[0].iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(cols, ["header.seq", "header.tick", "total", "p.x", "p.y"]);
        assert_eq!(rows[0][4].1, "a,b");
        assert_eq!(rows[1][3].1, "-2");
        let v: Ordered = serde_json::from_str(r#"{"pos":[1.0,2.5],"ok":true}"#).unwrap();
        let rows = message_rows(&v);
        assert_eq!(
            rows[0],
            vec![
                ("pos[0]".to_string(), "1.0".to_string()),
                ("pos[1]".to_string(), "2.5".to_string()),
                ("ok".to_string(), "true".to_string())
            ]
        );
    }
}
