//! WGS84 geodetic coordinates, Earth-centred Earth-fixed (ECEF) coordinates, and local
//! east-north-up (ENU) frames.
//!
//! ```text
//!   ECEF = ((N + h) cos(lat) cos(lon), (N + h) cos(lat) sin(lon), (N (1 - e^2) + h) sin(lat))
//!   N    = a / sqrt(1 - e^2 sin^2(lat))
//!   ENU  = R(lat0, lon0) (ECEF - ECEF0),  R rows: east, north, up at the origin
//! ```
//!
//! ECEF to geodetic uses Bowring's closed form refined by two fixed-point steps (sub-micrometre on
//! Earth's surface). Every value is f64: ECEF coordinates are ~6.4e6 m.

use nalgebra::{Matrix3, Vector3};

/// WGS84 semi-major axis, metres.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// A geodetic position (WGS84): latitude and longitude in degrees, ellipsoidal height in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geodetic {
    /// Latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Ellipsoidal height, m.
    pub h_m: f64,
}

fn e2() -> f64 {
    WGS84_F * (2.0 - WGS84_F)
}

/// ECEF position of a geodetic point.
pub fn ecef_from_geodetic(g: &Geodetic) -> Vector3<f64> {
    let (lat, lon) = (g.lat_deg.to_radians(), g.lon_deg.to_radians());
    let n = WGS84_A_M / (1.0 - e2() * lat.sin().powi(2)).sqrt();
    Vector3::new(
        (n + g.h_m) * lat.cos() * lon.cos(),
        (n + g.h_m) * lat.cos() * lon.sin(),
        (n * (1.0 - e2()) + g.h_m) * lat.sin(),
    )
}

/// Geodetic position of an ECEF point.
pub fn geodetic_from_ecef(p: &Vector3<f64>) -> Geodetic {
    let a = WGS84_A_M;
    let b = a * (1.0 - WGS84_F);
    let ep2 = (a * a - b * b) / (b * b);
    let r = (p.x * p.x + p.y * p.y).sqrt();
    let lon = p.y.atan2(p.x);
    let theta = (p.z * a).atan2(r * b);
    let mut lat = (p.z + ep2 * b * theta.sin().powi(3)).atan2(r - e2() * a * theta.cos().powi(3));
    let mut h = 0.0;
    for _ in 0..2 {
        let n = a / (1.0 - e2() * lat.sin().powi(2)).sqrt();
        h = if lat.cos().abs() > 1e-12 {
            r / lat.cos() - n
        } else {
            p.z.abs() - b
        };
        lat = p.z.atan2(r * (1.0 - e2() * n / (n + h)));
    }
    Geodetic {
        lat_deg: lat.to_degrees(),
        lon_deg: lon.to_degrees(),
        h_m: h,
    }
}

/// A local east-north-up frame anchored at a geodetic origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnuFrame {
    /// The frame's origin.
    pub origin: Geodetic,
    origin_ecef: Vector3<f64>,
    /// Rows: east, north, up unit vectors in ECEF.
    enu_from_ecef_rot: Matrix3<f64>,
}

impl EnuFrame {
    /// The ENU frame at `origin`.
    pub fn new(origin: Geodetic) -> EnuFrame {
        let (lat, lon) = (origin.lat_deg.to_radians(), origin.lon_deg.to_radians());
        let (sl, cl, so, co) = (lat.sin(), lat.cos(), lon.sin(), lon.cos());
        EnuFrame {
            origin,
            origin_ecef: ecef_from_geodetic(&origin),
            enu_from_ecef_rot: Matrix3::new(
                -so,
                co,
                0.0,
                -sl * co,
                -sl * so,
                cl,
                cl * co,
                cl * so,
                sl,
            ),
        }
    }

    /// ENU coordinates of a geodetic point, m.
    pub fn enu_from_geodetic(&self, g: &Geodetic) -> Vector3<f64> {
        self.enu_from_ecef_rot * (ecef_from_geodetic(g) - self.origin_ecef)
    }

    /// The geodetic point at ENU coordinates.
    pub fn geodetic_from_enu(&self, enu: &Vector3<f64>) -> Geodetic {
        geodetic_from_ecef(&(self.enu_from_ecef_rot.transpose() * enu + self.origin_ecef))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn geodetic_ecef_round_trip() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..1000 {
            let g = Geodetic {
                lat_deg: rng.gen_range(-89.9..89.9),
                lon_deg: rng.gen_range(-180.0..180.0),
                h_m: rng.gen_range(-100.0..9000.0),
            };
            let back = geodetic_from_ecef(&ecef_from_geodetic(&g));
            assert!(
                (back.lat_deg - g.lat_deg).abs() < 1e-11
                    && (back.lon_deg - g.lon_deg).abs() < 1e-11,
                "{g:?} {back:?}"
            );
            assert!((back.h_m - g.h_m).abs() < 1e-6);
        }
        // Known value: the equator at the prime meridian.
        let e = ecef_from_geodetic(&Geodetic {
            lat_deg: 0.0,
            lon_deg: 0.0,
            h_m: 0.0,
        });
        assert!((e - Vector3::new(WGS84_A_M, 0.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn enu_axes_point_east_north_up() {
        let f = EnuFrame::new(Geodetic {
            lat_deg: 39.65,
            lon_deg: -79.97,
            h_m: 290.0,
        });
        let north = f.enu_from_geodetic(&Geodetic {
            lat_deg: 39.65 + 1e-4,
            lon_deg: -79.97,
            h_m: 290.0,
        });
        assert!(
            north.y > 11.0 && north.x.abs() < 1e-6 && north.z.abs() < 1e-3,
            "{north}"
        );
        let east = f.enu_from_geodetic(&Geodetic {
            lat_deg: 39.65,
            lon_deg: -79.97 + 1e-4,
            h_m: 290.0,
        });
        assert!(east.x > 8.0 && east.y.abs() < 1e-3, "{east}");
        let p = Vector3::new(123.4, -56.7, 8.9);
        assert!((f.enu_from_geodetic(&f.geodetic_from_enu(&p)) - p).norm() < 1e-7);
    }
}
