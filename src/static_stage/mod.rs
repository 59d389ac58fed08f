//! The static stage (once per site): the world frame the twin lives in, and (next) the
//! georegistration of the site's point cloud and its ground model.
//!
//! Everything internal is in a local east-north-up frame whose geodetic origin is stored, in f64
//! at every boundary (UTM northings lose centimetres in f32), so that every output can also give
//! latitude and longitude.

pub mod cache;
pub mod check;
pub mod crs;
pub mod ground;
pub mod pipeline;
pub mod register;
