//! Local north/east metres ↔ latitude/longitude, flat earth about a reference point
//! (good to well under a metre over the few kilometres a soaring flight covers).

/// WGS-84 equatorial radius, m.
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// A latitude/longitude, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatLon {
    pub lat_deg: f64,
    pub lon_deg: f64,
}

impl LatLon {
    /// From MAVLink's integer degrees × 10⁷.
    pub fn from_e7(lat: i32, lon: i32) -> Self {
        Self {
            lat_deg: f64::from(lat) * 1e-7,
            lon_deg: f64::from(lon) * 1e-7,
        }
    }

    /// To MAVLink's integer degrees × 10⁷; `None` outside ±90° / ±180° or non-finite.
    pub fn to_e7(self) -> Option<(i32, i32)> {
        let ok = self.lat_deg.is_finite()
            && self.lon_deg.is_finite()
            && self.lat_deg.abs() <= 90.0
            && self.lon_deg.abs() <= 180.0;
        ok.then(|| {
            (
                (self.lat_deg * 1e7).round() as i32,
                (self.lon_deg * 1e7).round() as i32,
            )
        })
    }

    /// The point `north_m`, `east_m` from here.
    pub fn offset(self, north_m: f64, east_m: f64) -> Self {
        let lat = self.lat_deg.to_radians();
        Self {
            lat_deg: self.lat_deg + (north_m / EARTH_RADIUS_M).to_degrees(),
            lon_deg: self.lon_deg + (east_m / (EARTH_RADIUS_M * lat.cos())).to_degrees(),
        }
    }

    /// North and east of `self` from `origin`, m.
    pub fn ne_from(self, origin: LatLon) -> [f64; 2] {
        let lat = origin.lat_deg.to_radians();
        [
            (self.lat_deg - origin.lat_deg).to_radians() * EARTH_RADIUS_M,
            (self.lon_deg - origin.lon_deg).to_radians() * EARTH_RADIUS_M * lat.cos(),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_round_trip_and_have_the_right_scale() {
        let o = LatLon {
            lat_deg: -35.363261,
            lon_deg: 149.165230,
        };
        let p = o.offset(500.0, -200.0);
        let ne = p.ne_from(o);
        assert!((ne[0] - 500.0).abs() < 1e-6 && (ne[1] + 200.0).abs() < 1e-6);
        // One degree of latitude is ≈ 111.3 km.
        assert!(((p.lat_deg - o.lat_deg) * 111_319.5 - 500.0).abs() < 0.1);
        let (lat, lon) = p.to_e7().unwrap();
        let back = LatLon::from_e7(lat, lon).ne_from(o);
        assert!((back[0] - 500.0).abs() < 0.02 && (back[1] + 200.0).abs() < 0.02);
        assert!(
            LatLon {
                lat_deg: f64::NAN,
                lon_deg: 0.0
            }
            .to_e7()
            .is_none()
        );
        assert!(
            LatLon {
                lat_deg: 91.0,
                lon_deg: 0.0
            }
            .to_e7()
            .is_none()
        );
    }
}
