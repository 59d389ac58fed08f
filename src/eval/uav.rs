//! Ground truth from a drone (UAV) trajectory table, made ready for [`super::twin::evaluate`]:
//! footprints in the scene's CRS on the scene clock, and which road users a camera shows when
//! there are no exact masks to say it.
//!
//! **Footprints.** A geo-trax table gives each vehicle's centre, length, width and class per
//! frame, but no heading and no height. The heading is the direction of motion: the chord of the
//! centre's path over a 1-second window about the sample (drone centres jitter by centimetres,
//! so a chord shorter than 1 m says nothing and the heading is carried from the nearest sample
//! that has one). A vehicle that never moves 1 m in a second has no heading at all; it is tracked
//! like the rest (its centre is known), but left out of the localization and dimension errors,
//! which need corners; so is a vehicle whose size the table leaves empty (its footprint takes the
//! class's typical size). Ground height and height are unknown (NaN); where a footprint must be
//! projected into a camera, the ground plane of the calibration and the class's typical height
//! stand in.
//!
//! **Visibility by projection.** Without the simulator's masks, whether a road user is "mostly
//! visible, not truncated" is decided from the truth itself: each road user's box (footprint,
//! height) is projected into the camera; it is truncated when a corner falls outside the image
//! (or behind the camera), not shown when the whole box does; its visible fraction is the part of
//! its projected hull that no nearer road user's hull covers (rasterised on a 4-pixel grid).
//! Boxes are larger than silhouettes, so this judges occlusion a little more harshly than the
//! masks do (a test measures how often the two agree).

use super::truth::{FrameTruth, LeftOut, ObjectRule};
use crate::boxes::truth::Truth;
use crate::calibration::Calibration;
use crate::domain::{FootprintSample, RoadUserClass, TrackId};
use crate::formats::geotrax::GeoTraxRow;
use crate::geometry::polygon::{convex_contains, convex_hull};
use nalgebra::{Point3, Vector2};
use std::collections::BTreeMap;

/// A UAV table as footprints.
#[derive(Clone, Debug, Default)]
pub struct UavTruth {
    /// The footprints, on the truth's clock.
    pub samples: Vec<FootprintSample>,
    /// Road users without a heading (never moved).
    pub heading_unknown: Vec<TrackId>,
    /// Road users without a length or width in the table.
    pub size_unknown: Vec<TrackId>,
}

/// Chords shorter than this say nothing about the heading, m.
pub const MIN_CHORD_M: f64 = 1.0;
/// Half the window over which the chord is taken, s.
pub const CHORD_HALF_WINDOW_S: f64 = 0.5;

