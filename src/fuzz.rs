//! The fuzz harness of every parser: each is fed generated inputs (random bytes, token
//! soups of its format, and valid seeds mutated by bit flips, truncation, splices,
//! repeated and dropped lines and numeric extremes such as 1e308, NaN, -0 and huge
//! counts) and must never panic, must allocate within a bound, must name the problem
//! in a short error, and what it accepts must hold its own invariants.
//!
//! `UPDRAFT_FUZZ_CASES` sets the cases per parser (default 2 000, the CI run);
//! `UPDRAFT_FUZZ_SEED` the generator's seed (default 1). Each case's input depends only
//! on the seed, the parser and the case number, so a failure (its input is also saved
//! under `target/fuzz-failures/`) is reproduced by its number. `scripts/fuzz.sh` runs
//! 10⁶ cases per parser and prints the counts and times.
//!
//! The harness lives in the binary's tests because several parsers (the `model allen`
//! CSV, the `log` commands' summary and info) are the binary's own.

use std::cell::Cell;
use std::io::Cursor;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Once;
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

// ---------------------------------------------------------------------------------
// Allocation accounting: the test binary's allocator counts each thread's live bytes
// and their peak, so a case that allocates without bound is caught. A single request
// beyond HARD_LIMIT_BYTES is refused (the process then aborts with the case named),
// since such a request would otherwise be the machine's problem, not the test's.

/// One allocation request beyond this aborts the fuzz run, naming the parser and case.
const HARD_LIMIT_BYTES: usize = 1 << 30;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static CASE: Cell<u64> = const { Cell::new(0) };
    static TARGET: Cell<&'static str> = const { Cell::new("") };
}

struct Counting;

fn account(delta: isize) {
    // `try_with`: the thread's locals may be gone while it exits.
    let _ = LIVE.try_with(|l| {
        let v = l.get() + delta;
        l.set(v);
        let _ = PEAK.try_with(|p| {
            if v > p.get() {
                p.set(v)
            }
        });
    });
}

fn too_large(size: usize) -> bool {
    if size <= HARD_LIMIT_BYTES || !ARMED.try_with(Cell::get).unwrap_or(false) {
        return false;
    }
    // No allocation here: the message is assembled on the stack.
    let mut buf = [0u8; 160];
    let mut n = 0;
    let mut put = |s: &[u8]| {
        for &b in s {
            if n < buf.len() {
                buf[n] = b;
                n += 1;
            }
        }
    };
    put(b"fuzz: an allocation of ");
    let (d, i) = digits(size as u64);
    put(&d[i..]);
    put(b" bytes by parser ");
    put(TARGET.try_with(Cell::get).unwrap_or("?").as_bytes());
    put(b", case ");
    let (d, i) = digits(CASE.try_with(Cell::get).unwrap_or(0));
    put(&d[i..]);
    put(b"\n");
    // SAFETY: writes `n` initialised bytes of `buf` to stderr.
    unsafe { libc::write(2, buf.as_ptr().cast(), n) };
    true
}

/// The decimal digits of `v`, at the end of the array (leading bytes unused).
fn digits(mut v: u64) -> ([u8; 20], usize) {
    let mut out = [0u8; 20];
    let mut i = 20;
    loop {
        i -= 1;
        out[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 || i == 0 {
            break;
        }
    }
    (out, i)
}

// SAFETY: forwards to the system allocator unchanged; the bookkeeping only touches
// const-initialised thread locals (no allocation, no destructor).
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        if too_large(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's layout, as GlobalAlloc requires.
        let p = unsafe { std::alloc::System.alloc(layout) };
        if !p.is_null() {
            account(layout.size() as isize);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: `ptr` came from `alloc` with this layout.
        unsafe { std::alloc::System.dealloc(ptr, layout) };
        account(-(layout.size() as isize));
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new: usize) -> *mut u8 {
        if too_large(new) {
            return std::ptr::null_mut();
        }
        // SAFETY: as `alloc` and `dealloc`.
        let p = unsafe { std::alloc::System.realloc(ptr, layout, new) };
        if !p.is_null() {
            account(new as isize - layout.size() as isize);
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

// ---------------------------------------------------------------------------------
// Panics: caught per case, their message and place kept for the report.

thread_local! {
    static QUIET: Cell<bool> = const { Cell::new(false) };
    static LAST_PANIC: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

fn install_panic_hook() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if QUIET.with(Cell::get) {
                let msg = info
                    .payload()
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| info.payload().downcast_ref::<String>().cloned())
                    .unwrap_or_default();
                let at = info.location().map(|l| l.to_string()).unwrap_or_default();
                LAST_PANIC.with(|p| *p.borrow_mut() = Some(format!("{msg} at {at}")));
            } else {
                default(info);
            }
        }));
    });
}

// ---------------------------------------------------------------------------------
// The generator.

/// Cases per parser: `UPDRAFT_FUZZ_CASES` (default 2 000).
fn cases() -> u64 {
    std::env::var("UPDRAFT_FUZZ_CASES")
        .ok()
        .and_then(|v| v.trim().replace('_', "").parse().ok())
        .unwrap_or(2_000)
}

fn base_seed() -> u64 {
    std::env::var("UPDRAFT_FUZZ_SEED")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(1)
}

/// Numbers a text parser should survive, as text.
const TEXT_EXTREMES: &[&str] = &[
    "1e308",
    "-1e308",
    "1e309",
    "1.7976931348623157e308",
    "5e-324",
    "1e-320",
    "NaN",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "+inf",
    "-0",
    "-0.0",
    "0",
    "0.0",
    "-1",
    "1",
    "2147483647",
    "4294967295",
    "4294967296",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551615",
    "18446744073709551616",
    "99999999999999999999999999999",
    "1_000",
    "0x7fffffff",
    "1e",
    ".",
    "",
    "\"\"",
    "true",
    "\"x\"",
];

/// Integers a binary parser should survive, little-endian at any offset.
const BIN_EXTREMES: &[u64] = &[
    0,
    1,
    0x7f,
    0x80,
    0xff,
    0xffff,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
    0x1_0000_0000,
    0x7fff_ffff_ffff_ffff,
    u64::MAX,
    1 << 40,
    1 << 20,
];

/// A parser's check: runs it on an input; `Err` is a violated property.
type Check = Box<dyn Fn(&[u8], &mut Pcg64Mcg) -> Result<(), String>>;

