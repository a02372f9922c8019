//! A small IGC parser that never panics and never holds more than a bounded amount.
//!
//! What it reads: the `HFDTE` date, the `HFGTY` glider type, the `I` record (which
//! byte columns of a B record hold which extension) and every `B` record (UTC time,
//! latitude, longitude, validity, pressure and GNSS altitude, and the extensions
//! `TAS` true airspeed, `VAT` total-energy vario, `ENL` engine noise). Every other
//! record is ignored; a line that is no IGC record at all is counted as garbage.
//!
//! Why not the `igc` crate: its last release (0.2.2) is from 2019, and its record
//! parsers index and assert on the input (`as_bytes()[0]`, `assert!`), so a hostile
//! line panics; it also has no bound on the input. This parser reads a stream line by
//! line with a cap on the line length and on the whole input ([`Limits`]).
//!
//! Bad input is either a named error ([`IgcError`]) or a counted skip ([`Skips`]):
//! - a B record that does not parse (length, digits, ranges): `malformed_fixes`;
//! - validity `V` (no 3-D GNSS fix): `invalid_fixes`;
//! - a time equal to the last accepted fix's: `duplicate_fixes`;
//! - a time before the last accepted fix's by less than 12 h: `time_backwards`;
//!   by 12 h or more it is the midnight rollover (UTC days continue, `time_s` goes on
//!   past 86 400);
//! - a malformed `I` record: `bad_extension_records` (the fixes are read without
//!   extensions);
//! - a line longer than [`Limits::max_line_bytes`]: `long_lines` (its rest discarded);
//! - a line that is not an IGC record (first byte not `A`–`L`): `garbage_lines`.

use std::io::{BufRead, Read};
use std::path::Path;

use serde::Serialize;

/// Bounds on what the parser reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// The most bytes read; a longer input is [`IgcError::TooLarge`]. Default 32 MiB
    /// (a 24 h flight at 1 s fixes is ≈ 6 MB).
    pub max_bytes: u64,
    /// The longest line kept, bytes; longer lines are counted and skipped. Default 1024.
    pub max_line_bytes: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_bytes: 32 * 1024 * 1024,
            max_line_bytes: 1024,
        }
    }
}

/// Why a file could not be read as a flight.
#[derive(Debug)]
pub enum IgcError {
    /// The file could not be opened or read.
    Io(std::io::Error),
    /// The input is larger than [`Limits::max_bytes`].
    TooLarge { limit_bytes: u64 },
    /// No valid B record (fix) at all.
    NoFixes { lines: u64, skips: Skips },
}

impl std::fmt::Display for IgcError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "cannot read the IGC file: {e}"),
            Self::TooLarge { limit_bytes } => write!(
                f,
                "the IGC file is larger than {limit_bytes} bytes (no flight log is that \
                 large; is it an IGC file?)"
            ),
            Self::NoFixes { lines, skips } => write!(
                f,
                "no valid fix (B record) in {lines} lines ({} malformed, {} without a 3-D \
                 fix, {} garbage lines)",
                skips.malformed_fixes, skips.invalid_fixes, skips.garbage_lines
            ),
        }
    }
}

impl std::error::Error for IgcError {}

/// Lines skipped, by reason (see the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Skips {
    pub malformed_fixes: u64,
    pub invalid_fixes: u64,
    pub duplicate_fixes: u64,
    pub time_backwards: u64,
    pub bad_extension_records: u64,
    pub long_lines: u64,
    pub garbage_lines: u64,
}

impl Skips {
    /// All skipped lines.
    pub fn total(&self) -> u64 {
        self.malformed_fixes
            + self.invalid_fixes
            + self.duplicate_fixes
            + self.time_backwards
            + self.bad_extension_records
            + self.long_lines
            + self.garbage_lines
    }
}

/// One extension of the I record: its three-letter code and its byte columns in a B
/// record (0-based, end exclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Extension {
    pub code: [u8; 3],
    pub start: usize,
    pub end: usize,
}

