//! The local tangent-plane frame: north/east metres around an origin on the WGS-84
//! ellipsoid (geodetic → ECEF → the origin's east-north-up axes), not a flat
//! lat/lon scale; and back ([`LocalFrame::to_geodetic`]).
//!
//! Horizontal only: the vertical of a replayed flight is its altitude above the
//! origin's (the tangent plane's own "up" drops ≈ 0.8 m per km² of distance, which is
//! not height). Within 100 km of the origin a distance on the plane differs from the
//! geodesic by < 0.02 %.

/// WGS-84 semi-major axis, m.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// The tangent plane at an origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    lat0_rad: f64,
    lon0_rad: f64,
    h0_m: f64,
    ecef0: [f64; 3],
}

fn ecef(lat_rad: f64, lon_rad: f64, h_m: f64) -> [f64; 3] {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let (sl, cl) = lat_rad.sin_cos();
    let n = WGS84_A_M / (1.0 - e2 * sl * sl).sqrt();
    let (so, co) = lon_rad.sin_cos();
    [
        (n + h_m) * cl * co,
        (n + h_m) * cl * so,
        (n * (1.0 - e2) + h_m) * sl,
    ]
}

impl LocalFrame {
    /// The frame at `lat_deg`, `lon_deg` (degrees) and ellipsoidal height `h_m`.
    pub fn new(lat_deg: f64, lon_deg: f64, h_m: f64) -> Self {
        let (lat0_rad, lon0_rad) = (lat_deg.to_radians(), lon_deg.to_radians());
        Self {
            lat0_rad,
            lon0_rad,
            h0_m: h_m,
            ecef0: ecef(lat0_rad, lon0_rad, h_m),
        }
    }

    /// The origin, degrees.
    pub fn origin_deg(&self) -> (f64, f64) {
        (self.lat0_rad.to_degrees(), self.lon0_rad.to_degrees())
    }

    /// East, north, up of a point, m.
    fn enu(&self, lat_deg: f64, lon_deg: f64, h_m: f64) -> [f64; 3] {
        let p = ecef(lat_deg.to_radians(), lon_deg.to_radians(), h_m);
        let d = [
            p[0] - self.ecef0[0],
            p[1] - self.ecef0[1],
            p[2] - self.ecef0[2],
        ];
        let (sl, cl) = self.lat0_rad.sin_cos();
        let (so, co) = self.lon0_rad.sin_cos();
        [
            -so * d[0] + co * d[1],
            -sl * co * d[0] - sl * so * d[1] + cl * d[2],
            cl * co * d[0] + cl * so * d[1] + sl * d[2],
        ]
    }

    /// North and east of a point at the origin's height, m.
    pub fn to_north_east(&self, lat_deg: f64, lon_deg: f64) -> [f64; 2] {
        let [e, n, _] = self.enu(lat_deg, lon_deg, self.h0_m);
        [n, e]
    }

    /// The latitude and longitude (degrees) whose [`Self::to_north_east`] is
    /// `north_east` (Newton's method on the local radii of curvature, to < 1 mm within
    /// 1000 km; non-finite input gives non-finite output).
    pub fn to_geodetic(&self, north_east: [f64; 2]) -> (f64, f64) {
        let e2 = WGS84_F * (2.0 - WGS84_F);
        let (mut lat, mut lon) = (self.lat0_rad, self.lon0_rad);
        for _ in 0..8 {
            let [n, e] = self.to_north_east(lat.to_degrees(), lon.to_degrees());
            let (dn, de) = (north_east[0] - n, north_east[1] - e);
            let s = lat.sin();
            let w = (1.0 - e2 * s * s).sqrt();
            let m = WGS84_A_M * (1.0 - e2) / (w * w * w) + self.h0_m;
            let pn = (WGS84_A_M / w + self.h0_m) * lat.cos();
            lat += dn / m;
            lon += de / pn.max(1.0);
            if dn.abs() < 1e-4 && de.abs() < 1e-4 {
                break;
            }
        }
        (lat.to_degrees(), lon.to_degrees())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_minute_of_latitude_and_longitude_at_the_reference_radii() {
        // At 45°: meridional radius M = a(1−e²)/W³ = 6 367 381.8 m, so one arc-minute
        // north is M · π/10800 = 1852.196 m; east, N cos φ · π/10800 = 1314.114 m
        // (N = 6 388 838.3 m; a flat scale with one radius is off by up to 0.3 %).
        let f = LocalFrame::new(45.0, 10.0, 0.0);
        let [n, e] = f.to_north_east(45.0 + 1.0 / 120.0, 10.0);
        let [n2, _] = f.to_north_east(45.0 - 1.0 / 120.0, 10.0);
        assert!(((n - n2) - 1852.196).abs() < 0.005, "{}", n - n2);
        assert!(e.abs() < 1e-6);
        let [_, e1] = f.to_north_east(45.0, 10.0 + 1.0 / 120.0);
        let [_, e2] = f.to_north_east(45.0, 10.0 - 1.0 / 120.0);
        assert!(((e1 - e2) - 1314.114).abs() < 0.005, "{}", e1 - e2);
    }

    #[test]
    fn to_geodetic_inverts_to_north_east() {
        for (lat0, lon0) in [(53.77, 20.42), (-38.66, 176.14), (-35.99, 146.35)] {
            let f = LocalFrame::new(lat0, lon0, 300.0);
            for ne in [[0.0, 0.0], [1234.5, -987.6], [-80_000.0, 150_000.0]] {
                let (la, lo) = f.to_geodetic(ne);
                let back = f.to_north_east(la, lo);
                assert!((back[0] - ne[0]).abs() < 1e-3, "{ne:?} {back:?}");
                assert!((back[1] - ne[1]).abs() < 1e-3, "{ne:?} {back:?}");
            }
        }
    }
}