/// `rows` with their centres already in the scene CRS (`xy[i]` for `rows[i]`), times as
/// `timestamp_s - clock_origin_s` (the scene clock, before any offset).
pub fn footprints(rows: &[GeoTraxRow], xy: &[[f64; 2]], clock_origin_s: f64) -> UavTruth {
    let mut by_id: BTreeMap<u64, Vec<usize>> = BTreeMap::new();
    for (i, r) in rows.iter().enumerate() {
        by_id.entry(r.id).or_default().push(i);
    }
    let mut out = UavTruth::default();
    for (id, mut idx) in by_id {
        idx.sort_by(|a, b| rows[*a].timestamp_s.total_cmp(&rows[*b].timestamp_s));
        let n = idx.len();
        let t: Vec<f64> = idx.iter().map(|&i| rows[i].timestamp_s).collect();
        let mut heading: Vec<Option<f64>> = vec![None; n];
        let (mut lo, mut hi) = (0, 0);
        for k in 0..n {
            while t[lo] < t[k] - CHORD_HALF_WINDOW_S - 1e-9 {
                lo += 1;
            }
            hi = hi.max(k);
            while hi + 1 < n && t[hi + 1] <= t[k] + CHORD_HALF_WINDOW_S + 1e-9 {
                hi += 1;
            }
            let (a, b) = (xy[idx[lo]], xy[idx[hi]]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            if dx.hypot(dy) >= MIN_CHORD_M {
                heading[k] = Some(dy.atan2(dx));
            }
        }
        // Carry headings to the samples without one: forward, then backward.
        let mut last = None;
        for h in heading.iter_mut() {
            match h {
                Some(v) => last = Some(*v),
                None => *h = last,
            }
        }
        let mut next = None;
        for h in heading.iter_mut().rev() {
            match h {
                Some(v) => next = Some(*v),
                None => *h = next,
            }
        }
        let tid = TrackId(id as u32);
        if heading.iter().all(Option::is_none) {
            out.heading_unknown.push(tid);
        }
        if idx
            .iter()
            .any(|&i| rows[i].length_m.is_none() || rows[i].width_m.is_none())
        {
            out.size_unknown.push(tid);
        }
        for (k, &i) in idx.iter().enumerate() {
            let r = &rows[i];
            let h = heading[k].unwrap_or(0.0);
            let typical = typical_size_m(r.class);
            let c = crate::export::footprint_ccw_from_front_left(
                nalgebra::Vector2::from(xy[i]),
                h,
                r.length_m.unwrap_or(typical[0]),
                r.width_m.unwrap_or(typical[1]),
            );
            out.samples.push(FootprintSample {
                time_s: r.timestamp_s - clock_origin_s,
                id: tid,
                class: r.class,
                corners_xy: c.map(|p| [p.x, p.y]),
                z: f64::NAN,
                height_m: f64::NAN,
            });
        }
    }
    out
}

/// A class's typical length, width and height (the box stage's size prior) where the truth has
/// none, m.
pub fn typical_size_m(class: RoadUserClass) -> [f64; 3] {
    crate::bodies::default_prior(class).map_or([4.5, 1.8, 1.5], |p| p.mean_m)
}

/// Raster cell of the visible-fraction estimate, px.
const CELL_PX: f64 = 4.0;

/// One camera's frames as [`FrameTruth`]s by projecting the truth's boxes (see the module's
/// description): `frame_count` frames at `fps` from `start_s`; a road user is an object when it
/// is in view, not truncated, at least `rule.min_visible` visible, at least `rule.min_area_px`
/// and within the tracker's range.
#[allow(clippy::too_many_arguments)]
pub fn frames_from_projection(
    camera: usize,
    cal: &Calibration,
    truth: &Truth,
    (start_s, fps, frame_count): (f64, f64, u32),
    tracker: &crate::tracking::TrackerOptions,
    rule: &ObjectRule,
    left_out: &mut LeftOut,
) -> Vec<FrameTruth> {
    let (w, h) = (
        cal.camera.intrinsics.width_px as f64,
        cal.camera.intrinsics.height_px as f64,
    );
    let off = cal.world_offset;
    let centre = cal.camera.center_in_world();
    let ids: Vec<TrackId> = truth.ids().collect();
    let mut out = Vec::with_capacity(frame_count as usize);
    for f in 0..frame_count {
        let t = start_s + f as f64 / fps;
        // Each present road user's projected hull, whether it is cut, its distance.
        struct Seen {
            id: TrackId,
            hull: Vec<Vector2<f64>>,
            cut: bool,
            depth: f64,
            sigma: f64,
        }
        let mut seen = Vec::new();
        let mut present = 0;
        for &id in &ids {
            let Some(s) = truth.at(id, t) else { continue };
            present += 1;
            let c = s.center_xy();
            let (cx, cy) = (c[0] - off.x, c[1] - off.y);
            let z0 = if s.z.is_finite() {
                s.z - off.z
            } else {
                cal.plane.z_at(cx, cy)
            };
            let height = if s.height_m.is_finite() {
                s.height_m
            } else {
                typical_size_m(s.class)[2]
            };
            let mut pts = Vec::with_capacity(8);
            let mut cut = false;
            let mut inside = 0;
            for p in &s.corners_xy {
                for z in [z0, z0 + height] {
                    match cal
                        .camera
                        .project(&Point3::new(p[0] - off.x, p[1] - off.y, z))
                    {
                        Some(px) => {
                            if px.x >= 0.0 && px.y >= 0.0 && px.x < w && px.y < h {
                                inside += 1;
                            } else {
                                cut = true;
                            }
                            pts.push(px);
                        }
                        None => cut = true,
                    }
                }
            }
            if inside == 0 || pts.len() < 3 {
                continue;
            }
            let hull = convex_hull(&pts);
            let depth = (Point3::new(cx, cy, z0) - centre).norm();
            let sigma = crate::tracking::largest_sigma_m(&crate::tracking::position_covariance(
                &cal.image_from_ground,
                Vector2::new(cx, cy),
                tracker.pixel_sigma_px,
                tracker.min_position_sigma_m,
            ));
            seen.push(Seen {
                id,
                hull,
                cut,
                depth,
                sigma,
            });
        }
        left_out.not_shown += present - seen.len();
        let mut shown = Vec::with_capacity(seen.len());
        for a in &seen {
            let (mut own, mut free) = (0u64, 0u64);
            let (x0, x1, y0, y1) = a.hull.iter().fold(
                (f64::MAX, f64::MIN, f64::MAX, f64::MIN),
                |(x0, x1, y0, y1), p| (x0.min(p.x), x1.max(p.x), y0.min(p.y), y1.max(p.y)),
            );
            let nearer: Vec<&Seen> = seen
                .iter()
                .filter(|b| b.depth < a.depth && b.id != a.id)
                .collect();
            let mut y = y0.max(0.0) + CELL_PX / 2.0;
            while y < y1.min(h) {
                let mut x = x0.max(0.0) + CELL_PX / 2.0;
                while x < x1.min(w) {
                    let p = Vector2::new(x, y);
                    if convex_contains(&a.hull, p) {
                        own += 1;
                        if !nearer.iter().any(|b| convex_contains(&b.hull, p)) {
                            free += 1;
                        }
                    }
                    x += CELL_PX;
                }
                y += CELL_PX;
            }
            let area_px = own as f64 * CELL_PX * CELL_PX;
            let visible = if own > 0 {
                free as f64 / own as f64
            } else {
                0.0
            };
            let ok = rule.judge(
                (visible, a.cut, area_px),
                (a.sigma, tracker.max_position_sigma_m),
                left_out,
            );
            shown.push((a.id, ok));
        }
        out.push(FrameTruth {
            camera,
            frame: f,
            time_s: t,
            shown,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(id: u64, t: f64, x: f64, y: f64) -> (GeoTraxRow, [f64; 2]) {
        (
            GeoTraxRow {
                id,
                timestamp_s: 1000.0 + t,
                frame: None,
                lat_deg: 0.0,
                lon_deg: 0.0,
                local_xy: None,
                length_m: Some(4.0),
                width_m: Some(2.0),
                class: RoadUserClass::Car,
                speed_kmh: None,
            },
            [x, y],
        )
    }

    #[test]
    fn headings_follow_the_motion_and_a_parked_car_has_none() {
        let mut v = Vec::new();
        // Car 1 drives north-east at 5 m/s for 2 s after standing 1 s; car 2 never moves.
        for k in 0..=90 {
            let t = k as f64 / 30.0;
            let d = (t - 1.0).max(0.0) * 5.0 / 2f64.sqrt();
            v.push(row(1, t, 10.0 + d, 20.0 + d));
            v.push(row(2, t, 50.0 + 0.01 * (k % 3) as f64, 0.0));
        }
        let (rows, xy): (Vec<_>, Vec<_>) = v.into_iter().unzip();
        let u = footprints(&rows, &xy, 1000.0);
        assert_eq!(u.heading_unknown, vec![TrackId(2)]);
        let truth = Truth::new(&u.samples);
        for t in [0.0, 0.5, 1.5, 3.0] {
            let s = truth.at(TrackId(1), t).unwrap();
            let h = crate::boxes::truth::heading(&s);
            assert!((h - std::f64::consts::FRAC_PI_4).abs() < 1e-9, "t {t}: {h}");
            let (l, w) = crate::boxes::truth::size(&s);
            assert!((l - 4.0).abs() < 1e-9 && (w - 2.0).abs() < 1e-9);
        }
        assert_eq!(truth.at(TrackId(1), 0.0).unwrap().time_s, 0.0);
    }
}