/// A parser under test.
struct Target {
    name: &'static str,
    /// Valid inputs the mutations start from.
    seeds: Vec<Vec<u8>>,
    /// Tokens of the format (keys, punctuation, magic bytes) for the token soups and
    /// insertions.
    dict: Vec<Vec<u8>>,
    /// Text format: numeric tokens are replaced by extremes, lines repeated or dropped.
    text: bool,
    /// Extra bytes a case may allocate per input byte, beyond a fixed 64 MiB.
    alloc_per_byte: usize,
    /// Runs the parser on an input; `Err` is a violated property.
    check: Check,
}

/// The largest generated input, bytes.
const MAX_INPUT: usize = 1 << 20;

fn random_bytes(rng: &mut Pcg64Mcg, max: usize) -> Vec<u8> {
    let n = rng.random_range(0..=max);
    (0..n).map(|_| rng.random::<u8>()).collect()
}

fn generate(t: &Target, rng: &mut Pcg64Mcg) -> Vec<u8> {
    let mode = rng.random_range(0..20u32);
    let mut v = match mode {
        0 => {
            let max = if rng.random_bool(0.1) { 65_536 } else { 512 };
            random_bytes(rng, max)
        }
        1 | 2 => {
            let mut v = Vec::new();
            for _ in 0..rng.random_range(1..80) {
                match rng.random_range(0..4u32) {
                    0 if t.text => v.extend_from_slice(
                        TEXT_EXTREMES[rng.random_range(0..TEXT_EXTREMES.len())].as_bytes(),
                    ),
                    0 | 1 if !t.dict.is_empty() => {
                        v.extend_from_slice(&t.dict[rng.random_range(0..t.dict.len())])
                    }
                    _ if t.text => {
                        const CHARS: &[u8] = b" \n=,.[]\"#:-+0123456789eaz\t\r{}";
                        v.push(CHARS[rng.random_range(0..CHARS.len())])
                    }
                    _ => v.extend(random_bytes(rng, 8)),
                }
            }
            v
        }
        _ => {
            let mut v = t.seeds[rng.random_range(0..t.seeds.len())].clone();
            for _ in 0..rng.random_range(1..=8u32) {
                mutate(t, &mut v, rng);
            }
            v
        }
    };
    v.truncate(MAX_INPUT);
    v
}

fn mutate(t: &Target, v: &mut Vec<u8>, rng: &mut Pcg64Mcg) {
    let pos = |rng: &mut Pcg64Mcg, v: &Vec<u8>| rng.random_range(0..=v.len());
    match rng.random_range(0..13u32) {
        0 | 1 if !v.is_empty() => {
            let i = rng.random_range(0..v.len());
            v[i] ^= 1 << rng.random_range(0..8);
        }
        2 if !v.is_empty() => {
            let i = rng.random_range(0..v.len());
            v[i] = [0u8, 0xff, 0x7f, 0x80, b'\n', b'"', b'\\', b',', b'='][rng.random_range(0..9)];
        }
        3 => {
            let i = pos(rng, v);
            let n = rng.random_range(0..=64.min(v.len() - i));
            v.drain(i..i + n);
        }
        4 => {
            let i = pos(rng, v);
            let ins = if !t.dict.is_empty() && rng.random_bool(0.6) {
                t.dict[rng.random_range(0..t.dict.len())].clone()
            } else {
                random_bytes(rng, 16)
            };
            v.splice(i..i, ins);
        }
        5 => {
            // Repeat a range, sometimes many times (huge counts of records or lines).
            let i = pos(rng, v);
            let n = rng.random_range(0..=256.min(v.len() - i));
            let piece = v[i..i + n].to_vec();
            let reps = if rng.random_bool(0.1) {
                rng.random_range(2..2000)
            } else {
                1
            };
            let at = pos(rng, v);
            for _ in 0..reps {
                if v.len() + piece.len() > MAX_INPUT {
                    break;
                }
                v.splice(at..at, piece.iter().copied());
            }
        }
        6 => {
            let i = pos(rng, v);
            v.truncate(i);
        }
        7 => {
            // Splice: this input's prefix, another seed's suffix.
            let other = &t.seeds[rng.random_range(0..t.seeds.len())];
            let i = pos(rng, v);
            let j = rng.random_range(0..=other.len());
            v.truncate(i);
            v.extend_from_slice(&other[j..]);
        }
        8 | 9 if t.text => replace_number(v, rng),
        8 | 9 if v.len() >= 8 => {
            let x = BIN_EXTREMES[rng.random_range(0..BIN_EXTREMES.len())];
            let w = [1usize, 2, 4, 8][rng.random_range(0..4)];
            let i = rng.random_range(0..=v.len() - w);
            v[i..i + w].copy_from_slice(&x.to_le_bytes()[..w]);
        }
        10 | 11 if t.text => line_edit(v, rng),
        _ => {
            let i = pos(rng, v);
            v.splice(i..i, random_bytes(rng, 4));
        }
    }
}

/// Replaces the number at or after a random place with an extreme.
fn replace_number(v: &mut Vec<u8>, rng: &mut Pcg64Mcg) {
    if v.is_empty() {
        return;
    }
    let from = rng.random_range(0..v.len());
    let is_num = |b: u8| b.is_ascii_digit() || b == b'.' || b == b'-' || b == b'e' || b == b'+';
    let Some(start) = (from..v.len()).find(|&i| v[i].is_ascii_digit()) else {
        return;
    };
    let start = (0..start)
        .rev()
        .take_while(|&i| is_num(v[i]))
        .last()
        .unwrap_or(start);
    let end = (start..v.len()).find(|&i| !is_num(v[i])).unwrap_or(v.len());
    let x = TEXT_EXTREMES[rng.random_range(0..TEXT_EXTREMES.len())];
    v.splice(start..end, x.bytes());
}

/// Drops, repeats or swaps whole lines.
fn line_edit(v: &mut Vec<u8>, rng: &mut Pcg64Mcg) {
    let mut lines: Vec<Vec<u8>> = v.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
    if lines.is_empty() {
        return;
    }
    let i = rng.random_range(0..lines.len());
    match rng.random_range(0..3u32) {
        0 => {
            lines.remove(i);
        }
        1 => {
            let l = lines[i].clone();
            let reps = if rng.random_bool(0.05) {
                rng.random_range(2..5000)
            } else {
                1
            };
            let total: usize = lines.iter().map(|l| l.len() + 1).sum();
            let reps = reps.min((MAX_INPUT.saturating_sub(total)) / (l.len() + 1));
            for _ in 0..reps {
                lines.insert(i, l.clone());
            }
        }
        _ => {
            let j = rng.random_range(0..lines.len());
            lines.swap(i, j);
        }
    }
    *v = lines.join(&b'\n');
}

