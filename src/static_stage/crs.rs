//! The scene's world frame: a CRS (any EPSG projected CRS, EPSG:4326, or "local") and the local
//! ENU frame anchored at a point of it.
//!
//! CRS <-> geodetic (WGS 84) goes through PROJ (the system library, Debian's PROJ 9.1, via the
//! `proj` crate); geodetic <-> ENU is our own WGS 84 math (`geometry::geodesy`). PROJ normalises
//! axis order to (easting, northing) / (longitude, latitude). Heights: CRS z is taken as the
//! ellipsoidal height; no geoid model is applied (a constant geoid offset over a site changes
//! nothing in the local frame but its origin height).

use crate::geometry::geodesy::{EnuFrame, Geodetic};
use nalgebra::Vector3;
use proj::Proj;
use thiserror::Error;

/// Errors of the world frame.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CrsError {
    /// PROJ cannot build the transformation.
    #[error("PROJ cannot build a transformation from {from} to {to}: {message}")]
    Create {
        /// The source CRS.
        from: String,
        /// The target CRS.
        to: String,
        /// PROJ's message.
        message: String,
    },
    /// PROJ cannot convert a point.
    #[error("PROJ cannot convert ({x}, {y}) from {from}: {message}")]
    Convert {
        /// The point's x.
        x: f64,
        /// The point's y.
        y: f64,
        /// Its CRS.
        from: String,
        /// PROJ's message.
        message: String,
    },
    /// `crs = "local"` without an `origin`.
    #[error("crs = \"local\" needs an origin = [lat_deg, lon_deg, h_m] to give latitudes and longitudes")]
    LocalWithoutOrigin,
}

/// A CRS, its conversions to and from WGS 84, and a local ENU frame.
pub struct WorldFrame {
    /// `EPSG:<code>` or `local`.
    pub crs: String,
    to_wgs84: Option<Proj>,
    from_wgs84: Option<Proj>,
    /// The local ENU frame; its origin is `enu_origin_in_crs`.
    pub enu: EnuFrame,
    /// The ENU origin in CRS coordinates.
    pub enu_origin_in_crs: [f64; 3],
}

fn make(from: &str, to: &str) -> Result<Proj, CrsError> {
    Proj::new_known_crs(from, to, None).map_err(|e| CrsError::Create {
        from: from.into(),
        to: to.into(),
        message: e.to_string(),
    })
}

impl WorldFrame {
    /// A frame for an EPSG CRS with its ENU origin at `anchor_in_crs`.
    pub fn epsg(crs: &str, anchor_in_crs: [f64; 3]) -> Result<WorldFrame, CrsError> {
        let to = make(crs, "EPSG:4326")?;
        let from = make("EPSG:4326", crs)?;
        let (lon, lat) = to
            .convert((anchor_in_crs[0], anchor_in_crs[1]))
            .map_err(|e| CrsError::Convert {
                x: anchor_in_crs[0],
                y: anchor_in_crs[1],
                from: crs.into(),
                message: e.to_string(),
            })?;
        let origin = Geodetic {
            lat_deg: lat,
            lon_deg: lon,
            h_m: anchor_in_crs[2],
        };
        Ok(WorldFrame {
            crs: crs.into(),
            to_wgs84: Some(to),
            from_wgs84: Some(from),
            enu: EnuFrame::new(origin),
            enu_origin_in_crs: anchor_in_crs,
        })
    }

    /// A `crs = "local"` frame: world coordinates are already ENU metres about `origin`.
    pub fn local(origin: Option<[f64; 3]>) -> Result<WorldFrame, CrsError> {
        let [lat, lon, h] = origin.ok_or(CrsError::LocalWithoutOrigin)?;
        Ok(WorldFrame {
            crs: "local".into(),
            to_wgs84: None,
            from_wgs84: None,
            enu: EnuFrame::new(Geodetic {
                lat_deg: lat,
                lon_deg: lon,
                h_m: h,
            }),
            enu_origin_in_crs: [0.0; 3],
        })
    }