impl Extension {
    /// The code as text.
    pub fn code_str(&self) -> &str {
        std::str::from_utf8(&self.code).unwrap_or("???")
    }
}

/// One accepted fix.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Fix {
    /// UTC seconds since midnight of the flight's first day (past 86 400 after the
    /// midnight rollover).
    pub time_s: f64,
    /// Latitude, degrees north (WGS-84).
    pub lat_deg: f64,
    /// Longitude, degrees east (WGS-84).
    pub lon_deg: f64,
    /// Pressure altitude (ISA, 1013.25 hPa), m.
    pub pressure_alt_m: f64,
    /// GNSS altitude above the WGS-84 ellipsoid, m.
    pub gnss_alt_m: f64,
    /// True airspeed from the `TAS` extension, m/s.
    pub tas_mps: Option<f64>,
    /// Total-energy climb rate from the `VAT` extension, m/s (positive up).
    pub te_vario_mps: Option<f64>,
    /// Engine noise level from the `ENL` extension, 0..999.
    pub engine_noise: Option<f64>,
}

/// A parsed flight.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    /// The `HFDTE` date (year, month, day), if present and valid.
    pub date: Option<(u16, u8, u8)>,
    /// The `HFGTY` glider type, if present.
    pub glider_type: Option<String>,
    /// The extensions of the (last) I record.
    pub extensions: Vec<Extension>,
    /// Accepted fixes, strictly increasing in time.
    pub fixes: Vec<Fix>,
    /// Lines skipped, by reason.
    pub skips: Skips,
    /// Lines read.
    pub lines: u64,
}

impl Flight {
    /// Whether the I record declares extension `code`.
    pub fn has_extension(&self, code: &str) -> bool {
        self.extensions.iter().any(|e| e.code_str() == code)
    }
}

/// Reads and parses an IGC file (at most [`Limits::max_bytes`]; a larger file is
/// refused before it is read).
pub fn read_file(path: &Path, limits: &Limits) -> Result<Flight, IgcError> {
    let f = std::fs::File::open(path).map_err(IgcError::Io)?;
    if let Ok(m) = f.metadata()
        && m.len() > limits.max_bytes
    {
        return Err(IgcError::TooLarge {
            limit_bytes: limits.max_bytes,
        });
    }
    parse(std::io::BufReader::new(f), limits)
}

/// Parses an IGC stream.
pub fn parse<R: Read>(input: R, limits: &Limits) -> Result<Flight, IgcError> {
    let mut r = std::io::BufReader::new(input.take(limits.max_bytes.saturating_add(1)));
    let mut p = Parser::default();
    let mut line = Vec::with_capacity(128);
    let mut read_total: u64 = 0;
    loop {
        line.clear();
        let (n, truncated) = read_line_capped(&mut r, &mut line, limits.max_line_bytes)?;
        if n == 0 {
            break;
        }
        read_total += n as u64;
        if read_total > limits.max_bytes {
            return Err(IgcError::TooLarge {
                limit_bytes: limits.max_bytes,
            });
        }
        p.lines += 1;
        if truncated {
            p.skips.long_lines += 1;
            continue;
        }
        while matches!(line.last(), Some(b'\n' | b'\r')) {
            line.pop();
        }
        p.line(&line);
    }
    if p.fixes.is_empty() {
        return Err(IgcError::NoFixes {
            lines: p.lines,
            skips: p.skips,
        });
    }
    Ok(Flight {
        date: p.date,
        glider_type: p.glider_type,
        extensions: p.extensions,
        fixes: p.fixes,
        skips: p.skips,
        lines: p.lines,
    })
}