/// The figures of one parser's fuzz run.
struct Report {
    cases: u64,
    accepted: u64,
    failures: Vec<String>,
    seconds: f64,
    peak_alloc: usize,
}

/// Runs `t` on its seeds and `n` generated cases.
fn run(t: &Target, n: u64) -> Report {
    install_panic_hook();
    let seed = base_seed();
    let name_hash = t.name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x1000_0000_01b3)
    });
    let started = Instant::now();
    let mut report = Report {
        cases: 0,
        accepted: 0,
        failures: Vec::new(),
        seconds: 0.0,
        peak_alloc: 0,
    };
    TARGET.with(|c| c.set(t.name));
    // Every seed first (they must pass), then the generated cases.
    let total = t.seeds.len() as u64 + n;
    for case in 0..total {
        let mut rng =
            Pcg64Mcg::seed_from_u64(seed ^ name_hash ^ case.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let input = match t.seeds.get(case as usize) {
            Some(s) => s.clone(),
            None => generate(t, &mut rng),
        };
        CASE.with(|c| c.set(case));
        let base = LIVE.with(Cell::get);
        PEAK.with(|p| p.set(base));
        ARMED.with(|a| a.set(true));
        QUIET.with(|q| q.set(true));
        let outcome = catch_unwind(AssertUnwindSafe(|| (t.check)(&input, &mut rng)));
        QUIET.with(|q| q.set(false));
        ARMED.with(|a| a.set(false));
        let peak = (PEAK.with(Cell::get) - base).max(0) as usize;
        report.peak_alloc = report.peak_alloc.max(peak);
        report.cases += 1;
        let limit = (64 << 20) + t.alloc_per_byte * input.len();
        let failure = match outcome {
            Ok(Ok(())) if peak > limit => Some(format!(
                "allocated {} MiB for a {}-byte input (bound {} MiB)",
                peak >> 20,
                input.len(),
                limit >> 20
            )),
            Ok(Ok(())) => None,
            Ok(Err(e)) => Some(e),
            Err(_) => Some(format!(
                "panicked: {}",
                LAST_PANIC
                    .with(|p| p.borrow_mut().take())
                    .unwrap_or_default()
            )),
        };
        match failure {
            Some(f) => {
                let file = save_failure(t.name, case, &input);
                if report.failures.len() < 20 {
                    report
                        .failures
                        .push(format!("case {case} ({}): {f}", file.display()));
                }
            }
            None => report.accepted += 1,
        }
        if report.cases.is_multiple_of(100_000) {
            println!(
                "fuzz {} progress: {} cases, {} failures, {:.0} s",
                t.name,
                report.cases,
                report.cases - report.accepted,
                started.elapsed().as_secs_f64()
            );
        }
    }
    report.seconds = started.elapsed().as_secs_f64();
    report
}

fn save_failure(name: &str, case: u64, input: &[u8]) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/fuzz-failures");
    let _ = std::fs::create_dir_all(&dir);
    let file = dir.join(format!("{name}-{}-{case}.bin", base_seed()));
    let _ = std::fs::write(&file, input);
    file
}

/// Fuzzes `t` and fails with every property violated (up to 20), printing the figures.
fn fuzz(t: Target) {
    let n = cases();
    let r = run(&t, n);
    println!(
        "fuzz {}: {} cases ({} seeds) in {:.1} s ({:.0} per s), {} failures, peak allocation {:.1} MiB",
        t.name,
        r.cases,
        t.seeds.len(),
        r.seconds,
        r.cases as f64 / r.seconds.max(1e-9),
        r.cases - r.accepted,
        r.peak_alloc as f64 / (1 << 20) as f64
    );
    assert!(
        r.failures.is_empty(),
        "fuzz {}: {} of {} cases failed:\n{}",
        t.name,
        r.cases - r.accepted,
        r.cases,
        r.failures.join("\n")
    );
}

/// An error message must name the problem: not empty, not a wall of text (an error
/// that echoes its input is no help and unbounded), no Rust debug formatting.
fn named(what: &str, e: impl std::fmt::Display) -> Result<(), String> {
    let s = e.to_string();
    if s.trim().is_empty() {
        return Err(format!("{what}: empty error message"));
    }
    if s.len() > 4096 {
        return Err(format!(
            "{what}: error message of {} bytes: {}…",
            s.len(),
            s.chars().take(100).collect::<String>()
        ));
    }
    Ok(())
}

fn file(rel: &str) -> Vec<u8> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn words(s: &str) -> Vec<Vec<u8>> {
    s.split_whitespace()
        .map(|w| w.as_bytes().to_vec())
        .collect()
}

// ---------------------------------------------------------------------------------
// The parsers.

mod targets {
    use super::*;
    use updraft_interfaces::Scenario;

    /// Every scenario seed: the embedded ones, the default's full TOML, the test data.
    pub fn scenario_seeds() -> Vec<Vec<u8>> {
        let mut v: Vec<Vec<u8>> = updraft_interfaces::embedded::EMBEDDED
            .iter()
            .map(|e| e.toml.as_bytes().to_vec())
            .collect();
        v.push(Scenario::default_toml().into_bytes());
        for f in ["auto", "gaussian", "pf-2000", "realistic", "weak-wide"] {
            v.push(file(&format!("tests/data/behaviour/{f}.toml")));
        }
        v
    }

    /// Section and key names of the scenario, for the token soups.
    fn scenario_dict() -> Vec<Vec<u8>> {
        let mut d = Vec::new();
        for line in Scenario::default_toml().lines() {
            let line = line.trim();
            if line.starts_with('[') {
                d.push(format!("\n{line}\n").into_bytes());
            } else if let Some((k, _)) = line.split_once('=') {
                d.push(format!("\n{}= ", k.trim()).into_bytes());
            }
        }
        d.extend(words(
            "= [ ] [[ ]] { } \" ' , \n # \"\"\" ''' true false inf nan",
        ));
        d
    }

