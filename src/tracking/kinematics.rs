//! A finished track's motion: the smoothed (offline) or filtered (live) state at every step,
//! speed, acceleration, heading and yaw rate, and the 1-second speed samples of Chen et al.
//! (2023): the per-frame speeds of each whole second averaged.

use super::filter::{rts_smooth, FilteredStep, OMEGA, PSI, V};
use super::Track;
use crate::domain::{RoadUserClass, TrackId};
use nalgebra::Vector2;

/// Offline (smoothed over the whole track) or live (the causal filter's estimates).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Smoothing {
    /// Rauch-Tung-Striebel over the whole track.
    #[default]
    Rts,
    /// The filter's estimate at each step, as a live system has it.
    Causal,
}

/// One road user at one camera frame.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackPoint {
    pub time_s: f64,
    pub camera: usize,
    pub frame: u32,
    /// Footprint centre, world x, y.
    pub center_xy: Vector2<f64>,
    pub z: f64,
    /// Direction of travel (the box's length axis when standing), rad counter-clockwise from x.
    pub heading_rad: f64,
    pub speed_mps: f64,
    pub accel_mps2: f64,
    pub yaw_rate_rad_s: f64,
    /// No detection here: the motion model bridged a gap.
    pub interpolated: bool,
    /// The detection's instance in its frame, when measured.
    pub instance: Option<usize>,
}

/// A road user's whole trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub id: TrackId,
    pub class: RoadUserClass,
    /// Length, width, height, m.
    pub size_m: [f64; 3],
    /// Cameras that measured it, by index, in order of first measurement.
    pub cameras: Vec<usize>,
    pub points: Vec<TrackPoint>,
}

impl Trajectory {
    /// The footprint centre at scene time `t_s`, linearly interpolated between the two points
    /// around it (points of several cameras interleave); `None` outside the trajectory.
    pub fn center_at(&self, t_s: f64) -> Option<Vector2<f64>> {
        let p = &self.points;
        let k = p.partition_point(|q| q.time_s < t_s);
        if k < p.len() && (p[k].time_s - t_s).abs() < 1e-9 {
            return Some(p[k].center_xy);
        }
        if k == 0 || k == p.len() {
            return None;
        }
        let (a, b) = (&p[k - 1], &p[k]);
        let f = (t_s - a.time_s) / (b.time_s - a.time_s);
        Some(a.center_xy + (b.center_xy - a.center_xy) * f)
    }

    /// Path length along the footprint centres, m.
    pub fn path_length_m(&self) -> f64 {
        self.points
            .windows(2)
            .map(|w| (w[1].center_xy - w[0].center_xy).norm())
            .sum()
    }
}

/// Half-width of the window over which acceleration is the slope of the speed, s.
pub const ACCEL_HALF_WINDOW_S: f64 = 0.25;

/// The trajectory of a confirmed track: steps after its last measurement are dropped (the
/// prediction into nowhere after a road user left), gaps inside are kept and marked
/// `interpolated`.
pub fn trajectory(track: &Track, smoothing: Smoothing) -> Option<Trajectory> {
    let id = track.id?;
    let last = track.steps.iter().rposition(|s| s.measured)?;
    let steps = &track.steps[..=last];
    let filtered: Vec<FilteredStep> = steps.iter().map(|s| s.filtered).collect();
    let mut est = match smoothing {
        Smoothing::Rts => rts_smooth(&filtered),
        Smoothing::Causal => filtered.iter().map(|f| f.filtered).collect(),
    };
    // Speeds are reported as magnitudes, the heading as the direction of motion (the filter's
    // convention after each update): the smoother can come out with a negative speed along
    // the opposite heading (a pedestrian, whose heading is not measured; a stop), the same
    // motion described from the other end.
    for e in est.iter_mut().filter(|e| e.x[V] < 0.0) {
        e.flip();
    }
    let times: Vec<f64> = steps.iter().map(|s| s.time_s).collect();
    let speeds: Vec<f64> = est.iter().map(|e| e.x[V]).collect();
    let mut points = Vec::with_capacity(steps.len());
    for (k, (s, e)) in steps.iter().zip(&est).enumerate() {
        let accel = slope(&times, &speeds, k, ACCEL_HALF_WINDOW_S, smoothing);
        points.push(TrackPoint {
            time_s: s.time_s,
            camera: s.camera,
            frame: s.frame,
            center_xy: e.position(),
            z: track.z,
            heading_rad: e.x[PSI],
            speed_mps: e.x[V],
            accel_mps2: accel,
            yaw_rate_rad_s: e.x[OMEGA],
            interpolated: !s.measured,
            instance: s.instance,
        });
    }
    Some(Trajectory {
        id,
        class: track.class(),
        size_m: track.size_m(),
        cameras: track.cameras.clone(),
        points,
    })
}