/// Reads one line (through `\n`) into `buf`, keeping at most `max` bytes; returns the
/// bytes consumed and whether the line was longer than `max`.
fn read_line_capped<R: BufRead>(
    r: &mut R,
    buf: &mut Vec<u8>,
    max: usize,
) -> Result<(usize, bool), IgcError> {
    let mut consumed = 0;
    let mut truncated = false;
    loop {
        let avail = match r.fill_buf() {
            Ok(a) => a,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(IgcError::Io(e)),
        };
        if avail.is_empty() {
            return Ok((consumed, truncated));
        }
        let (take, done) = match avail.iter().position(|&b| b == b'\n') {
            Some(i) => (i + 1, true),
            None => (avail.len(), false),
        };
        let room = max.saturating_sub(buf.len());
        if take > room {
            truncated = true;
        }
        buf.extend_from_slice(&avail[..take.min(room)]);
        r.consume(take);
        consumed += take;
        if done {
            return Ok((consumed, truncated));
        }
    }
}

#[derive(Default)]
struct Parser {
    date: Option<(u16, u8, u8)>,
    glider_type: Option<String>,
    extensions: Vec<Extension>,
    fixes: Vec<Fix>,
    skips: Skips,
    lines: u64,
    /// Seconds added to the time of day (86 400 per rollover).
    day_offset_s: f64,
}

/// Half a day: a time going back by more than this is the next UTC day.
const ROLLOVER_S: f64 = 43_200.0;

impl Parser {
    fn line(&mut self, l: &[u8]) {
        match l.first() {
            None => {}
            Some(b'B') => self.b_record(l),
            Some(b'I') => self.i_record(l),
            Some(b'H') => self.h_record(l),
            Some(b'A'..=b'L') => {}
            Some(_) => self.skips.garbage_lines += 1,
        }
    }

    fn h_record(&mut self, l: &[u8]) {
        if let Some(rest) = l.get(2..).filter(|_| l.len() >= 5) {
            if rest.starts_with(b"DTE") {
                // HFDTEDDMMYY or HFDTEDATE:DDMMYY[,NN]
                let v = &rest[3..];
                let v = match v.iter().position(|&b| b == b':') {
                    Some(i) => &v[i + 1..],
                    None => v,
                };
                if let (Some(d), Some(m), Some(y)) = (num(v, 0, 2), num(v, 2, 4), num(v, 4, 6))
                    && (1..=31).contains(&d)
                    && (1..=12).contains(&m)
                {
                    // Two-digit years: 80..99 are 19xx (IGC began in the 1990s).
                    let y = if y >= 80 { 1900 + y } else { 2000 + y };
                    self.date = Some((y as u16, m as u8, d as u8));
                }
            } else if rest.starts_with(b"GTY") {
                let v = &rest[3..];
                let v = match v.iter().position(|&b| b == b':') {
                    Some(i) => &v[i + 1..],
                    None => v,
                };
                let s = String::from_utf8_lossy(v).trim().to_string();
                if !s.is_empty() {
                    self.glider_type = Some(s);
                }
            }
        }
    }

    /// `I NN (SS FF CCC)×NN`, columns 1-based inclusive.
    fn i_record(&mut self, l: &[u8]) {
        let Some(n) = num(l, 1, 3) else {
            self.skips.bad_extension_records += 1;
            return;
        };
        let n = n as usize;
        if l.len() < 3 + 7 * n {
            self.skips.bad_extension_records += 1;
            return;
        }
        let mut ext = Vec::with_capacity(n);
        for i in 0..n {
            let o = 3 + 7 * i;
            let (Some(s), Some(f)) = (num(l, o, o + 2), num(l, o + 2, o + 4)) else {
                self.skips.bad_extension_records += 1;
                return;
            };
            let code = [l[o + 4], l[o + 5], l[o + 6]];
            // Extensions follow the 35 bytes of the fixed B record.
            if s < 36 || f < s || !code.iter().all(u8::is_ascii_alphanumeric) {
                self.skips.bad_extension_records += 1;
                return;
            }
            ext.push(Extension {
                code,
                start: s as usize - 1,
                end: f as usize,
            });
        }
        self.extensions = ext;
    }