    pub fn scenario_toml() -> Target {
        Target {
            name: "scenario-toml",
            seeds: scenario_seeds(),
            dict: scenario_dict(),
            text: true,
            alloc_per_byte: 64,
            check: Box::new(|input, _| {
                // The file path's reading: bounded, UTF-8 checked.
                let text = match updraft_interfaces::files::read_to_string_limited(
                    Cursor::new(input),
                    updraft_interfaces::files::MAX_TEXT_INPUT_BYTES,
                    "scenario",
                ) {
                    Ok(t) => t,
                    Err(e) => return named("reading", e),
                };
                match Scenario::from_toml(&text) {
                    Err(e) => named("from_toml", e),
                    Ok(s) => {
                        // What is accepted is valid and round-trips through its TOML.
                        s.validate()
                            .map_err(|e| format!("accepted but invalid: {e}"))?;
                        let again = Scenario::from_toml(&s.to_toml())
                            .map_err(|e| format!("accepted, but its own TOML is refused: {e}"))?;
                        if again.to_toml() != s.to_toml() {
                            return Err("accepted, but its TOML does not round-trip".into());
                        }
                        Ok(())
                    }
                }
            }),
        }
    }

    /// `--set KEY=VALUE` overrides on the default scenario.
    pub fn scenario_override() -> Target {
        let mut seeds = Vec::new();
        let mut section = String::new();
        for line in Scenario::default_toml().lines() {
            let line = line.trim();
            if let Some(s) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                section = s.trim_matches(['[', ']']).to_string();
            } else if let Some((k, v)) = line.split_once('=') {
                let key = if section.is_empty() {
                    k.trim().to_string()
                } else {
                    format!("{section}.{}", k.trim())
                };
                seeds.push(format!("{key}={}", v.trim()).into_bytes());
            }
        }
        let dict = seeds
            .iter()
            .filter_map(|s| s.split(|&b| b == b'=').next().map(<[u8]>::to_vec))
            .collect();
        let base = Scenario::default();
        Target {
            name: "scenario-override",
            seeds,
            dict,
            text: true,
            alloc_per_byte: 64,
            check: Box::new(move |input, _| {
                let Ok(text) = std::str::from_utf8(input) else {
                    return Ok(());
                };
                let (k, v) = text.split_once('=').unwrap_or((text, ""));
                match base.with_override(k, v) {
                    Err(e) => named("with_override", e),
                    Ok(s) => s
                        .validate()
                        .map_err(|e| format!("override {k}={v} accepted but invalid: {e}")),
                }
            }),
        }
    }

    pub fn allen_csv() -> Target {
        use updraft_models::updraft::UpdraftModel;
        let reference = file("models/tests/data/allen2006.csv");
        let short: Vec<u8> = reference
            .split(|&b| b == b'\n')
            .take(6)
            .collect::<Vec<_>>()
            .join(&b'\n');
        Target {
            name: "allen-csv",
            seeds: vec![
                reference,
                short,
                b"zi_m,wstar_mps,h_m,r_m\n1400,2.5,300,20\n".to_vec(),
                b"r_m,h_m,extra,wstar_mps,zi_m,n_thermals,area_m2\n5,100,x,1.0,800,2,1e6\n"
                    .to_vec(),
            ],
            dict: words("zi_m wstar_mps h_m r_m n_thermals area_m2 w_mps r2_m , \n \r\n \u{feff}"),
            text: true,
            alloc_per_byte: 64,
            check: Box::new(|input, rng| {
                let model = UpdraftModel::ALL[rng.random_range(0..UpdraftModel::ALL.len())];
                let mut out = Vec::new();
                match crate::model_cmd::allen_csv(model, Cursor::new(input), &mut out) {
                    Err(e) => named("allen_csv", e),
                    Ok(()) => {
                        // Every output row's model columns are finite numbers.
                        let text = String::from_utf8(out).map_err(|_| "output not UTF-8")?;
                        for (i, line) in text.lines().enumerate().skip(1) {
                            let cells: Vec<&str> = line.split(',').collect();
                            let tail = &cells[cells.len().saturating_sub(6)..];
                            if tail
                                .iter()
                                .take(5)
                                .any(|c| !c.parse::<f64>().is_ok_and(f64::is_finite))
                            {
                                return Err(format!(
                                    "{model:?}: output line {} not finite: {line}",
                                    i + 1
                                ));
                            }
                        }
                        Ok(())
                    }
                }
            }),
        }
    }

    pub fn runs_csv() -> Target {
        Target {
            name: "campaign-runs-csv",
            seeds: vec![
                file("tests/data/behaviour/campaign-10x120s.csv"),
                file("tests/data/fuzz/shard1-runs.csv"),
                file("tests/data/fuzz/shard2-runs.csv"),
            ],
            dict: updraft_campaign::io::runs_csv_header()
                .into_iter()
                .map(|h| format!("{h},").into_bytes())
                .chain(words(
                    "pf apf rpf rapf ekf centroid peak ardusoar duration-reached , \n \" 1 0",
                ))
                .collect(),
            text: true,
            alloc_per_byte: 64,
            check: Box::new(|input, _| {
                let Ok(text) = std::str::from_utf8(input) else {
                    return Ok(());
                };
                match updraft_campaign::io::parse_runs_csv(text, Path::new("runs.csv")) {
                    Err(e) => named("parse_runs_csv", e),
                    Ok(_) => Ok(()),
                }
            }),
        }
    }

    /// A campaign's two shard directories (campaign.json, runs.csv) read and merged: the
    /// input is the four files joined by a NUL byte.
    pub fn campaign_merge() -> Target {
        let join = |parts: [&str; 4]| -> Vec<u8> {
            parts
                .iter()
                .map(|p| file(&format!("tests/data/fuzz/{p}")))
                .collect::<Vec<_>>()
                .join(&0u8)
        };
        Target {
            name: "campaign-merge",
            seeds: vec![
                join([
                    "shard1-campaign.json",
                    "shard1-runs.csv",
                    "shard2-campaign.json",
                    "shard2-runs.csv",
                ]),
                join([
                    "shard2-campaign.json",
                    "shard2-runs.csv",
                    "shard1-campaign.json",
                    "shard1-runs.csv",
                ]),
            ],
            dict: words(
                "\"shard\" \"runs\" \"estimators\" \"vary_key\" \"vary_values\" \"duration_s\" \"seed\" \"particles\" : [ ] { } , null \x00 rapf peak",
            ),
            text: true,
            alloc_per_byte: 64,
            check: Box::new(|input, _| {
                let parts: Vec<&[u8]> = input.split(|&b| b == 0).collect();
                let mut shards = Vec::new();
                for (i, pair) in parts.chunks(2).enumerate() {
                    let (Ok(json), Ok(csv)) = (
                        std::str::from_utf8(pair[0]),
                        std::str::from_utf8(pair.get(1).copied().unwrap_or_default()),
                    ) else {
                        return Ok(());
                    };
                    let path = PathBuf::from(format!("shard{i}/runs.csv"));
                    let info = match updraft_campaign::io::parse_campaign_json(json, &path) {
                        Ok(info) => info,
                        Err(e) => return named("campaign.json", e),
                    };
                    let rows = match updraft_campaign::io::parse_runs_csv(csv, &path) {
                        Ok(r) => r.into_iter().map(|(_, r)| r).collect(),
                        Err(e) => return named("runs.csv", e),
                    };
                    shards.push((path, updraft_campaign::Campaign { info, rows }));
                }
                match updraft_campaign::merge(shards) {
                    Err(e) => named("merge", e),
                    Ok(c) => {
                        // A merged campaign is complete: no shard left, every row its own.
                        if c.info.shard.is_some() {
                            return Err("merged campaign still names a shard".into());
                        }
                        Ok(())
                    }
                }
            }),
        }
    }

    pub fn reference_csv() -> Target {
        Target {
            name: "replay-reference-csv",
            seeds: vec![
                b"utc_s,lat_deg,lon_deg,drift_north_mps,drift_east_mps\n\
                  40000.5,53.77,20.41,0.5,-1.25\n40012,53.7702,20.4105,0.5,-1.25\n"
                    .to_vec(),
                b" utc_s , lat_deg,lon_deg,drift_north_mps,drift_east_mps\r\n1,-89.9,179.9,0,0\r\n"
                    .to_vec(),
            ],
            dict: words("utc_s lat_deg lon_deg drift_north_mps drift_east_mps , \n 90 -180"),
            text: true,
            alloc_per_byte: 64,
            check: Box::new(|input, _| {
                match updraft_log_replay::score::read_reference(Cursor::new(input)) {
                    Err(e) => named("read_reference", e),
                    Ok(rows) => {
                        if rows.windows(2).any(|w| w[0].utc_s > w[1].utc_s) {
                            return Err("rows not sorted by time".into());
                        }
                        if rows.iter().any(|r| {
                            !r.utc_s.is_finite()
                                || r.lat_deg.abs() > 90.0
                                || r.lon_deg.abs() > 180.0
                        }) {
                            return Err("accepted a row out of range".into());
                        }
                        Ok(())
                    }
                }
            }),
        }
    }

    pub fn igc() -> Target {
        use updraft_log_replay::igc::{Limits, parse};
        Target {
            name: "igc",
            seeds: vec![
                file("tests/data/fuzz/olsztyn-head.igc"),
                file("tests/data/fuzz/new-zealand-head.igc"),
            ],
            dict: words(
                "\r\nB \r\nHFDTE \r\nI \r\nHFGTYGLIDERTYPE: \r\nL \r\nG A TAS VAT ENL N S E W 000000 235959 HFDTEDATE:",
            ),
            text: true,
            alloc_per_byte: 64,
            check: Box::new(|input, rng| {
                let limits = if rng.random_bool(0.2) {
                    Limits {
                        max_bytes: rng.random_range(0..4096),
                        max_line_bytes: rng.random_range(0..200),
                    }
                } else {
                    Limits::default()
                };
                match parse(Cursor::new(input), &limits) {
                    Err(e) => named("igc", e),
                    Ok(f) => {
                        if f.fixes.is_empty() {
                            return Err("a flight without fixes accepted".into());
                        }
                        if f.fixes
                            .windows(2)
                            .any(|w| w[0].time_s.total_cmp(&w[1].time_s).is_ge())
                        {
                            return Err("fix times not strictly increasing".into());
                        }
                        for x in &f.fixes {
                            let v = [
                                x.time_s,
                                x.lat_deg,
                                x.lon_deg,
                                x.pressure_alt_m,
                                x.gnss_alt_m,
                            ];
                            if v.iter().any(|v| !v.is_finite())
                                || x.lat_deg.abs() > 90.0
                                || x.lon_deg.abs() > 180.0
                                || [x.tas_mps, x.te_vario_mps, x.engine_noise]
                                    .iter()
                                    .flatten()
                                    .any(|v| !v.is_finite())
                            {
                                return Err(format!("accepted a fix out of range: {x:?}"));
                            }
                        }
                        Ok(())
                    }
                }
            }),
        }
    }

    /// MAVLink telemetry of the simulated autopilot (every message kind it sends).
    fn mavlink_seeds() -> Vec<Vec<u8>> {
        let run = updraft_flight_recorder::synthetic::synthetic_run(3.0, 5);
        let mut ap = updraft_mavlink_bridge::autopilot::SimAutopilot::new(
            &updraft_interfaces::Scenario::default().aircraft,
        );
        let mut seeds = Vec::new();
        for (i, t) in run.truths.iter().enumerate().step_by(25) {
            seeds.push(ap.telemetry(t.header.sim_time_ns, run.navs.get(i), run.airs.get(i)));
        }
        seeds.retain(|s| !s.is_empty());
        let all: Vec<u8> = seeds.concat();
        seeds.push(all);
        seeds
    }

    pub fn mavlink_frames() -> Target {
        use updraft_mavlink_bridge::frame::FrameParser;
        Target {
            name: "mavlink-frames",
            seeds: mavlink_seeds(),
            dict: vec![
                vec![0xFD],
                vec![0xFE],
                vec![0xFD, 0x09, 0x00, 0x00],
                vec![0xFE, 0x09],
                vec![0xFD, 0xFF, 0x01],
            ],
            text: false,
            alloc_per_byte: 64,
            check: Box::new(|input, rng| {
                // The stream's frames do not depend on how the bytes are split up.
                let mut whole = FrameParser::new();
                let mut a = Vec::new();
                whole.push(input, |f| a.push(f));
                let mut pieces = FrameParser::new();
                let mut b = Vec::new();
                let mut rest = input;
                while !rest.is_empty() {
                    let n = rng.random_range(1..=rest.len().min(300));
                    pieces.push(&rest[..n], |f| b.push(f));
                    rest = &rest[n..];
                }
                if a != b || whole.counts() != pieces.counts() {
                    return Err(format!(
                        "split input decodes differently: {} vs {} frames, {:?} vs {:?}",
                        a.len(),
                        b.len(),
                        whole.counts(),
                        pieces.counts()
                    ));
                }
                // As one datagram: frames found, the rest counted as garbage.
                let mut d = FrameParser::new();
                let mut c = Vec::new();
                d.push_datagram(input, |f| c.push(f));
                let k = d.counts();
                if k.frames != c.len() as u64 {
                    return Err(format!(
                        "datagram: {} frames counted, {} delivered",
                        k.frames,
                        c.len()
                    ));
                }
                Ok(())
            }),
        }
    }

    /// The bridge fed arbitrary bytes as telemetry: what it publishes is finite.
    pub fn mavlink_bridge() -> Target {
        use updraft_mavlink_bridge::bridge::{BridgeConfig, MavlinkBridge};
        let scenario = Scenario::default();
        Target {
            name: "mavlink-bridge",
            seeds: mavlink_seeds(),
            dict: vec![vec![0xFD], vec![0xFE]],
            text: false,
            alloc_per_byte: 64,
            check: Box::new(move |input, rng| {
                let mut bridge = MavlinkBridge::new(&scenario, BridgeConfig::default());
                let datagram = rng.random_bool(0.5);
                let mut t = 1_000_000u64;
                for chunk in input.chunks(rng.random_range(1..=512)) {
                    t += rng.random_range(0..50_000_000);
                    bridge.receive(t, chunk, datagram);
                    bridge.poll(t);
                    if let Some(tick) = bridge.take_live_tick() {
                        let out = bridge.sample(tick.tick);
                        let text = format!("{out:?}");
                        if text.contains("NaN") || text.contains("inf") {
                            return Err(format!("published a non-finite value: {text}"));
                        }
                    }
                }
                Ok(())
            }),
        }
    }

    /// Small recorded flights as MCAP: a synthetic run of 0.3 s as the recorder writes
    /// it (zstd chunks) and the same uncompressed in small chunks (the mutations reach
    /// the records inside them; foreign writers do this).
    fn mcap_seeds() -> Vec<Vec<u8>> {
        let mut run = updraft_flight_recorder::synthetic::synthetic_run(0.3, 3);
        let zstd = run.to_mcap_bytes();
        run.clouds.clear();
        let small = run.to_mcap_bytes();
        let opts = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(4096))
            .profile("");
        let mut w = opts.create(Cursor::new(Vec::new())).expect("in memory");
        for r in mcap::read::ChunkFlattener::new(&small).expect("a valid file") {
            if let mcap::records::Record::Metadata(m) = r.expect("a valid record") {
                w.write_metadata(&m).expect("in memory");
            }
        }
        for m in mcap::MessageStream::new(&small).expect("a valid file") {
            w.write(&m.expect("a valid message")).expect("in memory");
        }
        w.finish().expect("in memory");
        let plain = w.into_inner().into_inner();
        vec![zstd, plain]
    }

    pub fn mcap() -> Target {
        use updraft_flight_recorder::FlightLog;
        use updraft_flight_recorder::export::{ExportFormat, export_topic};
        let tmp = std::env::temp_dir().join(format!("updraft-fuzz-{}.mcap", std::process::id()));
        Target {
            name: "mcap",
            seeds: mcap_seeds(),
            dict: vec![
                mcap::MAGIC.to_vec(),
                b"thermal/estimate".to_vec(),
                b"plant/truth".to_vec(),
                b"json".to_vec(),
                b"jsonschema".to_vec(),
                vec![0x01],
                vec![0x05],
                vec![0x06],
                vec![0x0F],
            ],
            text: false,
            alloc_per_byte: 256,
            check: Box::new(move |input, rng| {
                // Through a file one case in eight (the reader's other source).
                let log = if rng.random_bool(0.125) {
                    std::fs::write(&tmp, input).map_err(|e| e.to_string())?;
                    FlightLog::open(&tmp)
                } else {
                    FlightLog::from_bytes(input)
                };
                let log = match log {
                    Ok(l) => l,
                    Err(e) => return named("open", e),
                };
                if let Err(e) = log.losses() {
                    named("losses", e)?;
                }
                if let Err(e) = log.scenario() {
                    named("scenario", e)?;
                }
                // One of the readers per case (each walks the file again).
                match rng.random_range(0..4u32) {
                    0 => {
                        let _ = crate::log_cmd::info_text(
                            &log,
                            Path::new("f.mcap"),
                            rng.random_bool(0.1),
                        );
                    }
                    1 => {
                        let s = crate::log_cmd::log_summary(&log);
                        let _ = s.summary.to_string();
                    }
                    2 => {
                        let _ = crate::log_cmd::undecodable(&log);
                    }
                    _ => {
                        let topics: Vec<String> =
                            log.channels().iter().map(|c| c.topic.clone()).collect();
                        let topic = match topics.len() {
                            0 => "plant/truth".to_string(),
                            n => topics[rng.random_range(0..n)].clone(),
                        };
                        let fmt = if rng.random_bool(0.5) {
                            ExportFormat::Csv
                        } else {
                            ExportFormat::Jsonl
                        };
                        if let Err(e) = export_topic(&log, &topic, fmt, &mut std::io::sink()) {
                            named("export", e)?;
                        }
                    }
                }
                Ok(())
            }),
        }
    }
}

