//! The one statistics module: every mean, spread and percentile the project reports
//! (run summaries, campaign tables, benchmarks, latency figures) is computed here.
//!
//! Non-finite values are dropped before anything is computed, so one NaN never turns
//! a figure into NaN. Percentiles are by **nearest rank**: the `p`-th percentile of `n`
//! sorted values is the value of rank `⌈p/100 · n⌉` (at least 1), always one of the
//! values, never an interpolation; the median is the 50th percentile, so of an even
//! count it is the lower of the two middle values.

/// The finite values of `values`, sorted ascending.
pub fn sorted_finite(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The `p`-th percentile (0..=100, clamped) of values already sorted ascending, by
/// nearest rank; `None` if empty.
pub fn percentile_sorted(sorted: &[f64], p: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let n = sorted.len();
    let rank = ((p.clamp(0.0, 100.0) / 100.0) * n as f64).ceil() as usize;
    Some(sorted[rank.clamp(1, n) - 1])
}

/// The `p`-th percentile (0..=100) of the finite `values`, by nearest rank; `None` if
/// there are none.
pub fn percentile(values: &[f64], p: f64) -> Option<f64> {
    percentile_sorted(&sorted_finite(values.iter().copied()), p)
}

/// The median (nearest-rank 50th percentile) of the finite `values`.
pub fn median(values: &[f64]) -> Option<f64> {
    percentile(values, 50.0)
}

/// Mean and population standard deviation (divisor `n`) of the finite `values`, and
/// their count; `None`s if there are none.
pub fn mean_std(values: &[f64]) -> (Option<f64>, Option<f64>, u64) {
    let (mut n, mut sum) = (0u64, 0.0);
    for v in values.iter().filter(|v| v.is_finite()) {
        n += 1;
        sum += v;
    }
    if n == 0 {
        return (None, None, 0);
    }
    let mean = sum / n as f64;
    let var = values
        .iter()
        .filter(|v| v.is_finite())
        .map(|v| (v - mean).powi(2))
        .sum::<f64>()
        / n as f64;
    (finite(mean), finite(var.sqrt()), n)
}

/// Mean, standard deviation and root mean square of the finite `values` from one pass
/// over the values and their squares (`σ² = E[x²] − E[x]²`, clamped at 0: the form for
/// a signed residual whose RMS is wanted too), and their count.
pub fn mean_std_rms(values: &[f64]) -> (Option<f64>, Option<f64>, Option<f64>, u64) {
    let mut acc = MeanStdRms::default();
    for v in values {
        acc.push(*v);
    }
    acc.get()
}

/// [`mean_std_rms`] as a running accumulator: the count, the sum and the sum of
/// squares of the finite values pushed (O(1) memory, for a figure of every tick).
#[derive(Debug, Clone, Copy)]
pub struct MeanStdRms {
    n: u64,
    sum: f64,
    sum_sq: f64,
}

impl Default for MeanStdRms {
    fn default() -> Self {
        // -0.0, the identity of addition (as `Iterator::sum` of f64 starts).
        Self {
            n: 0,
            sum: -0.0,
            sum_sq: -0.0,
        }
    }
}

impl MeanStdRms {
    /// Adds a value; a non-finite one is dropped.
    pub fn push(&mut self, x: f64) {
        if x.is_finite() {
            self.n += 1;
            self.sum += x;
            self.sum_sq += x * x;
        }
    }

    /// Mean, standard deviation, root mean square and count of the values so far.
    pub fn get(&self) -> (Option<f64>, Option<f64>, Option<f64>, u64) {
        if self.n == 0 {
            return (None, None, None, 0);
        }
        let mean = self.sum / self.n as f64;
        let ms = self.sum_sq / self.n as f64;
        let var = (ms - mean * mean).max(0.0);
        (finite(mean), finite(var.sqrt()), finite(ms.sqrt()), self.n)
    }
}

/// Values collected for nearest-rank percentiles in bounded memory: exact (every value
/// kept) up to a cap of finite values ([`Percentiles::EXACT_CAP`] by default), then a
/// fixed log-linear histogram (≈ 106 KiB) whose percentiles are within
/// [`Percentiles::RELATIVE_ERROR`] of the exact ones (the minimum and the maximum stay
/// exact). So a figure of a long flight costs a fixed amount, not 8 B per value.
#[derive(Debug, Clone)]
pub struct Percentiles {
    cap: usize,
    exact: Vec<f64>,
    /// `Some` once more than `EXACT_CAP` finite values came: counts per bin.
    hist: Option<Vec<u64>>,
    /// Finite values pushed.
    count: u64,
    min: f64,
    max: f64,
}

/// Sub-bins per octave of the histogram: 2^6.
const SUB_BITS: u32 = 6;
/// Octaves covered: magnitudes 2^-40 (≈ 9e-13) up to 2^64 (≈ 1.8e19); smaller ones
/// count as 0, larger ones in the top bin (the max is exact).
const MIN_EXP: i32 = -40;
const OCTAVES: i32 = 104;
/// Bins per sign.
const BINS: usize = (OCTAVES as usize) << SUB_BITS;

impl Percentiles {
    /// Finite values kept exactly before the histogram takes over, by default (2^16:
    /// 512 KiB).
    pub const EXACT_CAP: usize = 1 << 16;
    /// Bound on the relative error of a percentile from the histogram: half a bin,
    /// 2^-(SUB_BITS+1) ≈ 0.8 % (for magnitudes between 2^-40 and 2^64).
    pub const RELATIVE_ERROR: f64 = 1.0 / (1u64 << (SUB_BITS + 1)) as f64;

    /// An empty collection, exact up to [`Self::EXACT_CAP`] values.
    pub fn new() -> Self {
        Self::with_exact_cap(Self::EXACT_CAP)
    }

    /// An empty collection, exact up to `cap` values.
    pub fn with_exact_cap(cap: usize) -> Self {
        Self {
            cap,
            exact: Vec::new(),
            hist: None,
            count: 0,
            min: 0.0,
            max: 0.0,
        }
    }

    /// Adds a value; a non-finite one is dropped (as [`sorted_finite`] does).
    pub fn push(&mut self, x: f64) {
        if !x.is_finite() {
            return;
        }
        if self.count == 0 || x < self.min {
            self.min = x;
        }
        if self.count == 0 || x > self.max {
            self.max = x;
        }
        self.count += 1;
        match &mut self.hist {
            Some(h) => h[bin_of(x)] += 1,
            None if self.exact.len() < self.cap => self.exact.push(x),
            None => {
                let mut h = vec![0u64; 2 * BINS + 1];
                for v in self.exact.drain(..) {
                    h[bin_of(v)] += 1;
                }
                h[bin_of(x)] += 1;
                self.exact = Vec::new();
                self.hist = Some(h);
            }
        }
    }

    /// The number of finite values pushed.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Whether the percentiles are exact (no more values came than the cap).
    pub fn is_exact(&self) -> bool {
        self.hist.is_none()
    }

    /// The nearest-rank percentiles `ps` (each 0..=100, clamped); `None`s if empty.
    /// Exact while [`Self::is_exact`], else each the midpoint of the bin holding the
    /// rank, clamped to the exact min and max (p = 0 and 100 are the min and the max).
    pub fn percentiles(&self, ps: &[f64]) -> Vec<Option<f64>> {
        let Some(h) = &self.hist else {
            let sorted = sorted_finite(self.exact.iter().copied());
            return ps.iter().map(|p| percentile_sorted(&sorted, *p)).collect();
        };
        ps.iter()
            .map(|p| {
                let n = self.count;
                let rank = (((p.clamp(0.0, 100.0) / 100.0) * n as f64).ceil() as u64).clamp(1, n);
                if rank == n {
                    return Some(self.max);
                }
                if rank == 1 {
                    return Some(self.min);
                }
                let mut seen = 0u64;
                let bin = h
                    .iter()
                    .position(|c| {
                        seen += c;
                        seen >= rank
                    })
                    .unwrap_or(h.len() - 1);
                Some(bin_mid(bin).clamp(self.min, self.max))
            })
            .collect()
    }

    /// One nearest-rank percentile (see [`Self::percentiles`]).
    pub fn percentile(&self, p: f64) -> Option<f64> {
        self.percentiles(&[p])[0]
    }

    /// Every finite value pushed, in order, while [`Self::is_exact`]; `None` after.
    pub fn exact_values(&self) -> Option<&[f64]> {
        self.hist.is_none().then_some(self.exact.as_slice())
    }
}

/// Mean, population standard deviation and nearest-rank percentiles of a stream of
/// values in bounded memory. While [`Percentiles::is_exact`] (up to
/// [`Percentiles::EXACT_CAP`] finite values) every figure is exactly that of
/// [`mean_std`] and [`percentile`] over the values; after, the mean is the running
/// sum's, σ comes from running sums shifted by the first value (so a large common
/// offset costs no precision), and the percentiles from the histogram.
#[derive(Debug, Clone, Default)]
pub struct StreamStats {
    values: Percentiles,
    sum: f64,
    shift: f64,
    sum_d: f64,
    sum_d2: f64,
}

impl StreamStats {
    /// Adds a value; a non-finite one is dropped.
    pub fn push(&mut self, x: f64) {
        if !x.is_finite() {
            return;
        }
        if self.values.count() == 0 {
            self.shift = x;
        }
        self.values.push(x);
        self.sum += x;
        let d = x - self.shift;
        self.sum_d += d;
        self.sum_d2 += d * d;
    }

    /// Mean, population standard deviation and count (as [`mean_std`]).
    pub fn mean_std(&self) -> (Option<f64>, Option<f64>, u64) {
        if let Some(v) = self.values.exact_values() {
            return mean_std(v);
        }
        let n = self.values.count() as f64;
        let var = ((self.sum_d2 - self.sum_d * self.sum_d / n) / n).max(0.0);
        (
            finite(self.sum / n),
            finite(var.sqrt()),
            self.values.count(),
        )
    }

    /// The nearest-rank `p`-th percentile (see [`Percentiles::percentile`]).
    pub fn percentile(&self, p: f64) -> Option<f64> {
        self.values.percentile(p)
    }
}

/// The histogram bin of a finite `x`: negative magnitudes mirrored below the zero bin
/// at `BINS`, positive ones above it, both ascending in value.
fn bin_of(x: f64) -> usize {
    let a = x.abs();
    let bits = a.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i32 - 1023;
    if a == 0.0 || exp < MIN_EXP {
        return BINS;
    }
    let sub = ((bits >> (52 - SUB_BITS)) & ((1 << SUB_BITS) - 1)) as usize;
    let k = ((((exp - MIN_EXP).min(OCTAVES - 1)) as usize) << SUB_BITS) + sub;
    let k = if exp - MIN_EXP >= OCTAVES {
        BINS - 1
    } else {
        k
    };
    if x > 0.0 { BINS + 1 + k } else { BINS - 1 - k }
}

/// The midpoint of a bin of [`bin_of`].
fn bin_mid(bin: usize) -> f64 {
    if bin == BINS {
        return 0.0;
    }
    let (k, sign) = if bin > BINS {
        (bin - BINS - 1, 1.0)
    } else {
        (BINS - 1 - bin, -1.0)
    };
    let exp = (k >> SUB_BITS) as i32 + MIN_EXP;
    let sub = (k & ((1 << SUB_BITS) - 1)) as f64;
    let step = 1.0 / (1u64 << SUB_BITS) as f64;
    sign * 2f64.powi(exp) * (1.0 + (sub + 0.5) * step)
}

impl Default for Percentiles {
    fn default() -> Self {
        Self::new()
    }
}

/// `Some(v)` if `v` is finite.
pub fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), Some(50.0));
        assert_eq!(percentile(&v, 95.0), Some(95.0));
        assert_eq!(percentile(&v, 99.0), Some(99.0));
        assert_eq!(percentile(&v, 100.0), Some(100.0));
        assert_eq!(percentile(&v, 0.0), Some(1.0));
        assert_eq!(percentile(&v, 250.0), Some(100.0));
        assert_eq!(percentile(&[], 50.0), None);
        assert_eq!(percentile(&[f64::NAN, 3.0, f64::INFINITY], 50.0), Some(3.0));
    }

    #[test]
    fn the_median_of_an_even_count_is_the_lower_middle() {
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.0));
        assert_eq!(median(&[5.0, 1.0, 3.0]), Some(3.0));
        // Unsorted input, one value: itself.
        assert_eq!(median(&[7.5]), Some(7.5));
    }

    #[test]
    fn mean_std_and_rms_of_a_residual() {
        let (m, s, r, n) = mean_std_rms(&[3.0, -3.0, 3.0, -3.0, f64::NAN]);
        assert_eq!((m, s, r, n), (Some(0.0), Some(3.0), Some(3.0), 4));
        assert_eq!(mean_std_rms(&[]), (None, None, None, 0));
    }

    #[test]
    fn mean_and_population_std() {
        let (m, s, n) = mean_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0, f64::NAN]);
        assert_eq!((m, s, n), (Some(5.0), Some(2.0), 8));
        assert_eq!(mean_std(&[]), (None, None, 0));
    }

    #[test]
    fn stream_stats_equal_the_slice_figures_below_the_cap_and_stay_close_above() {
        let v: Vec<f64> = (0..5_000)
            .map(|i| 1e4 + ((i * 7919) % 10_007) as f64 * 0.37)
            .collect();
        let mut s = StreamStats::default();
        for x in &v {
            s.push(*x);
        }
        s.push(f64::INFINITY);
        assert_eq!(s.mean_std(), mean_std(&v));
        assert_eq!(s.percentile(95.0), percentile(&v, 95.0));
        // Past the cap (100 000 values > 2^16): the set repeated 20 times has the set's
        // mean and σ.
        let mut big = StreamStats::default();
        for _ in 0..20 {
            for x in &v {
                big.push(*x);
            }
        }
        assert!(!big.values.is_exact());
        let (m, sd, n) = mean_std(&v);
        let (bm, bsd, bn) = big.mean_std();
        assert_eq!(bn, 20 * n);
        assert!((bm.unwrap() - m.unwrap()).abs() < 1e-9 * m.unwrap());
        assert!((bsd.unwrap() - sd.unwrap()).abs() < 1e-9 * sd.unwrap());
        let p = percentile(&v, 95.0).unwrap();
        assert!((big.percentile(95.0).unwrap() - p).abs() <= Percentiles::RELATIVE_ERROR * p);
    }

    #[test]
    fn bounded_percentiles_are_exact_below_the_cap() {
        let mut p = Percentiles::new();
        let v: Vec<f64> = (0..10_000)
            .map(|i| ((i * 7919) % 10_007) as f64 * 0.37 - 900.0)
            .collect();
        for x in &v {
            p.push(*x);
        }
        p.push(f64::NAN);
        assert!(p.is_exact());
        assert_eq!(p.count(), 10_000);
        for q in [0.0, 1.0, 50.0, 95.0, 99.0, 100.0] {
            assert_eq!(p.percentile(q), percentile(&v, q), "p{q}");
        }
        assert_eq!(Percentiles::new().percentile(50.0), None);
    }

    #[test]
    fn bounded_percentiles_past_the_cap_are_within_the_stated_error() {
        let n = 3 * 4096 + 17;
        let mut p = Percentiles::with_exact_cap(4096);
        // Positive and negative values over nine decades, a zero, an out-of-range huge one.
        let mut v: Vec<f64> = (0..n)
            .map(|i| {
                let u = ((i as u64 * 2_654_435_761) % 1_000_003) as f64 / 1_000_003.0;
                let m = 10f64.powf(-3.0 + 9.0 * u);
                if i % 3 == 0 { -m } else { m }
            })
            .collect();
        v.push(0.0);
        v.push(1e300);
        for x in &v {
            p.push(*x);
        }
        assert!(!p.is_exact());
        assert_eq!(p.count(), v.len() as u64);
        for q in [0.0, 0.1, 10.0, 33.0, 34.0, 50.0, 95.0, 99.0, 99.99, 100.0] {
            let exact = percentile(&v, q).unwrap();
            let got = p.percentile(q).unwrap();
            assert!(
                (got - exact).abs() <= Percentiles::RELATIVE_ERROR * exact.abs() * 1.0001,
                "p{q}: {got} vs exact {exact}"
            );
        }
        assert_eq!(p.percentile(100.0), Some(1e300));
    }
}