/// Least-squares slope of `y` over `t` in a window around `k` (before and after it offline,
/// before it only when live).
fn slope(t: &[f64], y: &[f64], k: usize, half_s: f64, smoothing: Smoothing) -> f64 {
    let hi = match smoothing {
        Smoothing::Rts => t[k] + half_s,
        Smoothing::Causal => t[k],
    };
    let lo = match smoothing {
        Smoothing::Rts => t[k] - half_s,
        Smoothing::Causal => t[k] - 2.0 * half_s,
    };
    let idx: Vec<usize> = (0..t.len()).filter(|&i| t[i] >= lo && t[i] <= hi).collect();
    if idx.len() < 2 {
        return 0.0;
    }
    let n = idx.len() as f64;
    let mt = idx.iter().map(|&i| t[i]).sum::<f64>() / n;
    let my = idx.iter().map(|&i| y[i]).sum::<f64>() / n;
    let (mut sty, mut stt) = (0.0, 0.0);
    for &i in &idx {
        sty += (t[i] - mt) * (y[i] - my);
        stt += (t[i] - mt).powi(2);
    }
    if stt > 0.0 {
        sty / stt
    } else {
        0.0
    }
}

/// One second of a road user's speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SecondSample {
    /// The second `[start_s, start_s + 1)` on the scene clock (whole seconds).
    pub start_s: f64,
    pub speed_mps: f64,
    /// Steps averaged.
    pub count: usize,
}

/// Chen et al.'s 1-second speeds: the mean of the per-step speeds in each whole second of the
/// scene clock that the trajectory covers from its first tenth to its last tenth (a second only
/// partly seen is left out).
pub fn one_second_speeds(points: &[TrackPoint]) -> Vec<SecondSample> {
    let (Some(first), Some(last)) = (points.first(), points.last()) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let mut s = first.time_s.floor();
    while s + 1.0 <= last.time_s + 0.1 {
        let covered = first.time_s <= s + 0.1 && last.time_s >= s + 0.9;
        if covered {
            let v: Vec<f64> = points
                .iter()
                .filter(|p| p.time_s >= s && p.time_s < s + 1.0)
                .map(|p| p.speed_mps)
                .collect();
            if !v.is_empty() {
                out.push(SecondSample {
                    start_s: s,
                    speed_mps: v.iter().sum::<f64>() / v.len() as f64,
                    count: v.len(),
                });
            }
        }
        s += 1.0;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(t: f64, v: f64) -> TrackPoint {
        TrackPoint {
            time_s: t,
            camera: 0,
            frame: 0,
            center_xy: Vector2::zeros(),
            z: 0.0,
            heading_rad: 0.0,
            speed_mps: v,
            accel_mps2: 0.0,
            yaw_rate_rad_s: 0.0,
            interpolated: false,
            instance: None,
        }
    }

    #[test]
    fn one_second_samples_average_whole_seconds() {
        // 10 Hz from 0.35 s to 3.05 s, speed = 2 t: the second [0, 1) is only partly seen.
        let pts: Vec<TrackPoint> = (0..28)
            .map(|k| 0.35 + k as f64 * 0.1)
            .map(|t| pt(t, 2.0 * t))
            .collect();
        let s = one_second_speeds(&pts);
        let starts: Vec<f64> = s.iter().map(|x| x.start_s).collect();
        assert_eq!(starts, vec![1.0, 2.0]);
        // Mean of 2 t over t = 1.05 .. 1.95: 3.0.
        assert!((s[0].speed_mps - 3.0).abs() < 1e-9, "{:?}", s[0]);
        assert_eq!(s[0].count, 10);
    }

    #[test]
    fn slope_of_a_line() {
        let t: Vec<f64> = (0..20).map(|k| k as f64 * 0.05).collect();
        let y: Vec<f64> = t.iter().map(|t| 3.0 - 1.5 * t).collect();
        for k in [0, 10, 19] {
            assert!((slope(&t, &y, k, 0.25, Smoothing::Rts) + 1.5).abs() < 1e-9);
            assert!(k == 0 || (slope(&t, &y, k, 0.25, Smoothing::Causal) + 1.5).abs() < 1e-9);
        }
    }
}