macro_rules! fuzz_tests {
    ($($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                fuzz(targets::$name());
            }
        )*
    };
}

fuzz_tests!(
    scenario_toml,
    scenario_override,
    allen_csv,
    runs_csv,
    campaign_merge,
    reference_csv,
    igc,
    mavlink_frames,
    mavlink_bridge,
    mcap,
);

/// The generator and mutations are deterministic in the seed and the case, and the
/// harness catches what it is for: a panic, an unbounded allocation and a bad error.
mod harness {
    use super::*;

    fn toy(check: impl Fn(&[u8]) -> Result<(), String> + 'static) -> Target {
        Target {
            name: "toy",
            seeds: vec![b"a = 1\nb = 2.5\n".to_vec()],
            dict: words("x = y"),
            text: true,
            alloc_per_byte: 0,
            check: Box::new(move |i, _| check(i)),
        }
    }

    #[test]
    fn cases_are_reproducible() {
        let t = toy(|_| Ok(()));
        let a: Vec<Vec<u8>> = (0..200)
            .map(|i| generate(&t, &mut Pcg64Mcg::seed_from_u64(i)))
            .collect();
        let b: Vec<Vec<u8>> = (0..200)
            .map(|i| generate(&t, &mut Pcg64Mcg::seed_from_u64(i)))
            .collect();
        assert_eq!(a, b);
        // And varied: most are distinct, some keep the seed's first line, some are cut.
        let distinct: std::collections::BTreeSet<_> = a.iter().collect();
        assert!(distinct.len() > 150, "{} distinct of 200", distinct.len());
        assert!(a.iter().any(|v| v.starts_with(b"a = ")));
        assert!(a.iter().any(|v| {
            v.windows(3)
                .any(|w| w == b"NaN" || w == b"inf" || w == b"1e3")
        }));
    }

