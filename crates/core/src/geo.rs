//! Georeferencing: where a session's map frame lies on the Earth.
//!
//! A map is drawn in local metres: x and y in the frame the walker's odometry
//! reports in (headings counter-clockwise from +x), origin at the session's
//! first place. A [`GeoOrigin`] ties that frame to WGS 84: the geodetic
//! position of the frame's origin and the compass bearing of its +y axis.
//! A map position then maps to latitude and longitude through the local
//! tangent plane (east-north-up) at the origin:
//!
//! ```text
//! east  =  x cos β + y sin β        β = y_axis_bearing_deg (clockwise from
//! north = −x sin β + y cos β            true north; 0: x east, y north)
//! (lat, lon) = ENU → ECEF → geodetic  (map_3d, WGS 84 ellipsoid, up = 0)
//! ```
//!
//! The tangent plane is exact at the origin and leaves the ellipsoid
//! quadratically (d²/2R: 8 cm at 1 km, 8 m at 10 km); positions are projected
//! back along the ellipsoid normal, so the horizontal error stays far below
//! dead reckoning's for any walk.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

/// A point on the WGS 84 ellipsoid, degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wgs84 {
    /// Latitude, degrees north, in [−90, 90].
    pub latitude_deg: f64,
    /// Longitude, degrees east, in [−180, 180].
    pub longitude_deg: f64,
}

impl Wgs84 {
    /// Both coordinates rounded to 1e-8° (about a millimetre): the digits a
    /// GIS can use, not the tangent plane's rounding noise. What the GeoJSON
    /// export and the RDF map's WKT points both write.
    pub fn rounded(self) -> Wgs84 {
        let r = |v: f64| (v * 1e8).round() / 1e8;
        Wgs84 { latitude_deg: r(self.latitude_deg), longitude_deg: r(self.longitude_deg) }
    }
}

/// Where a map frame lies on the Earth: the WGS 84 position of its origin
/// and which way its axes point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeoOrigin {
    /// Latitude of the map origin, degrees north, in [−90, 90].
    pub latitude_deg: f64,
    /// Longitude of the map origin, degrees east, in [−180, 180].
    pub longitude_deg: f64,
    /// Height of the origin above the WGS 84 ellipsoid, metres.
    pub altitude_m: f64,
    /// Compass bearing of the map's +y axis, degrees clockwise from true
    /// north, in [0, 360): 0 when the odometry's frame is x east, y north;
    /// 90 when its +y points east (and so its +x south).
    pub y_axis_bearing_deg: f64,
}

/// The largest |altitude| accepted, metres: from the deepest trench to well
/// above any aircraft a walker could be in. Beyond it the value is a unit
/// mistake (millimetres, feet·1000), not a height.
pub const MAX_ALTITUDE_M: f64 = 100_000.0;

/// A number of an origin with its field name, its range as the API writes
/// it, and the test of that range.
type Bounded = (&'static str, f64, &'static str, fn(f64) -> bool);

/// A georeference that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeoError {
    /// A number is NaN or infinite.
    #[error("{field} = {} is not a finite number", crate::mapping::show_number(*.value))]
    NotFinite {
        /// Which number (`latitude_deg`, ...).
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A number outside its range.
    #[error("{field} = {} is out of range: {range}", crate::mapping::show_number(*.value))]
    OutOfRange {
        /// Which number.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The range it must lie in, as written in the API.
        range: &'static str,
    },
}

impl GeoError {
    /// The field the error is about (`latitude_deg`, ...).
    pub fn field(&self) -> &'static str {
        match self {
            GeoError::NotFinite { field, .. } | GeoError::OutOfRange { field, .. } => field,
        }
    }
}

impl GeoOrigin {
    /// An origin with the map's +y axis pointing north (x east).
    pub fn north_up(latitude_deg: f64, longitude_deg: f64) -> GeoOrigin {
        GeoOrigin { latitude_deg, longitude_deg, altitude_m: 0.0, y_axis_bearing_deg: 0.0 }
    }

