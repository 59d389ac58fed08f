//! Masks' edges re-decided at full resolution.
//!
//! The background model finds road users at half resolution (less noise, a quarter of the
//! work), but a processing pixel on a road user's outline covers both: it is foreground when the
//! part it covers differs enough, and brought back to full size it claims all four of its full
//! pixels. Against the simulator's exact masks (seed 3), most of the IoU a mask lost was a
//! one-pixel ring around it (pedestrians' mean IoU 0.715; 0.880 without that ring's errors).
//!
//! So each mask's edge band (its pixels within `radius` of the outside, and the outside
//! pixels within `radius` of it) is decided again, pixel by pixel, against a full-resolution
//! background ([`FullBackground`]): a pixel is background when it matches the background's
//! brightness (luma within `threshold_dn`, which the background model sets to 9 DN or 3.5 times
//! the noise the background measures, [`FullBackground::noise_sigma_dn`], whichever is larger;
//! chroma counts at 1/30, JPEG halves its resolution) or
//! is a darker copy of it (a shadow: the brightness ratio in `[tau, 1]` and the colour
//! distortion small, the test MOG2 applies). Pixels deeper inside are kept: a road user that
//! looks like the road there (a grey car) stays whole, as the half-resolution closing made it.
//! An outside pixel that another mask holds is not taken (the seam between two road users split
//! from one blob).

use super::CropMask;
use crate::formats::rle::PixelBox;

/// The background at full resolution, packed BGR in 8.8 fixed point, learned slowly from the
/// pixels the background model learns from (never under road users).
#[derive(Clone, Debug)]
pub struct FullBackground {
    width: u32,
    height: u32,
    px: Vec<u16>,
    /// Learning steps so far: each step updates every `ROW_STRIDE`-th row, in turn.
    steps: u64,
    /// The last step's histogram of |frame - background| luma over the pixels it learned, in
    /// whole DN (the last bin holds the rest): the noise estimate's sample.
    residuals: [u32; 64],
}

/// Fewest residuals for a noise estimate.
const MIN_NOISE_SAMPLES: u32 = 10_000;

/// Rows updated per learning step: one in four, at four times the rate (a quarter of the work).
const ROW_STRIDE: u32 = 4;

impl FullBackground {
    /// A background from an image (packed BGR, `width` x `height`).
    pub fn from_image(bgr: &[u8], width: u32, height: u32) -> FullBackground {
        assert_eq!(bgr.len(), (width * height * 3) as usize, "a BGR image");
        FullBackground {
            width,
            height,
            px: bgr.iter().map(|&v| (v as u16) << 8).collect(),
            steps: 0,
            residuals: [0; 64],
        }
    }

    /// The background's value of pixel `i` (linear index), channel by channel, in DN.
    fn at(&self, i: usize) -> [f32; 3] {
        let p = &self.px[3 * i..3 * i + 3];
        [p[0], p[1], p[2]].map(|v| v as f32 / 256.0)
    }