    #[test]
    fn catches_panics_allocations_and_empty_errors() {
        let r = run(
            &toy(|i| {
                if i.contains(&b'=') {
                    panic!("boom")
                } else {
                    Ok(())
                }
            }),
            100,
        );
        assert!(
            !r.failures.is_empty() && r.failures[0].contains("panicked: boom"),
            "{:?}",
            r.failures
        );
        let r = run(
            &toy(|_| {
                let v = vec![1u8; 80 << 20];
                std::hint::black_box(&v);
                Ok(())
            }),
            3,
        );
        assert!(
            r.failures.iter().any(|f| f.contains("allocated 80 MiB")),
            "{:?}",
            r.failures
        );
        let r = run(&toy(|_| named("toy", "")), 3);
        assert!(
            r.failures.iter().any(|f| f.contains("empty error")),
            "{:?}",
            r.failures
        );
    }
}

/// The fuzzer's findings, each as the smallest input that showed it.
mod regressions {
    use super::*;

    /// Bytes allocated at most by `f` on this thread.
    fn peak_alloc(f: impl FnOnce()) -> usize {
        let base = LIVE.with(Cell::get);
        PEAK.with(|p| p.set(base));
        f();
        (PEAK.with(Cell::get) - base).max(0) as usize
    }

    /// An MCAP file: magic, header, one metadata record whose name declares 1.6 GB in a
    /// 13-byte body. The mcap parser reserved the declared length before reading it
    /// (a 1.6 GB allocation, up to 4 GiB: an abort); now it is a named error.
    #[test]
    fn mcap_record_with_a_lying_string_length() {
        let mut f = mcap::MAGIC.to_vec();
        // Header: profile "", library "".
        f.push(0x01);
        f.extend_from_slice(&8u64.to_le_bytes());
        f.extend_from_slice(&[0; 8]);
        // Metadata: name of 0x6365_735F bytes (1.67 GB), then 9 bytes.
        f.push(0x0C);
        f.extend_from_slice(&13u64.to_le_bytes());
        f.extend_from_slice(&0x6365_735Fu32.to_le_bytes());
        f.extend_from_slice(b"run\0\0\0\0\0\0");
        f.extend_from_slice(mcap::MAGIC);
        let mut result = None;
        let peak = peak_alloc(|| result = Some(updraft_flight_recorder::FlightLog::from_bytes(&f)));
        assert!(peak < 1 << 20, "allocated {peak} bytes");
        // The file opens (its damage is reported, not fatal) or is refused with a
        // message; either way the record is named as damaged.
        match result.expect("ran") {
            Ok(log) => {
                let w = log.warnings().join("; ");
                assert!(
                    w.contains("record 0x0c declares a field of 1667593055 bytes"),
                    "{w}"
                );
            }
            Err(e) => assert!(e.to_string().contains("record 0x0c"), "{e}"),
        }
    }