    /// Check every number is finite and in its range.
    pub fn validate(&self) -> Result<(), GeoError> {
        let fields: [Bounded; 4] = [
            ("latitude_deg", self.latitude_deg, "[-90, 90] degrees", |v| (-90.0..=90.0).contains(&v)),
            ("longitude_deg", self.longitude_deg, "[-180, 180] degrees", |v| (-180.0..=180.0).contains(&v)),
            ("altitude_m", self.altitude_m, "[-100000, 100000] metres", |v| v.abs() <= MAX_ALTITUDE_M),
            ("y_axis_bearing_deg", self.y_axis_bearing_deg, "[0, 360) degrees", |v| (0.0..360.0).contains(&v)),
        ];
        for (field, value, range, ok) in fields {
            if !value.is_finite() {
                return Err(GeoError::NotFinite { field, value });
            }
            if !ok(value) {
                return Err(GeoError::OutOfRange { field, value, range });
            }
        }
        Ok(())
    }

    /// East and north, metres, of a map position, in the tangent plane at
    /// the origin.
    pub fn east_north_of(&self, position_in_map: Point2<f64>) -> (f64, f64) {
        let (sin_b, cos_b) = self.y_axis_bearing_deg.to_radians().sin_cos();
        let (x, y) = (position_in_map.x, position_in_map.y);
        (x * cos_b + y * sin_b, -x * sin_b + y * cos_b)
    }

    /// The WGS 84 position of a map position.
    pub fn wgs84_of(&self, position_in_map: Point2<f64>) -> Wgs84 {
        let (east, north) = self.east_north_of(position_in_map);
        let (lat, lon, _) = map_3d::enu2geodetic(
            east,
            north,
            0.0,
            self.latitude_deg.to_radians(),
            self.longitude_deg.to_radians(),
            self.altitude_m,
            map_3d::Ellipsoid::WGS84,
        );
        Wgs84 { latitude_deg: lat.to_degrees(), longitude_deg: wrap_longitude(lon.to_degrees()) }
    }

    /// The map position of a WGS 84 position (on the ellipsoid at the
    /// origin's height): the inverse of [`GeoOrigin::wgs84_of`] up to the
    /// tangent plane's rise over the ellipsoid, h = d²/2R, which shortens a
    /// distance d by d·h/R (0.2 mm at 2.5 km, 1.5 mm at 5 km).
    pub fn position_in_map_of(&self, p: Wgs84) -> Point2<f64> {
        let (east, north, _) = map_3d::geodetic2enu(
            p.latitude_deg.to_radians(),
            p.longitude_deg.to_radians(),
            self.altitude_m,
            self.latitude_deg.to_radians(),
            self.longitude_deg.to_radians(),
            self.altitude_m,
            map_3d::Ellipsoid::WGS84,
        );
        // The rotation's inverse is its transpose.
        let (sin_b, cos_b) = self.y_axis_bearing_deg.to_radians().sin_cos();
        Point2::new(east * cos_b - north * sin_b, east * sin_b + north * cos_b)
    }
}

