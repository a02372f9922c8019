//! The observation model of Allen's reference function for a whole particle set at
//! once: the filter's hot loop (one evaluation per particle per update).
//!
//! [`fast_batch`] is the fast path: the same algebra as the exact `f64` reference,
//! [`crate::observation::reference_w_grad`] +
//! [`crate::observation::particle_observation`] (value, analytic gradient, `h`),
//! restructured for speed:
//!
//! - **Single precision inside.** The particle columns and the outputs are `f64`; the
//!   kernel converts each particle's offsets from the aircraft (`dx`, `dy`, taken in
//!   `f64`), `zi` and `w*` to `f32` and evaluates in `f32`: eight lanes per AVX2 vector
//!   instead of four, and single-precision divisions and square roots are several
//!   times cheaper. Measured against the exact `f64` one-particle path (test
//!   `batch_matches_exact_observation_and_paths_agree`): the predicted Ėa within
//!   2.9e-5 of `m g wc + 1 W` (≈ 2e-3 W in a 3 m/s core, three orders below the noise
//!   floor `K2` = 2 W), `r2` within 9.3e-7 relative, `wc` within 1.7e-5 relative
//!   (absolute below 0.1 m/s).
//! - **The bell from a table.** `g(a) = 1 / (1 + (k1 a)^k2)` per shape row, with
//!   `a = |ρ + k3|` (the bell is `g(|ρ + k3|) + k4 ρ`; `g` is smooth for `a ≥ 0`, the
//!   kink of `|·|` is handled exactly by the sign), is a piecewise cubic Hermite
//!   interpolant on [`NODES`] uniform intervals over `a ∈ [0, A_MAX]`, with the value
//!   and derivative of the analytic form at the nodes ([`BellTable`], built once per
//!   process, coefficients stored in `f32`). Measured against the exact form (test
//!   `table_matches_exact_bell`): `|Δg| ≤ 4.4e-7`, `|Δg'| ≤ 7.7e-6` (`max |g'|` = 6.6),
//!   the coefficients' rounding to `f32` (the interpolant itself is within 3.2e-9).
//!   The derivative is the interpolant's own (`dg/da` of the cubic).
//! - **The ring's `sin(πρ)`, `cos(πρ)`** by Taylor polynomials about `ρ = 1.5` (the
//!   ring lives on `1 < ρ < 2`; truncation < 1e-8), computed for every particle and
//!   selected, like every other piece: the loop has no data-dependent branch.
//! - **`∛ζ = ∛h · zi^(−1/3)`**: `∛h` once per update, `zi^(−1/3)` by a
//!   division-free Newton iteration ([`inv_cbrt`]).
//! - **Vectorised**: the loop bodies are branch-free straight-line IEEE arithmetic in
//!   pure `f32` loops (a loop mixing `f64` and `f32` is vectorised at the `f64`
//!   width), so the compiler vectorises them; on x86-64 the same bodies are compiled
//!   for AVX-512 (16 lanes) or AVX2 (8 lanes), chosen at run time, and the table
//!   lookups are vector gathers. IEEE operations are exactly rounded and no fused
//!   multiply-add is used (Rust never contracts), so every path gives bit-identical
//!   results: determinism does not depend on the CPU.
//!
//! Domain (what the filter guarantees): `h > 0`, finite inputs, `zi ≥ 1 m` (the filter
//! floors it at 50 m); `w*` clamped to `[0, 100]` and `ζ` to 4, as in `updraft_models`.

use std::f32::consts::PI;
use std::sync::OnceLock;

use updraft_models::G_MPS2;
use updraft_models::updraft::{
    BELL_ZERO_RHO, MIN_OUTER_RADIUS_M, R1R2_BREAK_M, R1R2_INTERCEPT, R1R2_MAX, R1R2_SLOPE_PER_M,
    RBAR_SCALE, RBAR_ZETA_SLOPE, REFERENCE_SHAPE, RING_AMPLITUDE, RING_END_RHO, RING_ZETA_MAX,
    RING_ZETA_MIN, ROW_BOUNDS, SWD_ZETA_SLOPE, WBAR_ZETA_SLOPE, WSTAR_MAX_MPS, ZETA_MAX, ZI_MAX_M,
};

use crate::observation::Aircraft;

/// Intervals per shape row.
pub const NODES: usize = 1024;
/// The table covers `a = |ρ + k3| ∈ [0, A_MAX]`: for `ρ < BELL_ZERO_RHO` = 1.2, the
/// largest `k3` (0.7157) gives `a < 1.92`; beyond, the bell is switched off.
pub const A_MAX: f64 = 2.0;
const STEP: f64 = A_MAX / NODES as f64;
const INV_STEP: f32 = (NODES as f64 / A_MAX) as f32;
/// Rows padded to 8 so that the flat index is masked, not bounds-checked.
const ROWS: usize = 8;
const LEN: usize = ROWS * NODES;

/// Cubic coefficients of `g` per interval and row (`g = c0 + t (c1 + t (c2 + t c3))`,
/// `t ∈ [0, 1)` the position in the interval), computed in `f64`, stored in `f32`.
pub struct BellTable {
    coef: Box<[[f32; 4]; LEN]>,
}