    /// A runs.csv field or header of 10 kB was quoted whole in the error (the 10⁶-case
    /// run: 87 of 10⁶ errors over 4 KiB, up to 26 kB); the message's lines are cut.
    #[test]
    fn runs_csv_errors_cut_a_huge_field() {
        let csv = String::from_utf8(file("tests/data/fuzz/shard1-runs.csv")).expect("UTF-8");
        let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
        let mut cells: Vec<String> = lines[1].split(',').map(str::to_string).collect();
        cells[18] = "7".repeat(10_000) + "x";
        lines[1] = cells.join(",");
        let bad_value = lines.join("\n");
        lines[0] = lines[0].replace("wrong_locks", &"w".repeat(10_000));
        let bad_header = lines.join("\n");
        for text in [bad_value, bad_header] {
            let e = updraft_campaign::io::parse_runs_csv(&text, Path::new("runs.csv"))
                .expect_err("bad")
                .to_string();
            assert!(e.len() < 600, "{} bytes: {e}", e.len());
            assert!(e.contains("line 2") && e.contains("(a line of 1"), "{e}");
        }
    }

    /// A `model allen` cell of 10 kB was quoted whole in the error (the 10⁶-case run: 10
    /// errors of 5–28 kB); the message's lines are cut.
    #[test]
    fn allen_csv_errors_cut_a_huge_cell() {
        let text = format!(
            "zi_m,wstar_mps,h_m,r_m\n1400,2.{},300,20\n",
            "5x".repeat(5000)
        );
        let e = crate::model_cmd::allen_csv(
            updraft_models::updraft::UpdraftModel::AllenReference,
            Cursor::new(text),
            std::io::sink(),
        )
        .expect_err("not a number")
        .to_string();
        assert!(e.len() < 400, "{} bytes: {e}", e.len());
        assert!(
            e.starts_with("line 2: wstar_mps = \"2.5x5x") && e.contains("(a line of 10"),
            "{e}"
        );
    }

    /// A campaign.json value of 5 kB was quoted whole in serde's error (the 10⁶-case
    /// run: 26 errors of 5–157 kB); the message's lines are cut.
    #[test]
    fn campaign_json_errors_cut_a_huge_value() {
        let json = String::from_utf8(file("tests/data/fuzz/shard1-campaign.json")).expect("UTF-8");
        let json = json.replace("\"rapf\"", &format!("\"rapf{}\"", "x".repeat(5000)));
        let e = updraft_campaign::io::parse_campaign_json(&json, Path::new("campaign.json"))
            .expect_err("unknown estimator")
            .to_string();
        assert!(
            e.len() < 600 && e.contains("unknown variant `rapfxxx"),
            "{} bytes: {e}",
            e.len()
        );
    }