/// A longitude in [−180, 180]: a walk across the antimeridian stays on the
/// map (GeoJSON and WKT readers refuse 181°).
fn wrap_longitude(lon: f64) -> f64 {
    if lon > 180.0 {
        lon - 360.0
    } else if lon < -180.0 {
        lon + 360.0
    } else {
        lon
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // WGS 84 at the equator: a degree of latitude is 110 574.4 m, of
    // longitude 111 319.5 m (the semi-major axis · π/180).
    const M_PER_DEG_LAT_EQUATOR: f64 = 110_574.4;
    const M_PER_DEG_LON_EQUATOR: f64 = 111_319.49;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn the_origin_is_the_origin() {
        let o = GeoOrigin { latitude_deg: 44.4056, longitude_deg: 8.9463, altitude_m: 20.0, y_axis_bearing_deg: 30.0 };
        let p = o.wgs84_of(Point2::origin());
        assert!(close(p.latitude_deg, 44.4056, 1e-12) && close(p.longitude_deg, 8.9463, 1e-12), "{p:?}");
    }

    #[test]
    fn a_kilometre_north_and_east_at_the_equator() {
        let o = GeoOrigin::north_up(0.0, 0.0);
        let n = o.wgs84_of(Point2::new(0.0, 1000.0));
        let e = o.wgs84_of(Point2::new(1000.0, 0.0));
        // 1 cm is 9e-8 degrees.
        assert!(close(n.latitude_deg, 1000.0 / M_PER_DEG_LAT_EQUATOR, 1e-7), "{n:?}");
        assert!(close(n.longitude_deg, 0.0, 1e-12), "{n:?}");
        assert!(close(e.longitude_deg, 1000.0 / M_PER_DEG_LON_EQUATOR, 1e-7), "{e:?}");
        assert!(close(e.latitude_deg, 0.0, 1e-9), "{e:?}");
    }

    #[test]
    fn a_degree_of_longitude_shrinks_with_the_cosine_of_latitude() {
        // At 60°N a degree of longitude is about half the equator's
        // (cos 60° = 1/2, times the ellipsoid's N(φ)/a = 1.0025).
        let o = GeoOrigin::north_up(60.0, 10.0);
        let e = o.wgs84_of(Point2::new(1000.0, 0.0));
        let m_per_deg = 1000.0 / (e.longitude_deg - 10.0);
        assert!(close(m_per_deg, 55_800.0, 30.0), "{m_per_deg}");
    }

    #[test]
    fn the_bearing_turns_the_frame_clockwise() {
        // +y bearing 90°: the map's +y is east, its +x south.
        let o = GeoOrigin { y_axis_bearing_deg: 90.0, ..GeoOrigin::north_up(0.0, 0.0) };
        let (e, n) = o.east_north_of(Point2::new(0.0, 100.0));
        assert!(close(e, 100.0, 1e-9) && close(n, 0.0, 1e-9), "{e} {n}");
        let (e, n) = o.east_north_of(Point2::new(100.0, 0.0));
        assert!(close(e, 0.0, 1e-9) && close(n, -100.0, 1e-9), "{e} {n}");
        // 45°: +y points north-east.
        let o = GeoOrigin { y_axis_bearing_deg: 45.0, ..o };
        let (e, n) = o.east_north_of(Point2::new(0.0, 2f64.sqrt()));
        assert!(close(e, 1.0, 1e-12) && close(n, 1.0, 1e-12), "{e} {n}");
    }

    #[test]
    fn map_and_wgs84_round_trip_to_a_millimetre() {
        for &(lat, lon, bearing) in
            &[(44.4, 8.9, 0.0), (-33.9, 151.2, 123.4), (78.2, 15.6, 359.0), (0.0, 179.999, 10.0)]
        {
            let o = GeoOrigin { latitude_deg: lat, longitude_deg: lon, altitude_m: 35.0, y_axis_bearing_deg: bearing };
            for p in [Point2::new(0.0, 0.0), Point2::new(1234.5, -987.6), Point2::new(-1500.0, 2000.0)] {
                let back = o.position_in_map_of(o.wgs84_of(p));
                assert!((back - p).norm() < 1e-3, "{lat} {lon} {bearing}: {p} -> {back}");
            }
        }
    }

    #[test]
    fn rounding_keeps_eight_decimals() {
        let w = Wgs84 { latitude_deg: 44.407_250_004_9, longitude_deg: -8.933_889_995_1 }.rounded();
        assert_eq!((w.latitude_deg, w.longitude_deg), (44.40725, -8.93389));
    }

    #[test]
    fn a_walk_across_the_antimeridian_stays_in_range() {
        let o = GeoOrigin::north_up(0.0, 179.999);
        let p = o.wgs84_of(Point2::new(1000.0, 0.0));
        assert!((-180.0..=180.0).contains(&p.longitude_deg) && p.longitude_deg < 0.0, "{p:?}");
    }

    #[test]
    fn bad_numbers_name_the_field_and_the_value() {
        let ok = GeoOrigin::north_up(44.0, 8.0);
        assert_eq!(ok.validate(), Ok(()));
        let cases = [
            (GeoOrigin { latitude_deg: 91.0, ..ok }, "latitude_deg = 91 is out of range: [-90, 90] degrees"),
            (GeoOrigin { longitude_deg: f64::NAN, ..ok }, "longitude_deg = NaN is not a finite number"),
            (GeoOrigin { longitude_deg: -180.5, ..ok }, "longitude_deg = -180.5 is out of range: [-180, 180] degrees"),
            (GeoOrigin { altitude_m: 1e6, ..ok }, "altitude_m = 1000000 is out of range: [-100000, 100000] metres"),
            (
                GeoOrigin { y_axis_bearing_deg: 360.0, ..ok },
                "y_axis_bearing_deg = 360 is out of range: [0, 360) degrees",
            ),
            (GeoOrigin { y_axis_bearing_deg: -1.0, ..ok }, "y_axis_bearing_deg = -1 is out of range: [0, 360) degrees"),
        ];
        for (o, message) in cases {
            assert_eq!(o.validate().unwrap_err().to_string(), message);
        }
    }
}
