//! The debug overlay of `--debug-masks`: each instance's mask tinted over the frame, its box
//! outlined, in a colour per instance (or per track id when the source gives one); split blobs
//! are outlined twice as thick, blobs that could not be split are drawn in red.

use super::{Instance, Provenance};

/// A colour per index (golden-angle hues), as BGR.
pub fn palette(i: u32) -> [u8; 3] {
    let h = (i as f64 * 137.508) % 360.0;
    let (s, v) = (0.75, 1.0);
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [
        ((b + m) * 255.0) as u8,
        ((g + m) * 255.0) as u8,
        ((r + m) * 255.0) as u8,
    ]
}

/// Draws the instances over a copy of a BGR frame.
pub fn overlay(bgr: &[u8], width: u32, height: u32, instances: &[Instance]) -> Vec<u8> {
    let mut out = bgr.to_vec();
    let (w, h) = (width as usize, height as usize);
    for (k, inst) in instances.iter().enumerate() {
        let color = match inst.provenance {
            Provenance::Unsplit => [40, 40, 255],
            _ => palette(inst.track_id.map_or(k as u32, |t| t.0)),
        };
        for (x, y) in inst.mask.pixels() {
            let i = (y as usize * w + x as usize) * 3;
            for c in 0..3 {
                out[i + c] = ((out[i + c] as u16 + color[c] as u16) / 2) as u8;
            }
        }
        let b = inst.bbox();
        let thick = if matches!(inst.provenance, Provenance::Split { .. }) {
            2
        } else {
            1
        };
        for t in 0..thick {
            let (x0, y0) = (
                b.x0.saturating_sub(t) as usize,
                b.y0.saturating_sub(t) as usize,
            );
            let (x1, y1) = (
                (b.x1 + t).min(width - 1) as usize,
                (b.y1 + t).min(height - 1) as usize,
            );
            for x in x0..=x1 {
                for y in [y0, y1] {
                    out[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&color);
                }
            }
            for y in y0..=y1.min(h - 1) {
                for x in [x0, x1] {
                    out[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&color);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::rle::PixelBox;
    use crate::masks::CropMask;

    #[test]
    fn overlay_tints_masks_and_outlines_boxes() {
        let (w, h) = (10u32, 8u32);
        let frame = vec![0u8; (w * h * 3) as usize];
        let inst = Instance {
            class: None,
            label: "foreground".into(),
            score: 1.0,
            mask: CropMask::from_fn(
                PixelBox {
                    x0: 2,
                    y0: 2,
                    x1: 5,
                    y1: 4,
                },
                |_, _| true,
            )
            .unwrap(),
            track_id: None,
            provenance: Provenance::Single,
            embedding: None,
        };
        let out = overlay(&frame, w, h, &[inst]);
        let at = |x: usize, y: usize| &out[(y * w as usize + x) * 3..(y * w as usize + x) * 3 + 3];
        assert_eq!(at(2, 2), palette(0));
        assert_ne!(at(3, 3), [0, 0, 0]);
        assert_eq!(at(8, 7), [0, 0, 0]);
    }
}