impl std::fmt::Debug for BellTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "BellTable({ROWS} rows × {NODES} intervals)")
    }
}

/// `g(a)` and `g'(a)` of row `row`, exactly (std `powf`).
pub fn exact_bell_g(row: usize, a: f64) -> (f64, f64) {
    let [k1, k2, _, _] = REFERENCE_SHAPE[row];
    let u = k1 * a;
    if u <= 0.0 {
        return (1.0, 0.0);
    }
    let p = u.powf(k2);
    let inv = 1.0 / (1.0 + p);
    // d/da (k1 a)^k2 = k2 k1 (k1 a)^(k2 − 1) = k2 p / a.
    (inv, -k2 * p / a * inv * inv)
}

impl BellTable {
    fn build() -> Self {
        let mut coef: Box<[[f32; 4]; LEN]> = vec![[0.0; 4]; LEN]
            .into_boxed_slice()
            .try_into()
            .expect("LEN entries");
        for row in 0..REFERENCE_SHAPE.len() {
            for j in 0..NODES {
                let (g0, d0) = exact_bell_g(row, j as f64 * STEP);
                let (g1, d1) = exact_bell_g(row, (j + 1) as f64 * STEP);
                let (d0, d1) = (d0 * STEP, d1 * STEP);
                coef[row * NODES + j] = [
                    g0 as f32,
                    d0 as f32,
                    (3.0 * (g1 - g0) - 2.0 * d0 - d1) as f32,
                    (2.0 * (g0 - g1) + d0 + d1) as f32,
                ];
            }
        }
        // Row 7 (padding) is never selected: `row_index` ≤ 6.
        BellTable { coef }
    }

    /// The process-wide table (built at the first call, ≈ 0.5 ms, 128 KiB).
    pub fn get() -> &'static BellTable {
        static TABLE: OnceLock<BellTable> = OnceLock::new();
        TABLE.get_or_init(BellTable::build)
    }

    /// `g(a)` and `g'(a)` of row `row` (< 7) from the table, as the kernel computes
    /// them; `a ≥ A_MAX` (or NaN) is clamped to the last interval (the caller
    /// discards it).
    #[inline(always)]
    pub fn eval(&self, row: usize, a: f64) -> (f64, f64) {
        let (i, t) = table_position(a as f32);
        let (g, d) = cubic(&self.coef[(row * NODES + i as usize) & (LEN - 1)], t);
        (f64::from(g), f64::from(d))
    }
}

/// Interval index and position in it of `a` (clamped to the table).
#[inline(always)]
fn table_position(a: f32) -> (u32, f32) {
    // `max` maps a NaN to 0, so `f` is finite and in [0, NODES − 0.5].
    let f = (a * INV_STEP).max(0.0).min(NODES as f32 - 0.5);
    // SAFETY: `f` is finite and within i32's range (above). The unchecked conversion
    // vectorises (`as` saturates and maps NaN, which needs scalar checks per lane).
    let i: i32 = unsafe { f.to_int_unchecked() };
    (i as u32, f - i as f32)
}

/// The cubic and its derivative in `a` at position `t` of an interval.
#[inline(always)]
fn cubic(c: &[f32; 4], t: f32) -> (f32, f32) {
    let g = c[0] + t * (c[1] + t * (c[2] + t * c[3]));
    let d = (c[1] + t * (2.0 * c[2] + t * (3.0 * c[3]))) * INV_STEP;
    (g, d)
}

/// `x^(−1/3)` for `x ∈ [1, 1e5]` (the clamped `zi`), to ≈ 1 ulp of `f32`: a guess
/// from the bits (≈ 4 % off), then three Newton steps `y ← y (4 − x y³) / 3` (no
/// division; the relative error goes `e → −2 e²`: 4e-2 → 3e-3 → 2e-5 → 1e-9).
#[inline(always)]
pub fn inv_cbrt(x: f32) -> f32 {
    // 4/3 · 0x3F800000 (the exponent bias), tuned down (Moroz et al.'s constant).
    let guess = 0x54A2_1D2A_u32.wrapping_sub(x.to_bits() / 3);
    let mut y = f32::from_bits(guess);
    let x3 = x * (1.0 / 3.0);
    for _ in 0..3 {
        let y3 = y * y * y;
        y *= 4.0 / 3.0 - x3 * y3;
    }
    y
}

/// `sin(πρ)` and `cos(πρ)` for `ρ ∈ [1, 2]` (ρ is clamped to it), by Taylor series of
/// `cos(πd)` and `sin(πd)`, `d = ρ − 1.5 ∈ [−½, ½]`: `sin(πρ) = −cos(πd)`,
/// `cos(πρ) = sin(πd)`. Truncation < 1e-8 (terms to x¹² and x¹³, |x| ≤ π/2).
#[inline(always)]
// max/min (not clamp): a NaN maps to the lower bound, never panics.
#[allow(clippy::manual_clamp)]
fn ring_sin_cos(rho: f32) -> (f32, f32) {
    let d = (rho - 1.5).max(-0.5).min(0.5);
    let x = PI * d;
    let x2 = x * x;
    // cos: Σ (−1)^k x^2k / (2k)!, k = 0..6; sin: x Σ (−1)^k x^2k / (2k+1)!, k = 0..6.
    const C: [f32; 7] = [
        1.0,
        -1.0 / 2.0,
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40_320.0,
        -1.0 / 3_628_800.0,
        1.0 / 479_001_600.0,
    ];
    const S: [f32; 7] = [
        1.0,
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5040.0,
        1.0 / 362_880.0,
        -1.0 / 39_916_800.0,
        1.0 / 6_227_020_800.0,
    ];
    let mut c = C[6];
    let mut s = S[6];
    for k in (0..6).rev() {
        c = C[k] + x2 * c;
        s = S[k] + x2 * s;
    }
    (-c, x * s)
}

