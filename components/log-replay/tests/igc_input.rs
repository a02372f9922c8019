//! The IGC parser on real, random and mutated files: never a panic, bounded reading,
//! and what it accepts is always a valid, time-ordered flight.

use proptest::prelude::*;
use updraft_log_replay::igc::{Flight, IgcError, Limits, parse, read_file};

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/igc")
        .join(name)
}

fn real(name: &str) -> Vec<u8> {
    std::fs::read(data(name)).expect("test data present")
}

/// What every accepted flight satisfies.
fn check_flight(f: &Flight) {
    for w in f.fixes.windows(2) {
        assert!(w[1].time_s > w[0].time_s, "time not increasing");
    }
    for x in &f.fixes {
        assert!(x.lat_deg.abs() <= 90.0 && x.lon_deg.abs() <= 180.0);
        assert!(x.time_s >= 0.0 && x.time_s.is_finite());
        assert!(x.pressure_alt_m.is_finite() && x.gnss_alt_m.is_finite());
    }
    assert!(f.fixes.len() as u64 + f.skips.total() <= f.lines);
}

#[test]
fn the_real_flights_parse_completely() {
    let f = parse(real("olsztyn.igc").as_slice(), &Limits::default()).unwrap();
    check_flight(&f);
    assert_eq!(f.fixes.len(), 2469);
    assert_eq!(f.skips.total(), 0, "{:?}", f.skips);
    assert_eq!(f.date, Some((2011, 9, 2)));
    assert!(f.has_extension("TAS") && f.has_extension("VAT"));
    // B1016435346296N02025184EA00122001220070190000000000338000080200
    let x = f.fixes[0];
    assert_eq!(x.time_s, 36_000.0 + 16.0 * 60.0 + 43.0);
    assert_eq!((x.pressure_alt_m, x.gnss_alt_m), (122.0, 122.0));
    assert_eq!(x.tas_mps, Some(0.0));
    // VAT at columns 55-59: 00008 cm/s.
    assert!((x.te_vario_mps.unwrap() - 0.08).abs() < 1e-12);
    // The NZ flight crosses midnight UTC: the day goes on.
    let nz = read_file(&data("new_zealand.igc"), &Limits::default()).unwrap();
    check_flight(&nz);
    assert_eq!(nz.fixes.len(), 5367);
    let (first, last) = (nz.fixes[0].time_s, nz.fixes.last().unwrap().time_s);
    assert_eq!(first, 23.0 * 3600.0 + 48.0 * 60.0 + 8.0);
    assert_eq!(last, 86_400.0 + 4.0 * 3600.0 + 8.0 * 60.0 + 30.0);
}

#[test]
fn a_1_gib_file_is_refused_without_being_read() {
    let dir = std::env::temp_dir().join(format!("updraft-igc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("huge.igc");
    let f = std::fs::File::create(&path).unwrap();
    f.set_len(1 << 30).unwrap(); // sparse: no disk used
    let e = read_file(&path, &Limits::default()).unwrap_err();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(matches!(e, IgcError::TooLarge { .. }), "{e}");
    // A stream that does not say its size is cut at the limit.
    let endless = std::io::repeat(b'B').take(1 << 30);
    let small = Limits {
        max_bytes: 4 << 20,
        ..Limits::default()
    };
    let e = parse(endless, &small).unwrap_err();
    assert!(e.to_string().contains("larger than 4194304 bytes"), "{e}");
}

use std::io::Read;

/// A mutation of a file's lines.
#[derive(Debug, Clone)]
enum Mutation {
    FlipByte(usize, u8),
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    Truncate(usize),
    InsertGarbage(usize, Vec<u8>),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::FlipByte(i, b)),
        any::<usize>().prop_map(Mutation::DeleteLine),
        any::<usize>().prop_map(Mutation::DuplicateLine),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        any::<usize>().prop_map(Mutation::Truncate),
        (
            any::<usize>(),
            proptest::collection::vec(any::<u8>(), 0..200)
        )
            .prop_map(|(i, g)| Mutation::InsertGarbage(i, g)),
    ]
}

fn apply(base: &[u8], muts: &[Mutation]) -> Vec<u8> {
    let mut lines: Vec<Vec<u8>> = base.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
    for m in muts {
        let n = lines.len().max(1);
        match m {
            Mutation::FlipByte(i, b) => {
                let l = &mut lines[i % n];
                if !l.is_empty() {
                    let k = (i / n) % l.len();
                    l[k] = *b;
                }
            }
            Mutation::DeleteLine(i) if lines.len() > 1 => {
                lines.remove(i % n);
            }
            Mutation::DuplicateLine(i) => {
                let l = lines[i % n].clone();
                lines.insert(i % n, l);
            }
            Mutation::SwapLines(a, b) => lines.swap(a % n, b % n),
            Mutation::Truncate(i) => lines.truncate(1 + i % n),
            Mutation::InsertGarbage(i, g) => lines.insert(i % n, g.clone()),
            _ => {}
        }
    }
    lines.join(&b'\n')
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        if let Ok(f) = parse(bytes.as_slice(), &Limits::default()) {
            check_flight(&f);
        }
    }

    #[test]
    fn random_b_records_never_panic(lines in proptest::collection::vec(
        proptest::collection::vec(prop_oneof![Just(b'B'), Just(b'N'), Just(b'S'), Just(b'E'),
            Just(b'W'), Just(b'A'), Just(b'V'), Just(b'-'), 48u8..58], 0..80), 0..200)) {
        let mut text = b"I023638FXA3942TAS\n".to_vec();
        for l in &lines {
            text.push(b'B');
            text.extend_from_slice(l);
            text.push(b'\n');
        }
        if let Ok(f) = parse(text.as_slice(), &Limits::default()) {
            check_flight(&f);
        }
    }

    #[test]
    fn a_mutated_real_file_gives_a_valid_flight_or_a_named_error(
        muts in proptest::collection::vec(mutation(), 1..12)
    ) {
        let base = real("olsztyn.igc");
        let text = apply(&base, &muts);
        match parse(text.as_slice(), &Limits::default()) {
            Ok(f) => {
                check_flight(&f);
                // Every fix accepted is a B line of the mutated text.
                let b_lines = text.split(|&b| b == b'\n').filter(|l| l.first() == Some(&b'B')).count();
                prop_assert!(f.fixes.len() <= b_lines);
            }
            Err(e) => prop_assert!(matches!(e, IgcError::NoFixes { .. }), "{e}"),
        }
    }
}
