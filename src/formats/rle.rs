//! COCO run-length encoding of binary masks (pycocotools' `maskApi.c`), including the compressed
//! string form of `counts`.
//!
//! Pixels are taken in column-major (Fortran) order, `index = x * height + y`; `counts` alternate
//! runs of 0s and 1s and always start with a run of 0s (possibly empty). The compressed string
//! writes each count (from the fourth on as the difference to the count two before) as a
//! little-endian sequence of 5-bit groups, each offset by 48 into printable ASCII, with bit 0x20
//! meaning "more groups follow" and bit 0x10 of the last group the sign.

use thiserror::Error;

/// Errors decoding RLE.
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum RleError {
    /// The counts do not add up to the image's pixels.
    #[error("counts sum to {sum}, but the mask has {height} x {width} = {expected} pixels")]
    WrongTotal {
        /// Their sum.
        sum: u64,
        /// The image's height.
        height: u32,
        /// The image's width.
        width: u32,
        /// Height times width.
        expected: u64,
    },
    /// A character outside the compressed alphabet.
    #[error("invalid character {ch:?} at offset {offset} of the counts string")]
    BadChar {
        /// The character.
        ch: char,
        /// Its byte offset.
        offset: usize,
    },
    /// The compressed string ends in the middle of a count.
    #[error("counts string ends inside a value")]
    Truncated,
    /// A negative or too large count.
    #[error("count {index} decodes to {value}, outside 0..=2^32-1")]
    BadCount {
        /// The count's index.
        index: usize,
        /// Its value.
        value: i64,
    },
}

/// A binary mask of `height x width` pixels as COCO runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rle {
    /// Image height, pixels.
    pub height: u32,
    /// Image width, pixels.
    pub width: u32,
    /// Alternating runs of 0 and 1, column-major, starting with 0.
    pub counts: Vec<u32>,
}

/// Inclusive pixel bounds `x0..=x1, y0..=y1` of a mask.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelBox {
    /// Left column.
    pub x0: u32,
    /// Top row.
    pub y0: u32,
    /// Right column (inclusive).
    pub x1: u32,
    /// Bottom row (inclusive).
    pub y1: u32,
}

impl PixelBox {
    /// Whether `other` comes within `margin_px` pixels of this box (0: they share a pixel).
    pub fn near(&self, other: &PixelBox, margin_px: u32) -> bool {
        self.x0 <= other.x1 + margin_px
            && other.x0 <= self.x1 + margin_px
            && self.y0 <= other.y1 + margin_px
            && other.y0 <= self.y1 + margin_px
    }
}

impl Rle {
    /// Encodes the pixels inside `bbox` for which `is_set(x, y)` holds; pixels outside are 0.
    pub fn encode_in_box(
        height: u32,
        width: u32,
        bbox: PixelBox,
        mut is_set: impl FnMut(u32, u32) -> bool,
    ) -> Rle {
        let h = height as u64;
        let mut counts = Vec::new();
        let mut cur = false;
        let mut run_start: u64 = 0;
        let mut set = |p: u64, v: bool, counts: &mut Vec<u32>| {
            if v != cur {
                counts.push((p - run_start) as u32);
                run_start = p;
                cur = v;
            }
        };
        for x in bbox.x0..=bbox.x1 {
            let col = x as u64 * h;
            if bbox.y0 > 0 {
                set(col, false, &mut counts);
            }
            for y in bbox.y0..=bbox.y1 {
                set(col + y as u64, is_set(x, y), &mut counts);
            }
            if (bbox.y1 as u64) + 1 < h {
                set(col + bbox.y1 as u64 + 1, false, &mut counts);
            }
        }
        if bbox.x1 + 1 < width {
            set((bbox.x1 as u64 + 1) * h, false, &mut counts);
        }
        counts.push((h * width as u64 - run_start) as u32);
        Rle {
            height,
            width,
            counts,
        }
    }