    fn b_record(&mut self, l: &[u8]) {
        let Some(fix) = self.parse_b(l) else {
            self.skips.malformed_fixes += 1;
            return;
        };
        if l[24] == b'V' {
            self.skips.invalid_fixes += 1;
            return;
        }
        let mut fix = fix;
        fix.time_s += self.day_offset_s;
        if let Some(last) = self.fixes.last().map(|f| f.time_s) {
            if fix.time_s == last {
                self.skips.duplicate_fixes += 1;
                return;
            }
            if fix.time_s < last {
                if last - fix.time_s >= ROLLOVER_S {
                    self.day_offset_s += 86_400.0;
                    fix.time_s += 86_400.0;
                } else {
                    self.skips.time_backwards += 1;
                    return;
                }
            }
        }
        self.fixes.push(fix);
    }

    /// The fields of a B record (its validity byte checked for `A`/`V` only), or
    /// `None` if any is malformed.
    fn parse_b(&self, l: &[u8]) -> Option<Fix> {
        if l.len() < 35 {
            return None;
        }
        let (hh, mm, ss) = (num(l, 1, 3)?, num(l, 3, 5)?, num(l, 5, 7)?);
        if hh > 23 || mm > 59 || ss > 59 {
            return None;
        }
        let lat_d = num(l, 7, 9)? as f64;
        let lat_m = num(l, 9, 14)? as f64 / 1000.0;
        let lon_d = num(l, 15, 18)? as f64;
        let lon_m = num(l, 18, 23)? as f64 / 1000.0;
        if lat_m >= 60.0 || lon_m >= 60.0 {
            return None;
        }
        let lat = lat_d + lat_m / 60.0;
        let lon = lon_d + lon_m / 60.0;
        let lat = match l[14] {
            b'N' => lat,
            b'S' => -lat,
            _ => return None,
        };
        let lon = match l[23] {
            b'E' => lon,
            b'W' => -lon,
            _ => return None,
        };
        if lat.abs() > 90.0 || lon.abs() > 180.0 || !matches!(l[24], b'A' | b'V') {
            return None;
        }
        let pressure_alt_m = signed(l, 25, 30)? as f64;
        let gnss_alt_m = signed(l, 30, 35)? as f64;
        let mut fix = Fix {
            time_s: (hh * 3600 + mm * 60 + ss) as f64,
            lat_deg: lat,
            lon_deg: lon,
            pressure_alt_m,
            gnss_alt_m,
            tas_mps: None,
            te_vario_mps: None,
            engine_noise: None,
        };
        for e in &self.extensions {
            let Some(v) = signed(l, e.start, e.end) else {
                continue; // a missing or garbled extension is just absent
            };
            // Digits beyond three are decimals (LXNAV: TAS 5 digits = km/h × 100,
            // VAT 5 digits = cm/s), checked against the data.
            let width = (e.end - e.start) as i32;
            let scale = 10f64.powi(-(width - 3).max(0));
            match &e.code {
                b"TAS" => fix.tas_mps = Some(v as f64 * scale / 3.6),
                b"VAT" => fix.te_vario_mps = Some(v as f64 * scale),
                b"ENL" => fix.engine_noise = Some(v as f64 * scale),
                _ => {}
            }
        }
        Some(fix)
    }
}

/// The unsigned decimal number in `l[a..b]` (all digits), or `None`.
fn num(l: &[u8], a: usize, b: usize) -> Option<u64> {
    let s = l.get(a..b)?;
    if s.is_empty() || s.len() > 18 || !s.iter().all(u8::is_ascii_digit) {
        return None;
    }
    Some(s.iter().fold(0u64, |acc, d| acc * 10 + u64::from(d - b'0')))
}