    /// The bridge queued one empty live tick per tick skipped by an ATTITUDE far ahead
    /// in time (a clock jump): 1.9 GB at case 611 312 of the 10⁶-case run, which this
    /// replays; the queue is now capped at 4096 ticks.
    #[test]
    fn mavlink_clock_jump_queues_bounded_ticks() {
        let t = targets::mavlink_bridge();
        let case = 611_312u64;
        let h = t.name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x1000_0000_01b3)
        });
        let mut rng = Pcg64Mcg::seed_from_u64(1 ^ h ^ case.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let input = generate(&t, &mut rng);
        let mut result = None;
        let peak = peak_alloc(|| result = Some((t.check)(&input, &mut rng)));
        assert!(peak < 64 << 20, "allocated {} MiB", peak >> 20);
        assert_eq!(result.expect("ran"), Ok(()));
    }

    /// A shard `1/N` with a huge N (a damaged campaign.json) made `merge` list every
    /// missing shard by name (a 1.6 GB allocation for N = 10^8, unbounded beyond); the
    /// message now names the first 8 and counts the rest.
    #[test]
    fn merge_of_a_shard_of_a_huge_count() {
        let mut v: serde_json::Value =
            serde_json::from_slice(&file("tests/data/fuzz/shard1-campaign.json")).expect("JSON");
        v["shard"] = serde_json::json!([1, 1u64 << 40]);
        v["runs"] = serde_json::json!(u64::MAX);
        let info: updraft_campaign::io::CampaignInfo = serde_json::from_value(v).expect("valid");
        let csv = String::from_utf8(file("tests/data/fuzz/shard1-runs.csv")).expect("UTF-8");
        let rows = updraft_campaign::io::parse_runs_csv(&csv, Path::new("runs.csv"))
            .expect("valid")
            .into_iter()
            .map(|(_, r)| r)
            .collect();
        let part = updraft_campaign::Campaign { info, rows };
        let mut result = None;
        let peak =
            peak_alloc(|| result = Some(updraft_campaign::merge([(PathBuf::from("m1"), part)])));
        assert!(peak < 1 << 20, "allocated {peak} bytes");
        let e = result.expect("ran").expect_err("incomplete").to_string();
        assert!(
            e.contains("missing: 2/1099511627776, 3/1099511627776")
                && e.contains("and 1099511627767 more"),
            "{e}"
        );
    }

    /// The same through a metadata map whose byte length covers its key only: the
    /// parser reads the value's length past the map (the 10⁶-case run's case 93 362).
    #[test]
    fn mcap_metadata_map_shorter_than_its_strings() {
        let mut f = mcap::MAGIC.to_vec();
        f.push(0x01);
        f.extend_from_slice(&8u64.to_le_bytes());
        f.extend_from_slice(&[0; 8]);
        // Metadata: name "r"; map of 5 bytes: key "k"; then a value length of 1.85 GB.
        let mut body = Vec::new();
        body.extend_from_slice(&1u32.to_le_bytes());
        body.push(b'r');
        body.extend_from_slice(&5u32.to_le_bytes());
        body.extend_from_slice(&1u32.to_le_bytes());
        body.push(b'k');
        body.extend_from_slice(&0x6E65_7073u32.to_le_bytes());
        body.extend_from_slice(b"v");
        f.push(0x0C);
        f.extend_from_slice(&(body.len() as u64).to_le_bytes());
        f.extend_from_slice(&body);
        f.extend_from_slice(mcap::MAGIC);
        let mut result = None;
        let peak = peak_alloc(|| result = Some(updraft_flight_recorder::FlightLog::from_bytes(&f)));
        assert!(peak < 1 << 20, "allocated {peak} bytes");
        let text = match result.expect("ran") {
            Ok(log) => log.warnings().join("; "),
            Err(e) => e.to_string(),
        };
        assert!(
            text.contains("record 0x0c declares a field of 1852141683 bytes"),
            "{text}"
        );
    }

    /// A huge key or value in `--vary`/`--set` (or a TOML line) was echoed whole into
    /// the error (1 MiB of message); each line of the message is now cut at 240 bytes.
    #[test]
    fn scenario_errors_cut_a_quoted_huge_input() {
        let key = "clock.".repeat(100_000);
        let e = updraft_interfaces::Scenario::default()
            .with_override(&key, "1")
            .expect_err("unknown key")
            .to_string();
        assert!(e.len() < 400, "{} bytes", e.len());
        assert!(
            e.starts_with("scenario is not valid: unknown scenario key \"clock.clock."),
            "{e}"
        );
        assert!(e.ends_with("… (a line of 600023 bytes)"), "{e}");
        let value = "1.0\n".repeat(1000);
        let e = updraft_interfaces::Scenario::default()
            .with_override("filter.k1", &value)
            .expect_err("not a number")
            .to_string();
        assert!(
            e.len() < 1000 && e.ends_with("more lines)"),
            "{} bytes: {e}",
            e.len()
        );
        let toml = format!("seed = {}\n", "9".repeat(50_000));
        let e = updraft_interfaces::Scenario::from_toml(&toml)
            .expect_err("too large")
            .to_string();
        assert!(e.len() < 1000, "{} bytes: {e}", e.len());
        assert!(e.contains("line 1"), "{e}");
    }
}

/// The seeds reach the parsers' deep paths: the MAVLink seeds close live ticks of the
/// bridge, the MCAP seeds open with their messages, the scenario seeds are accepted.
mod seeds {
    use super::*;

    #[test]
    fn mavlink_seeds_close_live_ticks() {
        use updraft_mavlink_bridge::bridge::{BridgeConfig, MavlinkBridge};
        let all = targets::mavlink_frames().seeds.concat();
        let mut b = MavlinkBridge::new(
            &updraft_interfaces::Scenario::default(),
            BridgeConfig::default(),
        );
        b.receive(1_000_000, &all, false);
        let mut ticks = 0;
        while b.take_live_tick().is_some() {
            ticks += 1;
        }
        assert!(ticks >= 3, "{ticks} live ticks");
    }

    #[test]
    fn mcap_seeds_hold_the_run() {
        for s in targets::mcap().seeds {
            let log = updraft_flight_recorder::FlightLog::from_bytes(&s).expect("a valid log");
            assert!(log.warnings().is_empty(), "{:?}", log.warnings());
            assert!(
                log.topic_count("plant/truth") >= 15 && log.topic_count("thermal/estimate") >= 1
            );
            assert!(log.scenario().is_ok());
        }
    }
}