    /// Encodes a row-major boolean mask.
    pub fn from_row_major(height: u32, width: u32, mask: &[bool]) -> Rle {
        assert_eq!(mask.len(), height as usize * width as usize);
        let bbox = PixelBox {
            x0: 0,
            y0: 0,
            x1: width.saturating_sub(1),
            y1: height.saturating_sub(1),
        };
        Rle::encode_in_box(height, width, bbox, |x, y| {
            mask[y as usize * width as usize + x as usize]
        })
    }

    /// Checks that the runs cover the mask exactly.
    pub fn validate(&self) -> Result<(), RleError> {
        let sum: u64 = self.counts.iter().map(|&c| c as u64).sum();
        let expected = self.height as u64 * self.width as u64;
        if sum != expected {
            return Err(RleError::WrongTotal {
                sum,
                height: self.height,
                width: self.width,
                expected,
            });
        }
        Ok(())
    }

    /// Row-major boolean mask.
    pub fn to_row_major(&self) -> Vec<bool> {
        let (h, w) = (self.height as usize, self.width as usize);
        let mut out = vec![false; h * w];
        let mut p = 0usize;
        for (i, &c) in self.counts.iter().enumerate() {
            let c = c as usize;
            if i % 2 == 1 {
                for q in p..(p + c).min(h * w) {
                    out[(q % h) * w + q / h] = true;
                }
            }
            p += c;
        }
        out
    }

    /// Number of set pixels.
    pub fn area(&self) -> u64 {
        self.counts
            .iter()
            .skip(1)
            .step_by(2)
            .map(|&c| c as u64)
            .sum()
    }

    /// Pixel bounds of the set pixels, or `None` for an empty mask.
    pub fn bbox(&self) -> Option<PixelBox> {
        let h = self.height as u64;
        let mut p = 0u64;
        let mut b: Option<PixelBox> = None;
        for (i, &c) in self.counts.iter().enumerate() {
            let c = c as u64;
            if i % 2 == 1 && c > 0 {
                let (first, last) = (p, p + c - 1);
                let (x0, x1) = ((first / h) as u32, (last / h) as u32);
                // A run spanning several columns covers whole columns in between.
                let (y0, y1) = if x0 == x1 {
                    ((first % h) as u32, (last % h) as u32)
                } else {
                    (0, self.height - 1)
                };
                let nb = PixelBox { x0, y0, x1, y1 };
                b = Some(match b {
                    None => nb,
                    Some(o) => PixelBox {
                        x0: o.x0.min(nb.x0),
                        y0: o.y0.min(nb.y0),
                        x1: o.x1.max(nb.x1),
                        y1: o.y1.max(nb.y1),
                    },
                });
            }
            p += c;
        }
        b
    }

    /// pycocotools' compressed string form of `counts`.
    pub fn to_compressed_string(&self) -> String {
        let mut s = String::with_capacity(self.counts.len() * 2);
        for (i, &c) in self.counts.iter().enumerate() {
            let mut x = c as i64;
            if i > 2 {
                x -= self.counts[i - 2] as i64;
            }
            loop {
                let mut ch = (x & 0x1f) as u8;
                x >>= 5;
                let more = if ch & 0x10 != 0 { x != -1 } else { x != 0 };
                if more {
                    ch |= 0x20;
                }
                s.push((ch + 48) as char);
                if !more {
                    break;
                }
            }
        }
        s
    }

    /// Decodes pycocotools' compressed string form.
    pub fn from_compressed_string(height: u32, width: u32, s: &str) -> Result<Rle, RleError> {
        let bytes = s.as_bytes();
        let mut counts: Vec<u32> = Vec::new();
        let mut p = 0;
        while p < bytes.len() {
            let mut x: i64 = 0;
            let mut k = 0;
            loop {
                let Some(&b) = bytes.get(p) else {
                    return Err(RleError::Truncated);
                };
                if !(48..48 + 64).contains(&b) || k > 12 {
                    return Err(RleError::BadChar {
                        ch: b as char,
                        offset: p,
                    });
                }
                let c = (b - 48) as i64;
                x |= (c & 0x1f) << (5 * k);
                p += 1;
                k += 1;
                if c & 0x20 == 0 {
                    if c & 0x10 != 0 {
                        x |= -1i64 << (5 * k);
                    }
                    break;
                }
            }
            let m = counts.len();
            if m > 2 {
                x += counts[m - 2] as i64;
            }
            if !(0..=u32::MAX as i64).contains(&x) {
                return Err(RleError::BadCount { index: m, value: x });
            }
            counts.push(x as u32);
        }
        let rle = Rle {
            height,
            width,
            counts,
        };
        rle.validate()?;
        Ok(rle)
    }