    /// One learning step from `bgr` at `rate` (per step, as the background model's): the rows
    /// whose turn it is move towards the frame at `ROW_STRIDE` times the rate, where the model
    /// learns: `learnable` holds that per cell of a `cells_w`-wide grid of `factor` x `factor`
    /// full pixels (the model's processing pixels; the last row and column take the rest).
    pub fn learn(&mut self, bgr: &[u8], rate: f64, learnable: &[bool], cells_w: u32, factor: u32) {
        let (w, h) = (self.width as usize, self.height as usize);
        assert_eq!(bgr.len(), w * h * 3, "a frame of the background's size");
        let (cw, f) = (cells_w.max(1) as usize, factor.max(1) as usize);
        let ch = learnable.len() / cw;
        assert!(ch > 0 && learnable.len() == cw * ch, "a grid of cells");
        let col: Vec<usize> = (0..w).map(|x| (x / f).min(cw - 1)).collect();
        let r = ((ROW_STRIDE as f64 * rate).clamp(0.0, 1.0) * 65536.0).round() as i64;
        let phase = (self.steps % ROW_STRIDE as u64) as usize;
        self.steps += 1;
        self.residuals = [0; 64];
        for y in (phase..h).step_by(ROW_STRIDE as usize) {
            let row = y * w * 3;
            let cells = &learnable[(y / f).min(ch - 1) * cw..][..cw];
            for (x, &c) in col.iter().enumerate() {
                if !cells[c] {
                    continue;
                }
                let mut luma = 0i64;
                for (c, weight) in [29i64, 150, 77].into_iter().enumerate() {
                    let i = row + 3 * x + c;
                    let b = self.px[i] as i64;
                    let d = ((bgr[i] as i64) << 8) - b;
                    luma += weight * d;
                    // Rounded to nearest: small differences still move the background.
                    self.px[i] = (b + ((d * r + (1 << 15)) >> 16)).clamp(0, 65535) as u16;
                }
                // Luma weights in 1/256 (0.114, 0.587, 0.299 for B, G, R), on 8.8 values.
                self.residuals[((luma.abs() + (1 << 15)) >> 16).min(63) as usize] += 1;
            }
        }
    }

    /// The frame's luma noise against the background, DN: 1.4826 times the median absolute
    /// residual of the last learning step's pixels (the standard deviation for Gaussian noise;
    /// the road users' pixels are not learned, so they do not count). `None` before 10 000
    /// pixels were learned in one step.
    pub fn noise_sigma_dn(&self) -> Option<f32> {
        let n: u32 = self.residuals.iter().sum();
        if n < MIN_NOISE_SAMPLES {
            return None;
        }
        let mut seen = 0;
        for (v, &k) in self.residuals.iter().enumerate() {
            if 2 * (seen + k) >= n {
                // Within the bin of whole DN, linearly (the bin [v - 0.5, v + 0.5)).
                let lo = (v as f32 - 0.5).max(0.0);
                let hi = v as f32 + 0.5;
                let t = (n as f32 / 2.0 - seen as f32) / k as f32;
                return Some(1.4826 * (lo + t * (hi - lo)));
            }
            seen += k;
        }
        None
    }
}

/// How a pixel compares with the background: `true` when it is the background (or its shadow).
fn is_background(p: [f32; 3], q: [f32; 3], threshold_dn: f32, tau: f32) -> bool {
    let luma = |v: [f32; 3]| 0.114 * v[0] + 0.587 * v[1] + 0.299 * v[2];
    let dy = luma(p) - luma(q);
    let chroma: f32 = (0..3).map(|c| (p[c] - q[c] - dy).powi(2)).sum();
    let t2 = threshold_dn * threshold_dn;
    if dy * dy + chroma / 30.0 <= t2 {
        return true;
    }
    // A darker copy of the background (Prati et al. 2003, as MOG2 tests it).
    let qq: f32 = q.iter().map(|v| v * v).sum();
    if qq <= 0.0 {
        return false;
    }
    let a = (0..3).map(|c| p[c] * q[c]).sum::<f32>() / qq;
    if !(tau..=1.0).contains(&a) {
        return false;
    }
    let distortion: f32 = (0..3).map(|c| (p[c] - a * q[c]).powi(2)).sum();
    distortion <= 3.0 * t2 * a * a
}