/// Per-update constants of the kernel (the aircraft's, in `f32` where the kernel
/// uses them).
#[derive(Debug, Clone, Copy)]
struct Consts {
    x_m: f64,
    y_m: f64,
    h: f32,
    vx: f32,
    vy: f32,
    hdot: f32,
    mass: f32,
    cbrt_h: f32,
    inv3h: f32,
}

const ZI_MAX: f32 = ZI_MAX_M as f32;
const ZETA_MAX32: f32 = ZETA_MAX as f32;
const WSTAR_MAX: f32 = WSTAR_MAX_MPS as f32;
const MIN_R2: f32 = MIN_OUTER_RADIUS_M as f32;
const BELL_ZERO: f32 = BELL_ZERO_RHO as f32;
const G: f32 = G_MPS2 as f32;
// Allen's constants in single precision (each `as f32` of its `updraft_models`
// definition equals the `f32` literal the kernel had: checked by a test).
const RBAR_K: f32 = RBAR_SCALE as f32;
const RBAR_SLOPE: f32 = RBAR_ZETA_SLOPE as f32;
const WBAR_SLOPE: f32 = WBAR_ZETA_SLOPE as f32;
const S_SLOPE: f32 = R1R2_SLOPE_PER_M as f32;
const S_INTERCEPT: f32 = R1R2_INTERCEPT as f32;
const S_BREAK: f32 = R1R2_BREAK_M as f32;
const S_MAX: f32 = R1R2_MAX as f32;
const RING_MIN: f32 = RING_ZETA_MIN as f32;
const RING_MAX: f32 = RING_ZETA_MAX as f32;
const SWD_SLOPE: f32 = SWD_ZETA_SLOPE as f32;
const RING_K: f32 = RING_AMPLITUDE as f32;
const RING_END: f32 = RING_END_RHO as f32;
/// `∛ZETA_MAX` in `f32` (`cbrt` is not a `const fn`; a test checks it equals
/// `ZETA_MAX.cbrt() as f32`).
const CBRT_ZETA_MAX: f32 = 1.587_401;

/// `k3`, `k4` and the index of the shape row of `s` (branch-free selects: a table
/// lookup would stop the vectorisation).
#[inline(always)]
fn row_consts(s: f32) -> (f32, f32, u32) {
    let mut k3 = REFERENCE_SHAPE[0][2] as f32;
    let mut k4 = REFERENCE_SHAPE[0][3] as f32;
    let mut row = 0u32;
    for (j, &b) in ROW_BOUNDS.iter().enumerate() {
        let up = s >= b as f32;
        k3 = if up {
            REFERENCE_SHAPE[j + 1][2] as f32
        } else {
            k3
        };
        k4 = if up {
            REFERENCE_SHAPE[j + 1][3] as f32
        } else {
            k4
        };
        row += up as u32;
    }
    (k3, k4, row)
}

/// The height terms of one particle: everything that depends on `zi`, `w*` (and the
/// aircraft's `h`), not on the distance.
#[derive(Debug, Clone, Copy)]
struct Height {
    valid: bool,
    below_zi: bool,
    inv_zi: f32,
    wbar: f32,
    dwbar_dh: f32,
    r2: f32,
    dr2_dh: f32,
    s: f32,
    wc: f32,
    dwc_dh: f32,
    ring_zeta: bool,
    swd: f32,
}