    /// Rasterises one polygon (pixel coordinates `[x, y]`) exactly as pycocotools' `rleFrPoly`
    /// does (`mask.frPyObjects` with a polygon): the boundary is traced on a 5x upsampled grid and
    /// a pixel is set when its centre lies inside, with pycocotools' rounding at edges.
    pub fn from_polygon(height: u32, width: u32, xy: &[[f64; 2]]) -> Rle {
        let (h, w) = (height as i64, width as i64);
        let k = xy.len();
        if k == 0 || h == 0 || w == 0 {
            return Rle {
                height,
                width,
                counts: vec![(h * w) as u32],
            };
        }
        const SCALE: f64 = 5.0;
        // C's (int)(v + .5): truncation towards zero.
        let mut x: Vec<i64> = xy.iter().map(|p| (SCALE * p[0] + 0.5) as i64).collect();
        let mut y: Vec<i64> = xy.iter().map(|p| (SCALE * p[1] + 0.5) as i64).collect();
        x.push(x[0]);
        y.push(y[0]);
        let (mut u, mut v) = (Vec::new(), Vec::new());
        for j in 0..k {
            let (mut xs, mut xe, mut ys, mut ye) = (x[j], x[j + 1], y[j], y[j + 1]);
            let (dx, dy) = ((xe - xs).abs(), (ys - ye).abs());
            let flip = (dx >= dy && xs > xe) || (dx < dy && ys > ye);
            if flip {
                std::mem::swap(&mut xs, &mut xe);
                std::mem::swap(&mut ys, &mut ye);
            }
            if dx >= dy {
                let s = if dx == 0 {
                    0.0
                } else {
                    (ye - ys) as f64 / dx as f64
                };
                for d in 0..=dx {
                    let t = if flip { dx - d } else { d };
                    u.push(t + xs);
                    v.push((ys as f64 + s * t as f64 + 0.5) as i64);
                }
            } else {
                let s = (xe - xs) as f64 / dy as f64;
                for d in 0..=dy {
                    let t = if flip { dy - d } else { d };
                    v.push(t + ys);
                    u.push((xs as f64 + s * t as f64 + 0.5) as i64);
                }
            }
        }
        // Points on the y-boundary, downsampled.
        let mut a: Vec<u64> = Vec::new();
        for j in 1..u.len() {
            if u[j] == u[j - 1] {
                continue;
            }
            let xd = if u[j] < u[j - 1] { u[j] } else { u[j] - 1 } as f64;
            let xd = (xd + 0.5) / SCALE - 0.5;
            if xd.floor() != xd || xd < 0.0 || xd > (w - 1) as f64 {
                continue;
            }
            let yd = if v[j] < v[j - 1] { v[j] } else { v[j - 1] } as f64;
            let yd = ((yd + 0.5) / SCALE - 0.5).clamp(0.0, h as f64).ceil();
            a.push(xd as u64 * h as u64 + yd as u64);
        }
        a.push((h * w) as u64);
        a.sort_unstable();
        let mut prev = 0u64;
        for t in a.iter_mut() {
            let cur = *t;
            *t -= prev;
            prev = cur;
        }
        // Zero-length runs merge their neighbours, as rleFrPoly does.
        let mut b: Vec<u32> = vec![a[0] as u32];
        let mut j = 1;
        while j < a.len() {
            if a[j] > 0 {
                b.push(a[j] as u32);
                j += 1;
            } else {
                j += 1;
                if j < a.len() {
                    *b.last_mut().expect("non-empty") += a[j] as u32;
                    j += 1;
                }
            }
        }
        Rle {
            height,
            width,
            counts: b,
        }
    }

