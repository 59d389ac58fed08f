//! Pixel sets of the frame: linear pixel indices walked as coordinates, and a blob's pixels
//! rasterized in its box with per-row prefix sums (counts in a row span in constant time).

/// Calls `f(x, y)` for each of `pixels` (linear indices `y * width + x`) with one division per
/// row instead of one per pixel when they come in raster order (any order works).
pub(super) fn for_each_xy(pixels: &[u32], width: u32, mut f: impl FnMut(u32, u32)) {
    let (mut y, mut row_start) = (0u32, 0u32);
    for &p in pixels {
        if p < row_start || p - row_start >= width {
            y = p / width;
            row_start = y * width;
        }
        f(p - row_start, y);
    }
}

/// A blob's pixels in its box, with per-row prefix sums.
#[derive(Clone, Debug)]
pub(super) struct Raster {
    pub(super) x0: i32,
    pub(super) y0: i32,
    pub(super) w: usize,
    pub(super) h: usize,
    pub(super) on: Vec<bool>,
    /// `prefix[r * (w + 1) + c]`: pixels on in row `r` left of column `c`.
    prefix: Vec<u32>,
}

impl Raster {
    pub(super) fn new(x0: i32, y0: i32, w: usize, h: usize, on: Vec<bool>) -> Raster {
        let mut prefix = vec![0u32; h * (w + 1)];
        for r in 0..h {
            for c in 0..w {
                prefix[r * (w + 1) + c + 1] = prefix[r * (w + 1) + c] + on[r * w + c] as u32;
            }
        }
        Raster {
            x0,
            y0,
            w,
            h,
            on,
            prefix,
        }
    }

    /// Pixels in the largest 4-connected group of pixels on.
    pub(super) fn largest_group(&self) -> usize {
        self.largest_group_pixels().len()
    }

    /// The largest 4-connected group of pixels on (indices into `on`; the first found of equal
    /// groups).
    pub(super) fn largest_group_pixels(&self) -> Vec<usize> {
        let mut best: Vec<usize> = Vec::new();
        self.for_each_group(|group| {
            if group.len() > best.len() {
                best.clear();
                best.extend_from_slice(group);
            }
        });
        best
    }

    /// Calls `f` with each 4-connected group of pixels on (indices into `on`), in the order of
    /// their first pixels.
    pub(super) fn for_each_group(&self, mut f: impl FnMut(&[usize])) {
        let mut seen = vec![false; self.on.len()];
        let mut group = Vec::new();
        let mut stack = Vec::new();
        for s in 0..self.on.len() {
            if !self.on[s] || seen[s] {
                continue;
            }
            seen[s] = true;
            stack.push(s);
            group.clear();
            while let Some(i) = stack.pop() {
                group.push(i);
                let (r, c) = (i / self.w, i % self.w);
                let mut visit = |j: usize| {
                    if self.on[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                };
                if c > 0 {
                    visit(i - 1);
                }
                if c + 1 < self.w {
                    visit(i + 1);
                }
                if r > 0 {
                    visit(i - self.w);
                }
                if r + 1 < self.h {
                    visit(i + self.w);
                }
            }
            f(&group);
        }
    }

    pub(super) fn count(&self) -> u64 {
        (0..self.h)
            .map(|r| self.prefix[r * (self.w + 1) + self.w] as u64)
            .sum()
    }

    /// Pixels on within columns `a..=b` (frame coordinates) of frame row `y`.
    pub(super) fn in_span(&self, y: i32, a: i32, b: i32) -> u32 {
        let r = y - self.y0;
        if r < 0 || r as usize >= self.h {
            return 0;
        }
        let a = (a - self.x0).max(0);
        let b = (b - self.x0).min(self.w as i32 - 1);
        if a > b {
            return 0;
        }
        let row = r as usize * (self.w + 1);
        self.prefix[row + b as usize + 1] - self.prefix[row + a as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_coordinates_without_a_division_per_pixel() {
        let w = 7u32;
        let pixels = [0u32, 3, 6, 7, 20, 21, 48, 2, 13, 14];
        let mut got = Vec::new();
        for_each_xy(&pixels, w, |x, y| got.push((x, y)));
        let want: Vec<(u32, u32)> = pixels.iter().map(|p| (p % w, p / w)).collect();
        assert_eq!(got, want);
    }
}
