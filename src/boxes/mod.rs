//! The box stage (issue 6, in progress): per road-user instance, a 3D box from its mask and the
//! camera's calibration, rectified and lifted to the world.
//!
//! 1. **Silhouette hull**: the convex hull of the mask's outline, each outline pixel taken as a
//!    square of half-size 0.25 px about its centre (the hull of pixel centres lies inside the
//!    true outline by 0 to 0.7 px along its normal, the hull of whole pixel squares outside by
//!    the complement; the quarter-pixel squares split the difference), undistorted to ideal
//!    pixels.
//! 2. **Construction** ([`crate::geometry::box3d`]): the box of the road user's heading (its
//!    track's, else the calibration's traffic direction) fitted to the six tangent lines. Without
//!    a track heading, if the outline does not match the silhouette (a turning road user),
//!    headings are searched.
//! 3. **Class**: the instance's, or from the measured size ([`class_from_size`]).
//! 4. **Rectification** by the class's scales (Table 1 defaults).
//! 5. **Lifting**: the footprint in the calibration's frame, its corners on the ground plane,
//!    the world offset added back. The bottom is taken horizontal at the plane's height under the
//!    first ground point, then under the fitted centre (a tilt of a few per cent moves the corners
//!    by millimetres).
//! 6. **Flags** instead of silent measurements: the mask touches the image border, touches
//!    another road user's mask or is a blob the mask source could not split (occlusion), or no
//!    box explains the silhouette well.

use crate::calibration::Calibration;
use crate::domain::RoadUserClass;
use crate::geometry::box3d::{
    construct_box, construct_box_any_heading, outline_distance_px, rectify, BoxError, BoxFit,
    GroundBox, RectifyScales,
};
use crate::geometry::polygon::convex_hull;
use crate::masks::{Instance, Provenance};
use nalgebra::{Matrix4, Vector2};

/// Table 1 of Lu & Dai (2023): (width `s_x`, length `s_y`) per class.
pub fn table1_scales(class: RoadUserClass) -> RectifyScales {
    let (width, length) = match class {
        RoadUserClass::Car => (1.05, 1.15),
        RoadUserClass::Bus | RoadUserClass::Truck => (1.05, 1.08),
        RoadUserClass::Pedestrian => (1.20, 1.20),
        RoadUserClass::Bicyclist | RoadUserClass::Motorcyclist => (1.20, 1.10),
    };
    RectifyScales { width, length }
}

/// Settings of the box stage.
#[derive(Clone, Debug)]
pub struct BoxOptions {
    /// Starting sizes (length, width, height) for the fit.
    pub templates: Vec<[f64; 3]>,
    /// Rectification scales per class, in [`RoadUserClass::ALL`] order.
    pub scales: [RectifyScales; 6],
    /// Without a track heading, an outline further than `max_outline_px + max_outline_rel x`
    /// the silhouette's diagonal from it (RMS, pixels) triggers the heading search; after the
    /// search, the `PoorFit` flag. Road users are not boxes (rounded ends, a narrower cabin, a
    /// rider above two wheels): their outlines stay a few per cent off the best box.
    pub max_outline_px: f64,
    pub max_outline_rel: f64,
}

impl Default for BoxOptions {
    fn default() -> Self {
        BoxOptions {
            templates: vec![
                [0.6, 0.6, 1.7],
                [1.8, 0.7, 1.7],
                [4.5, 1.8, 1.5],
                [12.0, 2.5, 3.2],
            ],
            scales: RoadUserClass::ALL.map(table1_scales),
            max_outline_px: 2.0,
            max_outline_rel: 0.06,
        }
    }
}

/// Why a box should not be trusted as measured.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BoxFlag {
    /// The mask touches the image border (the road user is truncated).
    TouchesBorder,
    /// The mask touches another road user's, or is a blob that may hold several.
    Occluded,
    /// No box explains the silhouette (outline distance in pixels).
    PoorFit { outline_px: f64 },
}

/// Where the class came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClassSource {
    MaskSource,
    Size,
}

/// One road user's box.
#[derive(Clone, Debug, PartialEq)]
pub struct RoadUserBox {
    pub class: RoadUserClass,
    pub class_source: ClassSource,
    /// The rectified box in the calibration's frame (world minus its offset).
    pub ground_box: GroundBox,
    /// The box as constructed, before rectification.
    pub constructed: GroundBox,
    /// Footprint corners in the world CRS (x, y, z), in [`GroundBox::corners`] order.
    pub footprint_world: [[f64; 3]; 4],
    pub fit_rms_px: f64,
    pub outline_px: f64,
    pub heading_searched: bool,
    pub flags: Vec<BoxFlag>,
}