    /// Union of masks of the same size (pycocotools' `merge`); an empty list gives an empty mask.
    pub fn union(height: u32, width: u32, masks: &[Rle]) -> Rle {
        let n = height as usize * width as usize;
        let mut acc = vec![false; n];
        for m in masks {
            let mut p = 0usize;
            for (i, &c) in m.counts.iter().enumerate() {
                let c = c as usize;
                if i % 2 == 1 {
                    for q in acc.iter_mut().skip(p).take(c) {
                        *q = true;
                    }
                }
                p += c;
            }
        }
        // `acc` is in column-major order already: encode its runs directly.
        let mut counts = Vec::new();
        let (mut cur, mut run) = (false, 0u32);
        for &b in &acc {
            if b != cur {
                counts.push(run);
                run = 0;
                cur = b;
            }
            run += 1;
        }
        counts.push(run);
        Rle {
            height,
            width,
            counts,
        }
    }

    /// Intersection over union with another mask of the same size (0 when both are empty).
    pub fn iou(&self, other: &Rle) -> f64 {
        let a = self.to_row_major();
        let b = other.to_row_major();
        let inter = a.iter().zip(&b).filter(|(x, y)| **x && **y).count();
        let union = a.iter().zip(&b).filter(|(x, y)| **x || **y).count();
        if union == 0 {
            0.0
        } else {
            inter as f64 / union as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn boxes_are_near_within_the_margin_on_every_side() {
        let a = PixelBox {
            x0: 10,
            y0: 10,
            x1: 20,
            y1: 20,
        };
        let at = |x0: u32, y0: u32| PixelBox {
            x0,
            y0,
            x1: x0 + 2,
            y1: y0 + 2,
        };
        // One pixel of gap right of a, left, below and above: near at margin 2, not 1.
        for b in [at(22, 15), at(6, 15), at(15, 22), at(15, 6)] {
            assert!(!a.near(&b, 1) && a.near(&b, 2) && b.near(&a, 2), "{b:?}");
        }
        assert!(a.near(&at(12, 12), 0) && !a.near(&at(21, 15), 0));
    }

    #[test]
    fn encodes_a_known_mask() {
        // 3x3 mask, set pixels (x=1, y=0..=1) and (x=2, y=2). Column-major: 0 0 0 | 1 1 0 | 0 0 1
        let h = 3;
        let w = 3;
        let mut m = vec![false; 9];
        m[1] = true; // y0 x1
        m[4] = true; // y1 x1
        m[8] = true; // y2 x2
        let rle = Rle::from_row_major(h, w, &m);
        assert_eq!(rle.counts, vec![3, 2, 3, 1]);
        assert_eq!(rle.area(), 3);
        assert_eq!(rle.to_row_major(), m);
        assert_eq!(
            rle.bbox(),
            Some(PixelBox {
                x0: 1,
                y0: 0,
                x1: 2,
                y1: 2
            })
        );
    }

    #[test]
    fn compressed_strings_match_pycocotools() -> Result<(), RleError> {
        // Strings printed by pycocotools 2.0.10 `mask.encode` / `frPyObjects` for these counts.
        for (counts, s) in [
            (vec![3u32, 2, 3, 1], "323O"),
            (vec![0, 4], "04"),
            (vec![100, 50, 1000, 7], "T3b1Xo0eN"),
        ] {
            let total: u32 = counts.iter().sum();
            let rle = Rle {
                height: total,
                width: 1,
                counts: counts.clone(),
            };
            assert_eq!(rle.to_compressed_string(), s, "{counts:?}");
            assert_eq!(Rle::from_compressed_string(total, 1, s)?, rle);
        }
        // A 24x31 mask (a disc and a diagonal pattern): pycocotools gives this string, area 237.
        let (h, w) = (24u32, 31u32);
        let m: Vec<bool> = (0..h * w)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                (x - 15).pow(2) + (y - 11).pow(2) < 60 || (x * 7 + y * 3) % 11 == 0
            })
            .collect();
        let expected = "01:000L04070I0L04070I0L04070I0L04077BI30O82HO;0EN<0D1>40IB4>30HB5?30MAK>9OLCN:2F09KG50160JO04070I0L04070I0L04070I0L04070I0K";
        let rle = Rle::from_row_major(h, w, &m);
        assert_eq!(rle.to_compressed_string(), expected);
        assert_eq!(rle.area(), 237);
        assert_eq!(
            Rle::from_compressed_string(h, w, expected)?.to_row_major(),
            m
        );
        Ok(())
    }