/// A decimal number in `l[a..b]` with an optional leading `-`, or `None`.
fn signed(l: &[u8], a: usize, b: usize) -> Option<i64> {
    let s = l.get(a..b)?;
    if s.len() > 18 {
        return None;
    }
    match s.first() {
        Some(b'-') => num(l, a + 1, b).map(|v| -(v as i64)),
        _ => num(l, a, b).map(|v| v as i64),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "AXXX001\nHFDTE020911\nHFGTYGLIDERTYPE:LS-8\n\
        I023638FXA3942TAS\n";

    fn flight(body: &str) -> Result<Flight, IgcError> {
        parse(format!("{HEAD}{body}").as_bytes(), &Limits::default())
    }

    #[test]
    fn a_b_record_reads_to_its_values() {
        let f = flight("B1016435346296N02025184EA00122001220071234\n").unwrap();
        assert_eq!(f.date, Some((2011, 9, 2)));
        assert_eq!(f.glider_type.as_deref(), Some("LS-8"));
        let x = f.fixes[0];
        assert_eq!(x.time_s, 10.0 * 3600.0 + 16.0 * 60.0 + 43.0);
        assert!((x.lat_deg - (53.0 + 46.296 / 60.0)).abs() < 1e-12);
        assert!((x.lon_deg - (20.0 + 25.184 / 60.0)).abs() < 1e-12);
        assert_eq!(x.pressure_alt_m, 122.0);
        // TAS 4 digits: km/h × 10.
        assert!((x.tas_mps.unwrap() - 123.4 / 3.6).abs() < 1e-12);
        assert_eq!(x.te_vario_mps, None);
    }

    #[test]
    fn south_west_and_negative_altitudes() {
        let f = flight("B0000003600027S14620712WA-0012-0005007123\n").unwrap();
        let x = f.fixes[0];
        assert!(x.lat_deg < -36.0 && x.lon_deg < -146.0);
        assert_eq!((x.pressure_alt_m, x.gnss_alt_m), (-12.0, -5.0));
    }

    #[test]
    fn skips_are_counted_by_reason() {
        let body = "B1000005346296N02025184EA0012200122007123\n\
                    B1000005346296N02025184EA0012200122007123\n\
                    B0959595346296N02025184EA0012200122007123\n\
                    B1000015346296N02025184EV0012200122007123\n\
                    B10000253462\n\
                    B1000035366296N02025184EA0012200122007123\n\
                    \u{1}garbage\n\
                    B1000045346296N02025184EA0012200122007123\n";
        let f = flight(body).unwrap();
        assert_eq!(f.fixes.len(), 2);
        let s = f.skips;
        assert_eq!(s.duplicate_fixes, 1);
        assert_eq!(s.time_backwards, 1);
        assert_eq!(s.invalid_fixes, 1);
        assert_eq!(s.malformed_fixes, 2, "short line and minutes ≥ 60");
        assert_eq!(s.garbage_lines, 1);
    }

    #[test]
    fn the_midnight_rollover_continues_the_day() {
        let f = flight(
            "B2359595346296N02025184EA0012200122007123\n\
             B0000045346296N02025184EA0012200122007123\n",
        )
        .unwrap();
        assert_eq!(f.fixes[1].time_s - f.fixes[0].time_s, 5.0);
        assert_eq!(f.fixes[1].time_s, 86_404.0);
    }

    #[test]
    fn a_bad_i_record_drops_the_extensions_not_the_fixes() {
        let f = parse(
            "I02363\nB1000005346296N02025184EA0012200122007123\n".as_bytes(),
            &Limits::default(),
        )
        .unwrap();
        assert_eq!(f.skips.bad_extension_records, 1);
        assert_eq!(f.fixes.len(), 1);
        assert_eq!(f.fixes[0].tas_mps, None);
    }

    #[test]
    fn limits_are_named_errors_or_counted() {
        let big = "L".repeat(5000);
        let f = flight(&format!(
            "{big}\nB1000005346296N02025184EA0012200122007123\n"
        ))
        .unwrap();
        assert_eq!(f.skips.long_lines, 1);
        let tiny = Limits {
            max_bytes: 100,
            ..Limits::default()
        };
        let e = parse(format!("{HEAD}{big}").as_bytes(), &tiny).unwrap_err();
        assert!(matches!(e, IgcError::TooLarge { limit_bytes: 100 }), "{e}");
        let e = flight("").unwrap_err();
        assert!(e.to_string().contains("no valid fix"), "{e}");
    }
}