/// The class of a road user of unknown class from its measured size. Thresholds from the
/// simulator's and the paper's size ranges: footprints under 1.2 x 1.2 m are pedestrians;
/// under 2.6 x 1.3 m two-wheelers (bicyclists below 1.95 m of length, motorcyclists above:
/// the weakest split here, speed will tell them apart better); up to 6.2 m cars; longer ones
/// buses when at least 9.5 m long and 2.8 m high, trucks otherwise.
pub fn class_from_size(length_m: f64, width_m: f64, height_m: f64) -> RoadUserClass {
    let (l, w) = (length_m.max(width_m), length_m.min(width_m));
    if l <= 1.2 && w <= 1.2 {
        RoadUserClass::Pedestrian
    } else if l <= 2.6 && w <= 1.3 {
        if l < 1.95 {
            RoadUserClass::Bicyclist
        } else {
            RoadUserClass::Motorcyclist
        }
    } else if l <= 6.2 {
        RoadUserClass::Car
    } else if l >= 9.5 && height_m >= 2.8 {
        RoadUserClass::Bus
    } else {
        RoadUserClass::Truck
    }
}

/// The silhouette hull of a mask in ideal pixels (see the module comment); `None` when a
/// boundary pixel cannot be undistorted.
pub fn silhouette_hull(inst: &Instance, cal: &Calibration) -> Option<Vec<Vector2<f64>>> {
    let b = inst.bbox();
    let rows = (b.y1 - b.y0 + 1) as usize;
    let mut span = vec![(u32::MAX, 0u32); rows];
    for (x, y) in inst.mask.pixels() {
        let s = &mut span[(y - b.y0) as usize];
        s.0 = s.0.min(x);
        s.1 = s.1.max(x);
    }
    let k = &cal.camera.intrinsics;
    let mut pts = Vec::with_capacity(8 * rows);
    for (r, &(lo, hi)) in span.iter().enumerate() {
        if lo == u32::MAX {
            continue;
        }
        let y = (b.y0 as usize + r) as f64;
        for x in [lo as f64, hi as f64] {
            for (dx, dy) in [(-0.25, -0.25), (0.25, -0.25), (0.25, 0.25), (-0.25, 0.25)] {
                let n = k.normalized_from_px(Vector2::new(x + dx, y + dy)).ok()?;
                pts.push(Vector2::new(
                    k.fx_px * n.x + k.cx_px,
                    k.fy_px * n.y + k.cy_px,
                ));
            }
        }
    }
    Some(convex_hull(&pts))
}

/// The camera as the box geometry wants it: ideal pixels from a frame whose ground is `z = 0`
/// at height `z0` of the calibration's frame.
fn image_from_ground(cal: &Calibration, z0: f64) -> nalgebra::Matrix3x4<f64> {
    let mut t = Matrix4::identity();
    t[(2, 3)] = z0;
    cal.image_from_world() * t
}

/// Whether two masks touch (share a pixel or are 8-neighbours).
fn touches(a: &Instance, b: &Instance) -> bool {
    let (p, q) = (a.bbox(), b.bbox());
    if p.x0 > q.x1 + 1 || q.x0 > p.x1 + 1 || p.y0 > q.y1 + 1 || q.y0 > p.y1 + 1 {
        return false;
    }
    a.mask.pixels().any(|(x, y)| {
        (x.saturating_sub(1)..=x + 1)
            .any(|u| (y.saturating_sub(1)..=y + 1).any(|v| b.mask.get(u, v)))
    })
}