    #[test]
    fn polygons_rasterise_as_pycocotools_does() -> Result<(), RleError> {
        // pycocotools 2.0.10: `mask.merge(mask.frPyObjects(polys, h, w))` gave these strings.
        type Case = (u32, u32, Vec<Vec<[f64; 2]>>, &'static str, u64);
        let cases: Vec<Case> = vec![
            (
                20,
                30,
                vec![vec![[2.3, 3.1], [25.7, 5.2], [12.4, 17.9]]],
                "o12b01O2O0O2N1O2N1O2N1OO1O1O1O1O2N1O1O1O1O1O1OP3",
                161,
            ),
            (
                16,
                16,
                vec![vec![[-2.0, -2.0], [18.0, 0.0], [15.5, 15.5], [0.0, 14.0]]],
                "0>2000000001O0000000000000000001",
                236,
            ),
            (
                25,
                40,
                vec![vec![
                    [1.0, 1.0],
                    [38.0, 2.0],
                    [38.0, 23.0],
                    [20.0, 8.0],
                    [2.0, 22.0],
                ]],
                "j0:?;EO1O1O1O100O1O1O100O1O1O1O100O1O1O2O01O1O1O1O1O001O1O1O1O1O001O1O1O1O1_1",
                504,
            ),
            (
                20,
                30,
                vec![
                    vec![[1.0, 1.0], [8.0, 1.0], [8.0, 8.0], [1.0, 8.0]],
                    vec![[10.2, 10.6], [28.9, 11.1], [20.0, 19.4]],
                ],
                "e07=00000000000V2JPN1O001O1O1O1O1O1O00O1O1O1O1O1O1O109",
                124,
            ),
        ];
        for (h, w, polys, expected, area) in cases {
            let parts: Vec<Rle> = polys.iter().map(|p| Rle::from_polygon(h, w, p)).collect();
            let rle = Rle::union(h, w, &parts);
            rle.validate()?;
            assert_eq!(rle.to_compressed_string(), expected, "{polys:?}");
            assert_eq!(rle.area(), area);
        }
        Ok(())
    }

    #[test]
    fn random_masks_round_trip() -> Result<(), RleError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..200 {
            let h = rng.gen_range(1..40);
            let w = rng.gen_range(1..40);
            let density = rng.gen_range(0.0..1.0);
            let m: Vec<bool> = (0..h * w).map(|_| rng.gen_bool(density)).collect();
            let rle = Rle::from_row_major(h, w, &m);
            rle.validate()?;
            assert_eq!(rle.to_row_major(), m);
            let back = Rle::from_compressed_string(h, w, &rle.to_compressed_string())?;
            assert_eq!(back, rle);
            // Encoding within the mask's own bbox gives the same runs.
            if let Some(b) = rle.bbox() {
                let boxed = Rle::encode_in_box(h, w, b, |x, y| m[(y * w + x) as usize]);
                assert_eq!(boxed, rle);
            }
        }
        Ok(())
    }

    #[test]
    fn malformed_strings_are_errors() {
        assert!(matches!(
            Rle::from_compressed_string(2, 2, "0 "),
            Err(RleError::BadChar { .. })
        ));
        assert!(matches!(
            Rle::from_compressed_string(2, 2, "0"),
            Err(RleError::WrongTotal { sum: 0, .. })
        ));
        assert!(matches!(
            Rle::from_compressed_string(2, 2, "05"),
            Err(RleError::WrongTotal { sum: 5, .. })
        ));
        assert!(matches!(
            Rle::from_compressed_string(2, 2, "o"),
            Err(RleError::Truncated)
        ));
    }
}