    /// Geodetic (WGS 84) position of a CRS point.
    pub fn geodetic_from_crs(&self, p: [f64; 3]) -> Result<Geodetic, CrsError> {
        match &self.to_wgs84 {
            None => Ok(self.enu.geodetic_from_enu(&Vector3::from(p))),
            Some(t) => {
                let (lon, lat) = t.convert((p[0], p[1])).map_err(|e| CrsError::Convert {
                    x: p[0],
                    y: p[1],
                    from: self.crs.clone(),
                    message: e.to_string(),
                })?;
                Ok(Geodetic {
                    lat_deg: lat,
                    lon_deg: lon,
                    h_m: p[2],
                })
            }
        }
    }

    /// CRS position of a geodetic point.
    pub fn crs_from_geodetic(&self, g: &Geodetic) -> Result<[f64; 3], CrsError> {
        match &self.from_wgs84 {
            None => Ok(self.enu.enu_from_geodetic(g).into()),
            Some(t) => {
                let (x, y) = t
                    .convert((g.lon_deg, g.lat_deg))
                    .map_err(|e| CrsError::Convert {
                        x: g.lon_deg,
                        y: g.lat_deg,
                        from: "EPSG:4326".into(),
                        message: e.to_string(),
                    })?;
                Ok([x, y, g.h_m])
            }
        }
    }

    /// Local ENU position of a CRS point.
    pub fn enu_from_crs(&self, p: [f64; 3]) -> Result<Vector3<f64>, CrsError> {
        if self.to_wgs84.is_none() {
            return Ok(Vector3::from(p));
        }
        Ok(self.enu.enu_from_geodetic(&self.geodetic_from_crs(p)?))
    }

    /// Local ENU positions of many CRS points, in place (one PROJ call for the whole batch
    /// instead of one per point: ~10x faster on millions of points).
    pub fn enu_from_crs_batch(&self, points: &mut [[f64; 3]]) -> Result<(), CrsError> {
        let Some(t) = &self.to_wgs84 else {
            return Ok(());
        };
        for chunk in points.chunks_mut(1 << 16) {
            let mut xy: Vec<(f64, f64)> = chunk.iter().map(|p| (p[0], p[1])).collect();
            t.convert_array(&mut xy).map_err(|e| CrsError::Convert {
                x: chunk[0][0],
                y: chunk[0][1],
                from: self.crs.clone(),
                message: e.to_string(),
            })?;
            for (p, (lon, lat)) in chunk.iter_mut().zip(xy) {
                let g = Geodetic {
                    lat_deg: lat,
                    lon_deg: lon,
                    h_m: p[2],
                };
                *p = self.enu.enu_from_geodetic(&g).into();
            }
        }
        Ok(())
    }

    /// CRS position of a local ENU point.
    pub fn crs_from_enu(&self, e: &Vector3<f64>) -> Result<[f64; 3], CrsError> {
        if self.to_wgs84.is_none() {
            return Ok((*e).into());
        }
        self.crs_from_geodetic(&self.enu.geodetic_from_enu(e))
    }
}

/// A converter between two CRSs (for inputs such as drone tables in another CRS).
pub struct CrsConverter {
    from: String,
    proj: Proj,
}

impl CrsConverter {
    /// A converter from CRS `from` to CRS `to` (EPSG codes or PROJ strings).
    pub fn new(from: &str, to: &str) -> Result<CrsConverter, CrsError> {
        Ok(CrsConverter {
            from: from.into(),
            proj: make(from, to)?,
        })
    }
    /// Converts (x, y) in axis order easting/northing or longitude/latitude.
    pub fn convert(&self, x: f64, y: f64) -> Result<(f64, f64), CrsError> {
        self.proj.convert((x, y)).map_err(|e| CrsError::Convert {
            x,
            y,
            from: self.from.clone(),
            message: e.to_string(),
        })
    }
}