#[inline(always)]
// max/min (not clamp) on purpose: it maps a NaN to the lower bound, as updraft_models.
#[allow(clippy::manual_clamp)]
fn height(c: &Consts, zi_m: f32, wstar_mps: f32, cz_in: Option<f32>) -> (Height, f32) {
    let h = c.h;
    let valid = zi_m > 0.0;
    let zi = zi_m.max(1.0).min(ZI_MAX);
    let inv_zi = 1.0 / zi;
    let zeta_raw = h * inv_zi;
    let below_zi = h < zi;
    let zeta_in = zeta_raw < ZETA_MAX32;
    let zeta = zeta_raw.min(ZETA_MAX32);
    let wstar = wstar_mps.max(0.0).min(WSTAR_MAX);
    // ∛ζ = ∛h · zi^(−1/3); ∛4 where ζ is clamped.
    let cz = match cz_in {
        Some(cz) => cz,
        None => {
            if zeta_in {
                c.cbrt_h * inv_cbrt(zi)
            } else {
                CBRT_ZETA_MAX
            }
        }
    };
    let f_r = 1.0 - RBAR_SLOPE * zeta;
    let f_w = 1.0 - WBAR_SLOPE * zeta;
    let rbar = RBAR_K * cz * f_r * zi;
    let wbar = cz * f_w * wstar;
    // 1/(3ζ) = zi / (3h).
    let inv3z = zi * c.inv3h;
    let drbar_dh = if zeta_in {
        RBAR_K * cz * (f_r * inv3z - RBAR_SLOPE)
    } else {
        0.0
    };
    let dwbar_dh = if zeta_in {
        wstar * cz * (f_w * inv3z - WBAR_SLOPE) * inv_zi
    } else {
        0.0
    };
    let floored = rbar <= MIN_R2;
    let r2 = rbar.max(MIN_R2);
    let dr2_dh = if floored { 0.0 } else { drbar_dh };
    let small = r2 < S_BREAK;
    let s = if small {
        S_SLOPE * r2 + S_INTERCEPT
    } else {
        S_MAX
    };
    let ds_dh = if small { S_SLOPE * dr2_dh } else { 0.0 };
    let inv_q = 3.0 / (1.0 + s + s * s);
    let wc = wbar * inv_q;
    let dwc_dh = (dwbar_dh - wc * ((1.0 + 2.0 * s) * ds_dh * (1.0 / 3.0))) * inv_q;
    let ring_zeta = zeta > RING_MIN && zeta <= RING_MAX;
    let swd = if ring_zeta {
        SWD_SLOPE * (zeta - RING_MIN)
    } else {
        0.0
    };
    (
        Height {
            valid,
            below_zi,
            inv_zi,
            wbar,
            dwbar_dh,
            r2,
            dr2_dh,
            s,
            wc,
            dwc_dh,
            ring_zeta,
            swd,
        },
        cz,
    )
}

/// Pass 1 of a particle (offsets `dx`, `dy` from the thermal to the aircraft): `r2`,
/// `r`, `∛ζ` and the table position of its bell.
#[inline(always)]
fn pass1(
    c: &Consts,
    dx: f32,
    dy: f32,
    zi_m: f32,
    wstar_mps: f32,
) -> (f32, f32, f32, u32, f32, bool) {
    let (hg, cz) = height(c, zi_m, wstar_mps, None);
    let r = (dx * dx + dy * dy).sqrt();
    let rho = r / hg.r2;
    let (k3, _, row) = row_consts(hg.s);
    let (i, frac) = table_position((rho + k3).abs());
    (hg.r2, r, cz, row * NODES as u32 + i, frac, hg.ring_zeta)
}

/// Pass 3 of a particle: `h` and `wc` from the pass-1 results and the bell `g`, `g'`.
/// `RING = false` skips the ring's polynomials where no particle of the set has one
/// (`0.5 < ζ ≤ 0.9` nowhere): the same result, since its terms are then zero.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn pass3<const RING: bool>(
    c: &Consts,
    dx: f32,
    dy: f32,
    zi_m: f32,
    wstar_mps: f32,
    r: f32,
    cz: f32,
    g: f32,
    dg: f32,
) -> (f32, f32) {
    let (hg, _) = height(c, zi_m, wstar_mps, Some(cz));
    let inv_r2 = 1.0 / hg.r2;
    let rho = r * inv_r2;
    let drho_dh = -rho * inv_r2 * hg.dr2_dh;
    let (wc, wt) = (hg.wc, hg.wbar);

    // Bell: g(|ρ + k3|) + k4 ρ, clamped at 0, off beyond 1.2 r2 and above zi.
    let (k3, k4, _) = row_consts(hg.s);
    let tt = rho + k3;
    let b = g + k4 * rho;
    let on = hg.below_zi && rho < BELL_ZERO && b > 0.0;
    let ws = if on { b } else { 0.0 };
    let dg_signed = if tt < 0.0 { -dg } else { dg };
    let dws_drho = if on { dg_signed + k4 } else { 0.0 };

    // Ring: swd (π/6) sin(πρ) on 1 < ρ < 2 (where it is < 0; r > r1 since s < 1).
    let (sn, cs) = if RING { ring_sin_cos(rho) } else { (0.0, 0.0) };
    let ring = RING && hg.ring_zeta && rho > 1.0 && rho < RING_END && sn < 0.0;
    let wd = if ring { hg.swd * (RING_K * sn) } else { 0.0 };
    let dwd_drho = if ring { hg.swd * RING_K * PI * cs } else { 0.0 };
    let dwd_dh_swd = if ring {
        RING_K * sn * SWD_SLOPE * hg.inv_zi
    } else {
        0.0
    };

    let w = ws * wc + wd * wt;
    let dwdr = (dws_drho * wc + dwd_drho * wt) * inv_r2;
    let dwdh = dws_drho * drho_dh * wc
        + ws * hg.dwc_dh
        + (dwd_drho * drho_dh + dwd_dh_swd) * wt
        + wd * hg.dwbar_dh;
    // ∂w/∂x = ∂w/∂r · dx/r (0 at the centre, by symmetry).
    let radial = if r > 0.0 { dwdr / r } else { 0.0 };
    let along = radial * (dx * c.vx + dy * c.vy) + dwdh * c.hdot;
    let hpred = c.mass * (G * w - (c.hdot - w) * along);
    if hg.valid { (hpred, wc) } else { (0.0, 0.0) }
}