/// The box of instance `index` of a frame's `instances`. `heading_rad` is the road user's own
/// heading (from its track) in the calibration's frame, else the traffic direction is used.
/// `ground_z_world` is the height of the ground under the road user (world CRS) when a height
/// field gives it (a pedestrian on a sidewalk stands a curb above the road plane: lifted onto the
/// road plane, its feet land 0.15 m x range / camera height too far away); else the
/// calibration's ground plane is used.
pub fn box_of(
    instances: &[Instance],
    index: usize,
    cal: &Calibration,
    heading_rad: Option<f64>,
    ground_z_world: Option<f64>,
    opts: &BoxOptions,
) -> Result<RoadUserBox, BoxError> {
    let inst = &instances[index];
    let hull = silhouette_hull(inst, cal).ok_or(BoxError::TooFewPoints)?;
    let heading = heading_rad.unwrap_or(cal.traffic_heading_rad);
    let cam = cal.camera.center_in_world();
    let cam_xy = Vector2::new(cam.x, cam.y);
    // The plane's height under the lowest silhouette point, then under the fitted centre.
    let low = hull
        .iter()
        .max_by(|a, b| a.y.total_cmp(&b.y))
        .ok_or(BoxError::TooFewPoints)?;
    let z_first = cal
        .ground_from_ideal_px(*low)
        .map(|g| g.z)
        .unwrap_or(cal.plane.c);
    let diag = {
        let (mut lo, mut hi) = (hull[0], hull[0]);
        for p in &hull {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (hi - lo).norm()
    };
    let limit = opts.max_outline_px + opts.max_outline_rel * diag;
    let fit_at = |z0: f64| -> Result<(BoxFit, f64, bool), BoxError> {
        let p = image_from_ground(cal, z0);
        let fit = construct_box(&p, &hull, heading, cam_xy, &opts.templates)?;
        let outline = outline_distance_px(&p, &fit.ground_box, &hull).unwrap_or(f64::INFINITY);
        if outline <= limit || heading_rad.is_some() {
            return Ok((fit, outline, false));
        }
        let any = construct_box_any_heading(&p, &hull, cam_xy, &opts.templates)?;
        let o2 = outline_distance_px(&p, &any.ground_box, &hull).unwrap_or(f64::INFINITY);
        Ok(if o2 < outline {
            (any, o2, true)
        } else {
            (fit, outline, false)
        })
    };
    let z_given = ground_z_world.map(|z| z - cal.world_offset.z);
    let (first, _, _) = fit_at(z_given.unwrap_or(z_first))?;
    let c = first.ground_box.center;
    let z0 = z_given.unwrap_or_else(|| cal.plane.z_at(c.x, c.y));
    let (fit, outline_px, searched) = fit_at(z0)?;
    let gb = fit.ground_box;
    let (class, class_source) = match inst.class {
        Some(c) => (c, ClassSource::MaskSource),
        None => (
            class_from_size(gb.length_m, gb.width_m, gb.height_m),
            ClassSource::Size,
        ),
    };
    let k = RoadUserClass::ALL
        .iter()
        .position(|c| *c == class)
        .unwrap_or(0);
    let rect = rectify(&gb, opts.scales[k]);
    let off = cal.world_offset;
    let corners = rect.corners();
    let footprint_world = [0, 1, 2, 3].map(|i| {
        let p = corners[i];
        let z = z_given.unwrap_or_else(|| cal.plane.z_at(p.x, p.y));
        [p.x + off.x, p.y + off.y, z + off.z]
    });
    let mut flags = Vec::new();
    let (w, h) = (
        cal.camera.intrinsics.width_px,
        cal.camera.intrinsics.height_px,
    );
    let b = inst.bbox();
    if b.x0 == 0 || b.y0 == 0 || b.x1 + 1 >= w || b.y1 + 1 >= h {
        flags.push(BoxFlag::TouchesBorder);
    }
    if inst.provenance == Provenance::Unsplit
        || instances
            .iter()
            .enumerate()
            .any(|(j, o)| j != index && touches(inst, o))
    {
        flags.push(BoxFlag::Occluded);
    }
    if outline_px > limit {
        flags.push(BoxFlag::PoorFit { outline_px });
    }
    Ok(RoadUserBox {
        class,
        class_source,
        ground_box: rect,
        constructed: gb,
        footprint_world,
        fit_rms_px: fit.rms_px,
        outline_px,
        heading_searched: searched,
        flags,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_give_classes() {
        assert_eq!(class_from_size(0.6, 0.5, 1.7), RoadUserClass::Pedestrian);
        assert_eq!(class_from_size(1.8, 0.6, 1.7), RoadUserClass::Bicyclist);
        assert_eq!(class_from_size(2.2, 0.8, 1.5), RoadUserClass::Motorcyclist);
        assert_eq!(class_from_size(4.6, 1.8, 1.5), RoadUserClass::Car);
        assert_eq!(class_from_size(1.8, 4.6, 1.5), RoadUserClass::Car);
        assert_eq!(class_from_size(12.0, 2.5, 3.2), RoadUserClass::Bus);
        assert_eq!(class_from_size(8.0, 2.5, 3.4), RoadUserClass::Truck);
        assert_eq!(
            table1_scales(RoadUserClass::Car),
            RectifyScales {
                width: 1.05,
                length: 1.15
            }
        );
    }
}