/// `mask` with its edge band re-decided against `background` in `frame` (packed BGR, the
/// background's size); `others` are the masks of the same frame's other road users. `None` when
/// nothing is left (a road user can only lose its edge band, so only a mask that is all edge).
pub fn refine(
    mask: &CropMask,
    others: &[&CropMask],
    frame: &[u8],
    background: &FullBackground,
    radius: u32,
    threshold_dn: f32,
    shadow_tau: f32,
) -> Option<CropMask> {
    let (w, h) = (background.width, background.height);
    assert_eq!(
        frame.len(),
        (w * h * 3) as usize,
        "a frame of the background's size"
    );
    let b = mask.bbox;
    let r = radius as usize;
    // The mask with a margin of `radius` all round, as 0/1 bytes (the loops below vectorise).
    let (x0, y0) = (b.x0 as i64 - r as i64, b.y0 as i64 - r as i64);
    let (bw, bh) = (
        (b.x1 - b.x0) as usize + 1 + 2 * r,
        (b.y1 - b.y0) as usize + 1 + 2 * r,
    );
    let mut set = vec![0u8; bw * bh];
    for yy in b.y0..=b.y1 {
        if let Some((lo, hi)) = mask.row_span(yy) {
            let row = (yy as i64 - y0) as usize * bw;
            for xx in lo..=hi {
                set[row + (xx as i64 - x0) as usize] = mask.get(xx, yy) as u8;
            }
        }
    }
    // Dilation (`any`) and erosion (`all`) by the square of `radius`, one pixel per pass,
    // separable; outside the padded box counts as unset.
    let grow = |src: &[u8], any: bool| -> Vec<u8> {
        let op = |a: u8, b: u8, c: u8| if any { a | b | c } else { a & b & c };
        let mut cur = src.to_vec();
        let mut tmp = vec![0u8; bw * bh];
        for _ in 0..r {
            for (t, c) in tmp.chunks_exact_mut(bw).zip(cur.chunks_exact(bw)) {
                // Interior columns in one vectorisable pass, the two ends beside it.
                for (o, ((l, m), rr)) in t[1..bw - 1]
                    .iter_mut()
                    .zip(c.iter().zip(&c[1..]).zip(&c[2..]))
                {
                    *o = op(*l, *m, *rr);
                }
                t[0] = op(0, c[0], c[1]);
                t[bw - 1] = op(c[bw - 2], c[bw - 1], 0);
            }
            for y in 0..bh {
                let o = &mut cur[y * bw..(y + 1) * bw];
                let m = &tmp[y * bw..(y + 1) * bw];
                let up = (y > 0).then(|| &tmp[(y - 1) * bw..y * bw]);
                let down = (y + 1 < bh).then(|| &tmp[(y + 1) * bw..(y + 2) * bw]);
                match (up, down) {
                    (Some(up), Some(down)) => {
                        for (o, ((u, m), d)) in o.iter_mut().zip(up.iter().zip(m).zip(down)) {
                            *o = op(*u, *m, *d);
                        }
                    }
                    // The first or last row: outside is unset.
                    (Some(v), None) | (None, Some(v)) => {
                        for (o, (m, v)) in o.iter_mut().zip(m.iter().zip(v)) {
                            *o = op(0, *m, *v);
                        }
                    }
                    (None, None) => {
                        for (o, m) in o.iter_mut().zip(m) {
                            *o = op(0, *m, 0);
                        }
                    }
                }
            }
        }
        cur
    };
    let outer = grow(&set, true);
    let inner = grow(&set, false);
    let fb = PixelBox {
        x0: x0.max(0) as u32,
        y0: y0.max(0) as u32,
        x1: (b.x1 + radius).min(w - 1),
        y1: (b.y1 + radius).min(h - 1),
    };
    let fw = (fb.x1 - fb.x0 + 1) as usize;
    let mut bits = Vec::with_capacity(fw * (fb.y1 - fb.y0 + 1) as usize);
    for y in fb.y0..=fb.y1 {
        let row = (y as i64 - y0) as usize * bw;
        for x in fb.x0..=fb.x1 {
            let k = row + (x as i64 - x0) as usize;
            let keep = match (set[k] != 0, inner[k] != 0, outer[k] != 0) {
                // Deep inside, or away from the mask.
                (true, true, _) => true,
                (false, _, false) => false,
                (inside, _, _) => {
                    if !inside && others.iter().any(|o| o.get(x, y)) {
                        false
                    } else {
                        let i = (y * w + x) as usize;
                        let p =
                            [frame[3 * i], frame[3 * i + 1], frame[3 * i + 2]].map(|v| v as f32);
                        !is_background(p, background.at(i), threshold_dn, shadow_tau)
                    }
                }
            };
            bits.push(keep);
        }
    }
    CropMask::from_bits(fb, bits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The rectangle of pixels from `(x0, y0)` to `(x1, y1)`, inclusive.
    fn rect(x0: u32, y0: u32, x1: u32, y1: u32) -> CropMask {
        CropMask::from_fn(PixelBox { x0, y0, x1, y1 }, |_, _| true).unwrap()
    }

    /// A 40 x 30 frame: textured grey road, a red 10 x 8 box at (12, 9) and its shadow (the road
    /// at 60 %) in the 4 columns right of it; sensor noise of 2 DN (fixed seed).
    fn scene(seed: u64) -> (Vec<u8>, Vec<u8>, CropMask) {
        let (w, h) = (40u32, 30u32);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let road = |x: u32, y: u32| 110.0 + 20.0 * (((x * 7 + y * 13) % 5) as f32 / 4.0);
        let mut bg = Vec::new();
        let mut frame = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let v = road(x, y);
                let object = (12..22).contains(&x) && (9..17).contains(&y);
                let shadow = (22..26).contains(&x) && (9..17).contains(&y);
                let px = if object {
                    [40.0, 50.0, 200.0]
                } else if shadow {
                    [0.6 * v; 3]
                } else {
                    [v; 3]
                };
                for value in px {
                    bg.push(v.round() as u8);
                    let n: f32 = rng.gen_range(-2.0..2.0);
                    frame.push((value + n).round().clamp(0.0, 255.0) as u8);
                }
            }
        }
        let truth = rect(12, 9, 21, 16);
        (bg, frame, truth)
    }

    #[test]
    fn a_mask_one_pixel_too_fat_comes_back_exact_and_its_shadow_stays_out() {
        let (bg, frame, truth) = scene(5);
        let background = FullBackground::from_image(&bg, 40, 30);
        // One pixel too fat all round, as half resolution makes it.
        let fat = rect(11, 8, 22, 17);
        let refined = refine(&fat, &[], &frame, &background, 1, 9.0, 0.5).unwrap();
        assert_eq!(refined.iou(&truth), 1.0, "{:?}", refined.bbox);
        // One pixel too thin: the ring outside comes back.
        let thin = rect(13, 10, 20, 15);
        let refined = refine(&thin, &[], &frame, &background, 1, 9.0, 0.5).unwrap();
        assert_eq!(refined.iou(&truth), 1.0);
        // Without the shadow test the shadow's first column joins.
        let no_shadow = refine(&fat, &[], &frame, &background, 1, 9.0, 1.0).unwrap();
        assert!(no_shadow.get(22, 12) && !refined.get(22, 12));
    }

    #[test]
    fn deep_pixels_stay_and_other_masks_are_not_taken() {
        let (bg, _, truth) = scene(6);
        // The road user looks like the road: only its edge band can go.
        let background = FullBackground::from_image(&bg, 40, 30);
        let refined = refine(&truth, &[], &bg, &background, 1, 9.0, 0.5).unwrap();
        let inner = rect(13, 10, 20, 15);
        assert_eq!(refined.iou(&inner), 1.0);
        // Another road user's pixels beside the mask stay its own.
        let (_, frame, _) = scene(6);
        let thin = rect(13, 10, 20, 15);
        let left = rect(12, 9, 12, 16);
        let refined = refine(&thin, &[&left], &frame, &background, 1, 9.0, 0.5).unwrap();
        assert!(!refined.get(12, 12) && refined.get(21, 12));
    }

    /// The band by its definition, pixel by pixel: a pixel is in it when a pixel of the other
    /// kind lies within `radius` (Chebyshev); outside the frame counts as not set.
    fn refine_by_definition(
        mask: &CropMask,
        frame: &[u8],
        background: &FullBackground,
        radius: u32,
    ) -> Vec<(u32, u32)> {
        let (w, h) = (background.width as i64, background.height as i64);
        let r = radius as i64;
        let mut out = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let inside = mask.get(x as u32, y as u32);
                let mut band = false;
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (xx, yy) = (x + dx, y + dy);
                        let other = xx >= 0
                            && yy >= 0
                            && xx < w
                            && yy < h
                            && mask.get(xx as u32, yy as u32);
                        band |= other != inside;
                    }
                }
                let keep = if band {
                    let i = (y * w + x) as usize;
                    let p = [frame[3 * i], frame[3 * i + 1], frame[3 * i + 2]].map(|v| v as f32);
                    !is_background(p, background.at(i), 9.0, 0.5)
                } else {
                    inside
                };
                if keep {
                    out.push((x as u32, y as u32));
                }
            }
        }
        out
    }

    #[test]
    fn the_band_is_the_pixels_within_the_radius_of_the_other_kind() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        let (w, h) = (24u32, 18u32);
        for case in 0..60 {
            let bg: Vec<u8> = (0..w * h * 3).map(|_| rng.gen_range(90..110)).collect();
            let frame: Vec<u8> = bg
                .iter()
                .map(|&v| if rng.gen_bool(0.5) { v } else { 200 })
                .collect();
            let fill = rng.gen_range(0.3..0.9);
            let bbox = PixelBox {
                x0: rng.gen_range(0..6),
                y0: rng.gen_range(0..6),
                x1: rng.gen_range(12..w),
                y1: rng.gen_range(10..h),
            };
            let Some(mask) = CropMask::from_fn(bbox, |_, _| rng.gen_bool(fill)) else {
                continue;
            };
            let background = FullBackground::from_image(&bg, w, h);
            for radius in [1, 2] {
                let got: Vec<(u32, u32)> =
                    refine(&mask, &[], &frame, &background, radius, 9.0, 0.5)
                        .map_or(Vec::new(), |m| m.pixels().collect());
                let mut want = refine_by_definition(&mask, &frame, &background, radius);
                want.sort_by_key(|&(x, y)| (y, x));
                assert_eq!(got, want, "case {case}, radius {radius}");
            }
        }
    }

    #[test]
    fn the_noise_is_measured_where_the_background_learns() {
        use rand_distr::{Distribution, Normal};
        let (w, h) = (200u32, 400u32);
        let mut bg = FullBackground::from_image(&vec![100u8; (w * h * 3) as usize], w, h);
        assert_eq!(bg.noise_sigma_dn(), None);
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let normal = Normal::new(0.0, 3.0).unwrap();
        // Grey noise of 3 DN on the left; a road user (200) on the right, not learned.
        let frame: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                let v = if i % w < 150 {
                    (100.0 + normal.sample(&mut rng) as f32).round() as u8
                } else {
                    200
                };
                [v; 3]
            })
            .collect();
        let cells: Vec<bool> = (0..100 * 200).map(|i| i % 100 < 75).collect();
        bg.learn(&frame, 0.0, &cells, 100, 2);
        let sigma = bg.noise_sigma_dn().expect("100 rows of 150 learned pixels");
        assert!((sigma - 3.0).abs() < 0.3, "{sigma}");
    }

    #[test]
    fn the_background_follows_the_frame_where_it_learns_only() {
        let (w, h) = (8u32, 8u32);
        let mut bg = FullBackground::from_image(&vec![100u8; (w * h * 3) as usize], w, h);
        let frame = vec![140u8; (w * h * 3) as usize];
        // Left half learnable; each row learns once per four steps at four times the rate.
        // Cells of 2 x 2 pixels, the left two columns of cells learnable.
        let cells: Vec<bool> = (0..16).map(|i| i % 4 < 2).collect();
        for _ in 0..4 * 40 {
            bg.learn(&frame, 0.05, &cells, 4, 2);
        }
        for y in 0..h {
            let left = bg.at((y * w) as usize)[0];
            let right = bg.at((y * w + 7) as usize)[0];
            // 40 steps at 0.2: 100 + 40 (1 - 0.8^40), within a rounding step.
            let want = 100.0 + 40.0 * (1.0 - 0.8f32.powi(40));
            assert!((left - want).abs() < 0.05, "row {y}: {left} vs {want}");
            assert_eq!(right, 100.0);
        }
    }
}