/// Work columns of [`fast_batch`], allocated once (one block's worth).
#[derive(Debug, Clone)]
pub struct Scratch {
    dx: Vec<f32>,
    dy: Vec<f32>,
    zi: Vec<f32>,
    ws: Vec<f32>,
    r: Vec<f32>,
    cz: Vec<f32>,
    pos: Vec<u32>,
    frac: Vec<f32>,
    g: Vec<f32>,
    dg: Vec<f32>,
    r2: Vec<f32>,
    hp: Vec<f32>,
    wc: Vec<f32>,
}

impl Scratch {
    /// Columns for `n` particles (at most a [`BLOCK`]: the kernel works block by block).
    pub fn new(n: usize) -> Self {
        let n = n.min(BLOCK);
        Scratch {
            dx: vec![0.0; n],
            dy: vec![0.0; n],
            zi: vec![0.0; n],
            ws: vec![0.0; n],
            r: vec![0.0; n],
            cz: vec![0.0; n],
            pos: vec![0; n],
            frac: vec![0.0; n],
            g: vec![0.0; n],
            dg: vec![0.0; n],
            r2: vec![0.0; n],
            hp: vec![0.0; n],
            wc: vec![0.0; n],
        }
    }
}

/// Output columns of [`fast_batch`].
#[derive(Debug)]
pub struct Outputs<'a> {
    /// Predicted Ėa, W.
    pub hpred: &'a mut [f64],
    /// Outer radius r2 at the aircraft's height, m.
    pub r2: &'a mut [f64],
    /// Centre updraft wc at the aircraft's height, m/s.
    pub wc: &'a mut [f64],
}

/// Particles per block of the kernel: a block's scratch columns (10 × 4 B) with its
/// inputs and outputs (7 × 8 B) take ≈ 23 KiB, so the three passes over a block run in
/// the L1 cache whatever N is.
pub const BLOCK: usize = 256;

/// The three passes over each block: the vectorisable height and distance terms, the
/// table lookups (gathers), the vectorisable rest.
#[inline(always)]
fn body<const AVX2: bool>(
    t: &BellTable,
    c: &Consts,
    cols: [&[f64]; 4],
    out: &mut Outputs<'_>,
    sc: &mut Scratch,
) {
    let n = out.hpred.len();
    let mut start = 0;
    while start < n {
        let end = (start + BLOCK).min(n);
        let r = start..end;
        block::<AVX2>(
            t,
            c,
            cols.map(|v| &v[r.clone()]),
            [
                &mut out.hpred[r.clone()],
                &mut out.r2[r.clone()],
                &mut out.wc[r.clone()],
            ],
            sc,
        );
        start = end;
    }
}

/// [`body`] on one block (`len ≤ BLOCK`). The passes are pure `f32` loops, the
/// conversions from and to the `f64` columns loops of their own: a loop that mixes the
/// two widths is vectorised four lanes wide (the `f64` width), half of what AVX holds
/// in `f32`.
/// With `AVX2` (only inside a function compiled for AVX2), the table lookups are
/// vector gathers.
#[inline(always)]
fn block<const AVX2: bool>(
    t: &BellTable,
    c: &Consts,
    cols: [&[f64]; 4],
    out: [&mut [f64]; 3],
    sc: &mut Scratch,
) {
    let [hp, r2, wc] = out;
    let n = hp.len();
    let [x, y, zi, ws] = cols.map(|v| &v[..n]);
    let (r2, wc) = (&mut r2[..n], &mut wc[..n]);
    let (dx, dy, zf, wf) = (
        &mut sc.dx[..n],
        &mut sc.dy[..n],
        &mut sc.zi[..n],
        &mut sc.ws[..n],
    );
    for i in 0..n {
        // The offsets in f64 (positions are ~1e3 m), then single precision.
        dx[i] = (c.x_m - x[i]) as f32;
        dy[i] = (c.y_m - y[i]) as f32;
        zf[i] = zi[i] as f32;
        wf[i] = ws[i] as f32;
    }
    let (r2f, r, cz, pos, frac) = (
        &mut sc.r2[..n],
        &mut sc.r[..n],
        &mut sc.cz[..n],
        &mut sc.pos[..n],
        &mut sc.frac[..n],
    );
    let mut ring_count = 0u32;
    for i in 0..n {
        let (a, b, c_, d, e, ring) = pass1(c, dx[i], dy[i], zf[i], wf[i]);
        ring_count += u32::from(ring);
        r2f[i] = a;
        r[i] = b;
        cz[i] = c_;
        pos[i] = d;
        frac[i] = e;
    }
    let (g, dg) = (&mut sc.g[..n], &mut sc.dg[..n]);
    let mut start = 0;
    #[cfg(target_arch = "x86_64")]
    if AVX2 {
        // SAFETY: `AVX2` is set only on the path compiled for AVX2 and entered after
        // the CPU check (`body_avx2`).
        start = unsafe { lookup_avx2(t, pos, frac, g, dg) };
    }
    for i in start..n {
        let (a, b) = cubic(&t.coef[pos[i] as usize & (LEN - 1)], frac[i]);
        g[i] = a;
        dg[i] = b;
    }
    // The ring's polynomials only for a block where some particle has a ring.
    if ring_count > 0 {
        pass3_block::<true>(c, sc, n);
    } else {
        pass3_block::<false>(c, sc, n);
    }
    let (hpf, wcf, r2f) = (&sc.hp[..n], &sc.wc[..n], &sc.r2[..n]);
    for i in 0..n {
        hp[i] = f64::from(hpf[i]);
        wc[i] = f64::from(wcf[i]);
        r2[i] = f64::from(r2f[i]);
    }
}

/// Pass 3 over the first `n` particles of a block whose passes 1 and 2 filled `sc`.
#[inline(always)]
fn pass3_block<const RING: bool>(c: &Consts, sc: &mut Scratch, n: usize) {
    let (dx, dy, zf, wf) = (&sc.dx[..n], &sc.dy[..n], &sc.zi[..n], &sc.ws[..n]);
    let (r, cz, g, dg) = (&sc.r[..n], &sc.cz[..n], &sc.g[..n], &sc.dg[..n]);
    let (hp, wc) = (&mut sc.hp[..n], &mut sc.wc[..n]);
    for i in 0..n {
        let (h, w) = pass3::<RING>(c, dx[i], dy[i], zf[i], wf[i], r[i], cz[i], g[i], dg[i]);
        hp[i] = h;
        wc[i] = w;
    }
}

/// The table lookups of a block, eight at a time in AVX2 (the same cubic as
/// [`cubic`], operation for operation: the same bits); returns how many it did (the
/// caller does the rest).
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn lookup_avx2(
    t: &BellTable,
    pos: &[u32],
    frac: &[f32],
    g: &mut [f32],
    dg: &mut [f32],
) -> usize {
    use std::arch::x86_64::*;
    let n = pos.len().min(frac.len()).min(g.len()).min(dg.len());
    let base: *const f32 = t.coef.as_ptr().cast();
    // SAFETY: AVX2 (the caller's contract). Loads and stores: `8 (q + 1) ≤ n` for
    // every slice. Table loads: the index is masked to `LEN − 1`, so `4 index + 3 <
    // 4 LEN`, the table's length in f32.
    unsafe {
        let mask = _mm256_set1_epi32(LEN as i32 - 1);
        let (inv_step, two, three) = (
            _mm256_set1_ps(INV_STEP),
            _mm256_set1_ps(2.0),
            _mm256_set1_ps(3.0),
        );
        for q in 0..n / 8 {
            let i = _mm256_and_si256(_mm256_loadu_si256(pos.as_ptr().add(8 * q).cast()), mask);
            let mut li = [0u32; 8];
            _mm256_storeu_si256(li.as_mut_ptr().cast(), i);
            // Entry j's four coefficients are contiguous: one 16-byte load each, then
            // an 8 × 4 transpose (AVX2 gathers are slow on AMD Zen). `r[j]` holds
            // entries j (low half) and j + 4 (high half).
            let entry = |j: usize| _mm_loadu_ps(base.add(4 * li[j] as usize));
            let r: [__m256; 4] = std::array::from_fn(|j| _mm256_set_m128(entry(j + 4), entry(j)));
            let t0 = _mm256_unpacklo_ps(r[0], r[1]);
            let t1 = _mm256_unpackhi_ps(r[0], r[1]);
            let t2 = _mm256_unpacklo_ps(r[2], r[3]);
            let t3 = _mm256_unpackhi_ps(r[2], r[3]);
            let c0 = _mm256_shuffle_ps::<0b01_00_01_00>(t0, t2);
            let c1 = _mm256_shuffle_ps::<0b11_10_11_10>(t0, t2);
            let c2 = _mm256_shuffle_ps::<0b01_00_01_00>(t1, t3);
            let c3 = _mm256_shuffle_ps::<0b11_10_11_10>(t1, t3);
            let tt = _mm256_loadu_ps(frac.as_ptr().add(8 * q));
            // g = c0 + t (c1 + t (c2 + t c3)).
            let gv = _mm256_add_ps(
                c0,
                _mm256_mul_ps(
                    tt,
                    _mm256_add_ps(
                        c1,
                        _mm256_mul_ps(tt, _mm256_add_ps(c2, _mm256_mul_ps(tt, c3))),
                    ),
                ),
            );
            // g' = (c1 + t (2 c2 + t (3 c3))) / step.
            let inner = _mm256_add_ps(
                _mm256_mul_ps(two, c2),
                _mm256_mul_ps(tt, _mm256_mul_ps(three, c3)),
            );
            let dv = _mm256_mul_ps(_mm256_add_ps(c1, _mm256_mul_ps(tt, inner)), inv_step);
            _mm256_storeu_ps(g.as_mut_ptr().add(8 * q), gv);
            _mm256_storeu_ps(dg.as_mut_ptr().add(8 * q), dv);
        }
    }
    n / 8 * 8
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn body_avx2(
    t: &BellTable,
    c: &Consts,
    cols: [&[f64]; 4],
    out: &mut Outputs<'_>,
    sc: &mut Scratch,
) {
    body::<true>(t, c, cols, out, sc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2")]
fn body_avx512(
    t: &BellTable,
    c: &Consts,
    cols: [&[f64]; 4],
    out: &mut Outputs<'_>,
    sc: &mut Scratch,
) {
    body::<true>(t, c, cols, out, sc)
}

fn consts(a: &Aircraft) -> Consts {
    Consts {
        x_m: a.x_m,
        y_m: a.y_m,
        h: a.h_m as f32,
        vx: a.vx_mps as f32,
        vy: a.vy_mps as f32,
        hdot: a.hdot_mps as f32,
        mass: a.mass_kg as f32,
        cbrt_h: a.h_m.cbrt() as f32,
        inv3h: (1.0 / (3.0 * a.h_m)) as f32,
    }
}

/// The fast (single-precision, tabulated) observation of Allen's reference model:
/// `(h, r2, wc)` of every particle (columns `x`, `y`, `zi`, `w*` at least as long as
/// the outputs; `sc` from `Scratch::new(N)`) for the aircraft `a` (`h_m > 0`). The
/// exact `f64` reference it is tested against is
/// [`particle_observation`](crate::observation::particle_observation).
pub fn fast_batch(
    t: &BellTable,
    a: &Aircraft,
    cols: [&[f64]; 4],
    mut out: Outputs<'_>,
    sc: &mut Scratch,
) {
    let c = consts(a);
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx512f") {
        // SAFETY: AVX-512F (and with it AVX2) is available (checked just above).
        unsafe { body_avx512(t, &c, cols, &mut out, sc) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is available (checked just above).
        unsafe { body_avx2(t, &c, cols, &mut out, sc) };
        return;
    }
    body::<false>(t, &c, cols, &mut out, sc)
}

/// The portable path of [`fast_batch`] (no run-time dispatch), for the test that
/// both paths agree bit for bit.
pub fn fast_batch_portable(
    t: &BellTable,
    a: &Aircraft,
    cols: [&[f64]; 4],
    mut out: Outputs<'_>,
    sc: &mut Scratch,
) {
    body::<false>(t, &consts(a), cols, &mut out, sc)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_matches_exact_bell() {
        let t = BellTable::get();
        let (mut eg, mut ed, mut dmax) = (0.0f64, 0.0f64, 0.0f64);
        for row in 0..7 {
            for i in 0..=200_000 {
                let a = 1.95 * i as f64 / 200_000.0;
                let (g, d) = t.eval(row, a);
                let (ge, de) = exact_bell_g(row, a);
                eg = eg.max((g - ge).abs());
                ed = ed.max((d - de).abs());
                dmax = dmax.max(de.abs());
            }
        }
        eprintln!("table: |Δg| ≤ {eg:e}, |Δg'| ≤ {ed:e} (max |g'| {dmax})");
        // The f32 coefficients' rounding (the Hermite interpolant itself is within
        // 3.2e-9 in f64).
        assert!(eg < 6e-7, "value {eg:e}");
        assert!(ed < 1.2e-5 && ed / dmax < 2e-6, "derivative {ed:e}");
    }

    /// Each single-precision constant, its `f64` definition rounded to `f32`, is the
    /// `f32` nearest the definition's decimal (what an `f32` literal of it gives), so
    /// the kernel's bits do not depend on where the constants are written.
    #[test]
    fn f32_constants_round_their_definitions() {
        let pairs = [
            (RBAR_K, RBAR_SCALE),
            (RBAR_SLOPE, RBAR_ZETA_SLOPE),
            (WBAR_SLOPE, WBAR_ZETA_SLOPE),
            (S_SLOPE, R1R2_SLOPE_PER_M),
            (S_INTERCEPT, R1R2_INTERCEPT),
            (S_BREAK, R1R2_BREAK_M),
            (S_MAX, R1R2_MAX),
            (RING_MIN, RING_ZETA_MIN),
            (RING_MAX, RING_ZETA_MAX),
            (SWD_SLOPE, SWD_ZETA_SLOPE),
            (RING_END, RING_END_RHO),
        ];
        for (single, double) in pairs {
            let literal: f32 = double.to_string().parse().unwrap();
            assert_eq!(single.to_bits(), literal.to_bits(), "{double}");
        }
        assert_eq!(RING_K.to_bits(), (PI / 6.0).to_bits());
        assert_eq!(CBRT_ZETA_MAX.to_bits(), (ZETA_MAX.cbrt() as f32).to_bits());
        assert_eq!(CBRT_ZETA_MAX.to_bits(), (ZETA_MAX as f32).cbrt().to_bits());
    }

    #[test]
    fn inv_cbrt_and_ring_are_accurate() {
        let mut e = 0.0f64;
        for i in 0..=100_000 {
            let x = 1.0 * (1e5f64).powf(i as f64 / 100_000.0);
            let want = 1.0 / x.cbrt();
            let got = f64::from(inv_cbrt(x as f32));
            e = e.max(((got - want) / want).abs());
        }
        assert!(e < 3e-7, "inv_cbrt {e:e}");
        let (mut es, mut ec) = (0.0f64, 0.0f64);
        for i in 0..=10_000 {
            let rho = 1.0 + i as f64 / 10_000.0;
            let (s, c) = ring_sin_cos(rho as f32);
            let p = std::f64::consts::PI;
            es = es.max((f64::from(s) - (p * rho).sin()).abs());
            ec = ec.max((f64::from(c) - (p * rho).cos()).abs());
        }
        eprintln!("inv_cbrt {e:e}, ring {es:e} {ec:e}");
        assert!(es < 6e-7 && ec < 6e-7, "ring {es:e} {ec:e}");
    }

    /// The batch against the exact one-particle path (`particle_observation`, itself
    /// tested against `updraft_models`), over the bell, the ring (0.5 < ζ ≤ 0.9),
    /// above zi and far away; and the dispatched path against the portable one, bit
    /// for bit.
    #[test]
    fn batch_matches_exact_observation_and_paths_agree() {
        use crate::observation::particle_observation;
        use rand::{RngExt, SeedableRng};
        use updraft_models::updraft::UpdraftModel;
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        let n = 4001;
        let t = BellTable::get();
        let (mut eh, mut er2, mut ewc) = (0.0f64, 0.0f64, 0.0f64);
        let mut ring_cases = 0;
        // Cases 40.. have no particle with a ring (ζ ≤ 0.46): the ring-free kernel.
        for case in 0..50 {
            let a = Aircraft {
                x_m: 10.0,
                y_m: -20.0,
                h_m: if case < 40 {
                    [300.0, 900.0, 1100.0, 60.0, 2500.0][case % 5]
                } else {
                    300.0
                },
                vx_mps: 11.0,
                vy_mps: -3.0,
                hdot_mps: [1.5, -0.8, 0.0, 3.0][case % 4],
                mass_kg: 2.5,
            };
            let mut cols: [Vec<f64>; 4] = std::array::from_fn(|_| vec![0.0; n]);
            for i in 0..n {
                let scale = [30.0, 150.0, 600.0][i % 3];
                cols[0][i] = a.x_m + scale * (2.0 * rng.random::<f64>() - 1.0);
                cols[1][i] = a.y_m + scale * (2.0 * rng.random::<f64>() - 1.0);
                cols[2][i] = if case < 40 {
                    50.0 + 2950.0 * rng.random::<f64>()
                } else {
                    650.0 + 2350.0 * rng.random::<f64>()
                };
                cols[3][i] = 0.05 + 5.0 * rng.random::<f64>();
            }
            cols[0][0] = a.x_m; // the centre itself
            cols[1][0] = a.y_m;
            let mut out: [Vec<f64>; 3] = std::array::from_fn(|_| vec![0.0; n]);
            let mut out2 = out.clone();
            let mut sc = Scratch::new(n);
            let c = [&cols[0][..], &cols[1][..], &cols[2][..], &cols[3][..]];
            let [o0, o1, o2] = &mut out;
            fast_batch(
                t,
                &a,
                c,
                Outputs {
                    hpred: o0,
                    r2: o1,
                    wc: o2,
                },
                &mut sc,
            );
            let [p0, p1, p2] = &mut out2;
            fast_batch_portable(
                t,
                &a,
                c,
                Outputs {
                    hpred: p0,
                    r2: p1,
                    wc: p2,
                },
                &mut sc,
            );
            for k in 0..3 {
                for i in 0..n {
                    assert_eq!(out[k][i].to_bits(), out2[k][i].to_bits(), "paths differ");
                }
            }
            // The AVX2 path explicitly (the dispatch takes AVX-512 where there is one).
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx2") {
                let mut out3 = out.clone();
                let [q0, q1, q2] = &mut out3;
                let mut o = Outputs {
                    hpred: q0,
                    r2: q1,
                    wc: q2,
                };
                // SAFETY: AVX2 is available (checked just above).
                unsafe { body_avx2(t, &consts(&a), c, &mut o, &mut sc) };
                assert_eq!(out3, out2, "AVX2 path differs");
            }
            for i in 0..n {
                let (h, r2, wc) = particle_observation(
                    UpdraftModel::AllenReference,
                    &a,
                    cols[0][i],
                    cols[1][i],
                    cols[2][i],
                    cols[3][i],
                );
                let zeta = a.h_m / cols[2][i];
                if zeta > RING_ZETA_MIN && zeta <= RING_ZETA_MAX && h != 0.0 {
                    ring_cases += 1;
                }
                // Relative to the thermal's scale m g wc (plus 1 W: far away h → 0).
                let scale = a.mass_kg * G_MPS2 * wc.abs() + 1.0;
                eh = eh.max((out[0][i] - h).abs() / scale);
                er2 = er2.max(((out[1][i] - r2) / r2).abs());
                // Absolute below 0.1 m/s: near ζ = 1/1.1 the factor 1 − 1.1 ζ cancels.
                ewc = ewc.max((out[2][i] - wc).abs() / wc.abs().max(0.1));
            }
        }
        eprintln!(
            "batch vs exact: h {eh:e} (of m g wc + 1 W), r2 {er2:e}, wc {ewc:e}; ring cases {ring_cases}"
        );
        assert!(ring_cases > 1000, "ring not exercised: {ring_cases}");
        // Single precision inside (see the module docs): 5e-5 of m g wc + 1 W is
        // ≈ 4e-3 W in a 3 m/s core, three orders below the noise floor K2 = 2 W.
        assert!(eh < 5e-5, "h {eh:e}");
        assert!(er2 < 2e-6 && ewc < 5e-5, "r2 {er2:e} wc {ewc:e}");
    }
}
