//! Zivkovic's adaptive Gaussian mixture background model (MOG2), colour, with Prati et al.'s
//! shadow test: the algorithm of OpenCV's `BackgroundSubtractorMOG2` (its CPU path in 4.6, the
//! same parameters, the same update order in `f32`), written out so that one pass over the
//! pixels can do what OpenCV needs two `apply` calls for, over a model laid out for it.
//!
//! The background model of [`super::background`] classifies each frame against the model
//! *without learning*, and then (every second frame) learns from a copy of the frame in which
//! its road users are replaced by the background. The second step needs the first one's masks,
//! so within a frame the two are sequential. But each pixel's update touches that pixel's modes
//! only, so the learning of frame `t` can be carried into the classification pass of frame
//! `t + 1` ([`Mog2::learn_then_classify`]): per pixel, first the pending update, then the
//! classification (and, when due, the background image). The result is the same as separate
//! passes ([`Mog2::learn`], [`Mog2::classify`], [`Mog2::background_image`]; a unit test checks
//! it bit for bit), and the model is streamed once per frame instead of 1.5 times.
//! Classification alone does not write the model: OpenCV's `apply` at learning rate 0 runs the
//! whole update, which leaves the modes as they were (weights times 1, means moved by 0) but for
//! the renormalisation's rounding; here it only reads them. The modes are stored plane by plane
//! (all pixels' strongest mode, then the second, ...), so that classifying a background pixel
//! reads one plane.
//!
//! Against OpenCV 4.6 on the same frames (unit tests, 400 frames with automatic, fixed and zero
//! rates and a re-initialisation): `apply` gives the same masks and the same background images,
//! and so does classification at rate 0. On the demo scene, `roadtwin run` writes the same
//! `tracks.csv` as with OpenCV's model when classification is made to round the weights as
//! OpenCV's rate-0 `apply` does (checked by hand; without that rounding a heading differs in
//! the sixth digit). `cargo bench --bench masks -- mog2` compares the passes with OpenCV's.
//!
//! Pure computation on packed 8-bit BGR (or any 3-channel) pixels, no I/O.

/// One Gaussian mode of a pixel: weight, variance (isotropic), mean per channel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Mode {
    weight: f32,
    var: f32,
    mean: [f32; 3],
}

/// The model's parameters, named and defaulted as OpenCV's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mog2Params {
    /// Frames of history: the automatic learning rate is `1 / min(2 n, history)`.
    pub history: u32,
    /// Squared Mahalanobis distance under which a pixel matches a background mode (`Tb`).
    pub var_threshold: f32,
    /// Squared distance under which a pixel updates a mode instead of starting a new one (`Tg`).
    pub var_threshold_gen: f32,
    /// Most modes per pixel.
    pub mixtures: usize,
    /// Weight of the modes that make up the background (`TB`, 1 - cf).
    pub background_ratio: f32,
    /// Variance of a new mode.
    pub var_init: f32,
    /// Smallest variance of a mode.
    pub var_min: f32,
    /// Largest variance of a mode.
    pub var_max: f32,
    /// Complexity reduction prior (`CT`): modes whose weight falls below `CT x rate` are pruned.
    pub complexity_reduction: f32,
    /// Label shadows (darker copies of the background) apart from foreground.
    pub detect_shadows: bool,
    /// Shadow threshold `tau`: a shadow is at least this fraction of the background's brightness.
    pub shadow_tau: f32,
    /// The mask's value for shadow pixels (background 0, foreground 255).
    pub shadow_value: u8,
}

impl Default for Mog2Params {
    fn default() -> Self {
        Mog2Params {
            history: 500,
            var_threshold: 16.0,
            var_threshold_gen: 9.0,
            mixtures: 5,
            background_ratio: 0.9,
            var_init: 15.0,
            var_min: 4.0,
            var_max: 75.0,
            complexity_reduction: 0.05,
            detect_shadows: true,
            shadow_tau: 0.5,
            shadow_value: 127,
        }
    }
}

/// Most modes per pixel.
pub const MAX_MIXTURES: usize = 8;

/// The per-pixel mixtures of one image size, in bands of consecutive pixels that are learned and
/// classified on threads of their own (each pixel's update reads and writes that pixel's modes
/// only, so the bands are independent: the result is the same, bit for bit, for any number of
/// bands; a unit test checks it).
#[derive(Clone, Debug)]
pub struct Mog2 {
    pixels: usize,
    /// The bands, in pixel order.
    bands: Vec<Band>,
}

/// Fewest pixels for a band of its own: below it a thread costs more than it saves (a thread's
/// start is some tens of microseconds, a pass over 64 Ki pixels about a millisecond).
const MIN_BAND_PX: usize = 1 << 16;

/// Most bands: a 960x540 pass splits into bands of 130 Ki pixels.
pub const MAX_BANDS: usize = 4;

/// Runs `f` on each work item, the first on this thread and the others on threads of their own.
fn on_threads<W: Send>(work: Vec<W>, f: impl Fn(W) + Sync) {
    let mut work = work.into_iter();
    let Some(first) = work.next() else {
        return;
    };
    std::thread::scope(|s| {
        let f = &f;
        let handles: Vec<_> = work.map(|w| s.spawn(move || f(w))).collect();
        f(first);
        for h in handles {
            if let Err(e) = h.join() {
                std::panic::resume_unwind(e);
            }
        }
    });
}

impl Mog2 {
    /// A model for images of `pixels` pixels (3 channels each), empty until the first frame, on
    /// as many threads as the machine has cores ([`Mog2::with_threads`]).
    /// `params.mixtures` is taken within 1 to [`MAX_MIXTURES`].
    pub fn new(pixels: usize, params: Mog2Params) -> Mog2 {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Mog2::with_threads(pixels, params, cores)
    }

    /// [`Mog2::new`] on at most `threads` threads: a band each, at most [`MAX_BANDS`], none
    /// under [`MIN_BAND_PX`] pixels.
    pub fn with_threads(pixels: usize, params: Mog2Params, threads: usize) -> Mog2 {
        Mog2::with_bands(
            pixels,
            params,
            threads.min(MAX_BANDS).min(pixels / MIN_BAND_PX),
        )
    }

    /// [`Mog2::new`] in `bands` bands (at least 1; 1 runs on the caller's thread only).
    pub fn with_bands(pixels: usize, params: Mog2Params, bands: usize) -> Mog2 {
        let k = bands.clamp(1, pixels.max(1));
        let bands = (0..k)
            .map(|b| Band::new((b + 1) * pixels / k - b * pixels / k, params))
            .collect();
        Mog2 { pixels, bands }
    }

    /// Each pixel's modes in use, strongest first (for comparing models of different bands).
    #[cfg(test)]
    fn pixel_modes(&self) -> Vec<Vec<Mode>> {
        self.bands
            .iter()
            .flat_map(|b| {
                (0..b.pixels).map(move |i| {
                    let px = b.pixel(i);
                    (0..px.len()).map(|k| *px.get(k)).collect()
                })
            })
            .collect()
    }

    /// How many bands the model runs in.
    pub fn bands(&self) -> usize {
        self.bands.len()
    }

    fn check(&self, image: &[u8], mask_len: Option<usize>) {
        assert_eq!(image.len(), 3 * self.pixels, "MOG2: image size");
        if let Some(n) = mask_len {
            assert_eq!(n, self.pixels, "MOG2: mask size");
        }
    }

    /// `data` (`per` bytes per pixel) cut into the bands' pieces.
    fn pieces<'a>(&self, data: &'a [u8], per: usize) -> Vec<&'a [u8]> {
        let mut rest = data;
        self.bands
            .iter()
            .map(|b| {
                let (a, r) = rest.split_at(per * b.pixels);
                rest = r;
                a
            })
            .collect()
    }

    fn pieces_mut<'a>(lens: &[usize], data: &'a mut [u8], per: usize) -> Vec<&'a mut [u8]> {
        let mut rest = data;
        lens.iter()
            .map(|&n| {
                let (a, r) = std::mem::take(&mut rest).split_at_mut(per * n);
                rest = r;
                a
            })
            .collect()
    }

    fn lens(&self) -> Vec<usize> {
        self.bands.iter().map(|b| b.pixels).collect()
    }

    /// Sets the shadow threshold `tau` (OpenCV's `setShadowThreshold`).
    pub fn set_shadow_tau(&mut self, tau: f32) {
        for b in &mut self.bands {
            b.set_shadow_tau(tau);
        }
    }

    /// OpenCV's `apply`: classifies `image` into `mask` (0 background, `shadow_value` shadow,
    /// 255 foreground) and learns from it at `rate` (negative: automatic).
    pub fn apply(&mut self, image: &[u8], rate: f64, mask: &mut [u8]) {
        self.check(image, Some(mask.len()));
        let lens = self.lens();
        let images = self.pieces(image, 3);
        let masks = Self::pieces_mut(&lens, mask, 1);
        let work: Vec<_> = self.bands.iter_mut().zip(images).zip(masks).collect();
        on_threads(work, |((b, i), m)| b.apply(i, rate, m));
    }

    /// Classifies `image` against the model as it is (OpenCV's `apply` at rate 0, without its
    /// rounding of the weights).
    pub fn classify(&self, image: &[u8], mask: &mut [u8]) {
        self.check(image, Some(mask.len()));
        let images = self.pieces(image, 3);
        let masks = Self::pieces_mut(&self.lens(), mask, 1);
        let work: Vec<_> = self.bands.iter().zip(images).zip(masks).collect();
        on_threads(work, |((b, i), m)| b.classify(i, m));
    }

    /// Learns from `image` at `rate` (negative: automatic) without classifying it.
    pub fn learn(&mut self, image: &[u8], rate: f64) {
        self.check(image, None);
        let images = self.pieces(image, 3);
        let work: Vec<_> = self.bands.iter_mut().zip(images).collect();
        on_threads(work, |(b, i)| b.learn(i, rate));
    }

    /// [`Mog2::learn`] from `learn_from` (image and rate), if given, then [`Mog2::classify`] of
    /// `image`, and, if asked for, the [`Mog2::background_image`] of the model as learned, in
    /// one pass over the pixels; the same result as the separate calls.
    pub fn learn_then_classify(
        &mut self,
        learn_from: Option<(&[u8], f64)>,
        image: &[u8],
        mask: &mut [u8],
        background: Option<&mut [u8]>,
    ) {
        self.check(image, Some(mask.len()));
        if let Some((l, _)) = learn_from {
            self.check(l, None);
        }
        if let Some(b) = &background {
            assert_eq!(b.len(), 3 * self.pixels, "MOG2: background size");
        }
        let lens = self.lens();
        let learns: Vec<Option<(&[u8], f64)>> = match learn_from {
            Some((l, r)) => self
                .pieces(l, 3)
                .into_iter()
                .map(|p| Some((p, r)))
                .collect(),
            None => vec![None; lens.len()],
        };
        let backgrounds: Vec<Option<&mut [u8]>> = match background {
            Some(b) => Self::pieces_mut(&lens, b, 3)
                .into_iter()
                .map(Some)
                .collect(),
            None => (0..lens.len()).map(|_| None).collect(),
        };
        let images = self.pieces(image, 3);
        let masks = Self::pieces_mut(&lens, mask, 1);
        let work: Vec<_> = self
            .bands
            .iter_mut()
            .zip(learns)
            .zip(images)
            .zip(masks)
            .zip(backgrounds)
            .collect();
        on_threads(work, |((((b, l), i), m), bg)| {
            b.learn_then_classify(l, i, m, bg)
        });
    }

    /// The background image (OpenCV's `getBackgroundImage`): per pixel the weighted mean of the
    /// strongest modes up to `background_ratio` of the weight, rounded; packed like the input.
    pub fn background_image(&self) -> Vec<u8> {
        let mut out = vec![0u8; 3 * self.pixels];
        let outs = Self::pieces_mut(&self.lens(), &mut out, 3);
        let work: Vec<_> = self.bands.iter().zip(outs).collect();
        on_threads(work, |(b, o)| b.background_image_into(o));
        out
    }
}

/// The mixtures of a band of pixels.
#[derive(Clone, Debug)]
struct Band {
    params: Mog2Params,
    pixels: usize,
    /// `mixtures` modes per pixel, strongest first, plane by plane: mode `k` of pixel `i` at
    /// `k * pixels + i`. Classifying a background pixel reads its first mode only, so a
    /// classification pass streams one plane of the model instead of all of it (the model is 31
    /// MB at half of 1080p with 3 modes, and the passes wait on memory).
    modes: Vec<Mode>,
    used: Vec<u8>,
    /// Learning steps since the model was (re)initialised: OpenCV's `nframes`, which also counts
    /// its rate-0 passes. Only the automatic rate reads it.
    frames: u64,
}

/// A learning step's constants.
#[derive(Clone, Copy)]
struct Rate {
    alpha: f32,
    one_minus_alpha: f32,
    prune: f32,
}

impl Rate {
    fn new(rate: f64, ct: f32) -> Rate {
        let alpha = rate as f32;
        Rate {
            alpha,
            one_minus_alpha: 1.0 - alpha,
            prune: (-rate * ct as f64) as f32,
        }
    }
}

impl Band {
    /// A band of `pixels` pixels (3 channels each), empty until the first frame.
    /// `params.mixtures` is taken within 1 to [`MAX_MIXTURES`].
    fn new(pixels: usize, params: Mog2Params) -> Band {
        let k = params.mixtures.clamp(1, MAX_MIXTURES);
        Band {
            params: Mog2Params {
                mixtures: k,
                ..params
            },
            pixels,
            modes: vec![Mode::default(); pixels * k],
            used: vec![0; pixels],
            frames: 0,
        }
    }

    /// Sets the shadow threshold `tau` (OpenCV's `setShadowThreshold`).
    fn set_shadow_tau(&mut self, tau: f32) {
        self.params.shadow_tau = tau;
    }

    /// A band's pieces are cut to its size by [`Mog2`], which checks the whole images.
    fn check(&self, image: &[u8], mask_len: Option<usize>) {
        debug_assert_eq!(image.len(), 3 * self.pixels, "MOG2 band: image size");
        debug_assert!(
            mask_len.is_none_or(|n| n == self.pixels),
            "MOG2 band: mask size"
        );
    }

    /// The learning rate of a frame as OpenCV's `apply(image, mask, rate)` takes it (negative:
    /// automatic), advancing the frame counter and reinitialising the model where OpenCV does
    /// (the first frame, or a rate of 1 or more).
    fn next_rate(&mut self, rate: f64) -> Rate {
        if self.frames == 0 || rate >= 1.0 {
            self.used.iter_mut().for_each(|u| *u = 0);
            self.frames = 0;
        }
        self.frames += 1;
        let r = if rate >= 0.0 && self.frames > 1 {
            rate
        } else {
            1.0 / (2 * self.frames).min(self.params.history.max(1) as u64) as f64
        };
        Rate::new(r, self.params.complexity_reduction)
    }

    /// OpenCV's `apply`: classifies `image` into `mask` (0 background, `shadow_value` shadow,
    /// 255 foreground) and learns from it at `rate` (negative: automatic).
    fn apply(&mut self, image: &[u8], rate: f64, mask: &mut [u8]) {
        self.check(image, Some(mask.len()));
        let r = self.next_rate(rate);
        let n = self.pixels;
        for (i, (px, m)) in image.chunks_exact(3).zip(mask.iter_mut()).enumerate() {
            let data = [px[0] as f32, px[1] as f32, px[2] as f32];
            let background = update_strided(
                &self.params,
                &mut self.modes,
                n,
                i,
                &mut self.used[i],
                data,
                r,
            );
            *m = label(&self.params, self.pixel(i), data, background);
        }
    }

    /// Classifies `image` against the model as it is (OpenCV's `apply` at rate 0, without its
    /// rounding of the weights).
    fn classify(&self, image: &[u8], mask: &mut [u8]) {
        self.check(image, Some(mask.len()));
        for (i, (px, m)) in image.chunks_exact(3).zip(mask.iter_mut()).enumerate() {
            let data = [px[0] as f32, px[1] as f32, px[2] as f32];
            *m = classify_pixel(&self.params, self.pixel(i), data);
        }
    }

    /// Pixel `i`'s modes in use.
    #[inline(always)]
    fn pixel(&self, i: usize) -> Strided<'_> {
        Strided {
            planes: &self.modes,
            pixels: self.pixels,
            i,
            len: self.used[i] as usize,
        }
    }

    /// Learns from `image` at `rate` (negative: automatic) without classifying it.
    fn learn(&mut self, image: &[u8], rate: f64) {
        self.check(image, None);
        let r = self.next_rate(rate);
        let n = self.pixels;
        for (i, px) in image.chunks_exact(3).enumerate() {
            let data = [px[0] as f32, px[1] as f32, px[2] as f32];
            update_strided(
                &self.params,
                &mut self.modes,
                n,
                i,
                &mut self.used[i],
                data,
                r,
            );
        }
    }

    /// One band's [`Mog2::learn_then_classify`], in one pass over its pixels.
    fn learn_then_classify(
        &mut self,
        learn_from: Option<(&[u8], f64)>,
        image: &[u8],
        mask: &mut [u8],
        background: Option<&mut [u8]>,
    ) {
        self.check(image, Some(mask.len()));
        if let Some((l, _)) = learn_from {
            self.check(l, None);
        }
        debug_assert!(background
            .as_ref()
            .is_none_or(|b| b.len() == 3 * self.pixels));
        match (learn_from, background) {
            (Some((l, rate)), Some(b)) => {
                let r = self.next_rate(rate);
                self.pass::<true, true>(l, r, image, mask, b)
            }
            (Some((l, rate)), None) => {
                let r = self.next_rate(rate);
                self.pass::<true, false>(l, r, image, mask, &mut [])
            }
            (None, Some(b)) => self.pass::<false, true>(&[], Rate::new(0.0, 0.0), image, mask, b),
            (None, None) => self.classify(image, mask),
        }
    }

    /// [`Mog2::learn_then_classify`]'s pass, one copy per combination of its steps.
    fn pass<const LEARN: bool, const BACKGROUND: bool>(
        &mut self,
        learn_from: &[u8],
        r: Rate,
        image: &[u8],
        mask: &mut [u8],
        background: &mut [u8],
    ) {
        let p = self.params;
        let n = self.pixels;
        let mut learn = learn_from.chunks_exact(3);
        let mut out = background.chunks_exact_mut(3);
        for (i, (px, m)) in image.chunks_exact(3).zip(mask.iter_mut()).enumerate() {
            if LEARN {
                if let Some(l) = learn.next() {
                    let l = [l[0] as f32, l[1] as f32, l[2] as f32];
                    update_strided(&p, &mut self.modes, n, i, &mut self.used[i], l, r);
                }
            }
            let data = [px[0] as f32, px[1] as f32, px[2] as f32];
            *m = classify_pixel(&p, self.pixel(i), data);
            if BACKGROUND {
                if let Some(o) = out.next() {
                    o.copy_from_slice(&background_pixel(&p, self.pixel(i)));
                }
            }
        }
    }

    /// The background image (OpenCV's `getBackgroundImage`): per pixel the weighted mean of the
    /// strongest modes up to `background_ratio` of the weight, rounded; packed like the input.
    fn background_image_into(&self, out: &mut [u8]) {
        for (i, o) in out.chunks_exact_mut(3).enumerate() {
            o.copy_from_slice(&background_pixel(&self.params, self.pixel(i)));
        }
    }
}

/// Pixel `i`'s first `len` modes (its modes in use, strongest first) in the plane-major store.
#[derive(Clone, Copy)]
struct Strided<'a> {
    planes: &'a [Mode],
    pixels: usize,
    i: usize,
    len: usize,
}

impl Strided<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.len
    }
    #[inline(always)]
    fn get(&self, k: usize) -> &Mode {
        &self.planes[k * self.pixels + self.i]
    }
}

/// [`update_pixel`] on pixel `i` of the plane-major store: its modes in use are copied out and
/// back (every slot the update can write lies below the larger of the counts before and after).
/// Returns the background test's result.
#[inline(always)]
fn update_strided(
    p: &Mog2Params,
    planes: &mut [Mode],
    pixels: usize,
    i: usize,
    used: &mut u8,
    data: [f32; 3],
    r: Rate,
) -> bool {
    let before = *used as usize;
    let mut local = [Mode::default(); MAX_MIXTURES];
    for (k, m) in local.iter_mut().enumerate().take(before) {
        *m = planes[k * pixels + i];
    }
    let background = update_pixel(p, &mut local[..p.mixtures], used, data, r);
    for (k, m) in local.iter().enumerate().take(before.max(*used as usize)) {
        planes[k * pixels + i] = *m;
    }
    background
}

/// One pixel of the background image: the weighted mean of its strongest modes up to
/// `background_ratio` of the weight, rounded to the nearest (ties to even, as OpenCV's
/// `saturate_cast`).
#[inline(always)]
fn background_pixel(p: &Mog2Params, modes: Strided) -> [u8; 3] {
    let mut mean = [0f32; 3];
    let mut total = 0f32;
    for k in 0..modes.len() {
        let g = modes.get(k);
        for (m, gm) in mean.iter_mut().zip(g.mean) {
            *m += g.weight * gm;
        }
        total += g.weight;
        if total > p.background_ratio {
            break;
        }
    }
    let inv = if total.abs() > f32::EPSILON {
        1.0 / total
    } else {
        0.0
    };
    mean.map(|m| round_to_u8(m * inv))
}

/// `v` rounded to the nearest integer, ties to even (as `cvRound`), and saturated to a byte.
/// The sum with 2^23 rounds in the FPU's default mode; `round_ties_even` is a library call on
/// x86-64 without SSE4.1 and took most of a background image's time.
#[inline(always)]
fn round_to_u8(v: f32) -> u8 {
    const SHIFT: f32 = 8_388_608.0; // 2^23
    if v.is_nan() || v <= 0.0 {
        0
    } else if v >= 255.0 {
        255
    } else {
        ((v + SHIFT) - SHIFT) as u8
    }
}

/// The squared distance of `data` to a mode's mean, and the differences.
#[inline(always)]
fn distance2(g: &Mode, data: [f32; 3]) -> (f32, [f32; 3]) {
    let d = [
        g.mean[0] - data[0],
        g.mean[1] - data[1],
        g.mean[2] - data[2],
    ];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2], d)
}

/// Whether `data` is background for these modes (strongest first), as MOG2's update decides it
/// before changing anything: a mode matched within `Tb` while the stronger modes' weight is under
/// `TB`, looking no further than the first mode within `Tg`.
#[inline(always)]
fn is_background(p: &Mog2Params, modes: Strided, data: [f32; 3]) -> bool {
    let mut total = 0f32;
    for k in 0..modes.len() {
        let g = modes.get(k);
        let (d2, _) = distance2(g, data);
        if total < p.background_ratio && d2 < p.var_threshold * g.var {
            return true;
        }
        if d2 < p.var_threshold_gen * g.var {
            return false;
        }
        total += g.weight;
    }
    false
}

/// The mask value of a pixel whose background test gave `background`.
#[inline(always)]
fn label(p: &Mog2Params, modes: Strided, data: [f32; 3], background: bool) -> u8 {
    if background {
        0
    } else if p.detect_shadows && is_shadow(p, modes, data) {
        p.shadow_value
    } else {
        255
    }
}

#[inline(always)]
fn classify_pixel(p: &Mog2Params, modes: Strided, data: [f32; 3]) -> u8 {
    let background = is_background(p, modes, data);
    label(p, modes, data, background)
}

/// Prati et al.'s test over the background modes: `data` is a darker copy of a mode's mean
/// (brightness ratio `a` in `[tau, 1]`) with a colour distortion within `Tb` of its variance
/// scaled by `a^2`.
#[inline(always)]
fn is_shadow(p: &Mog2Params, modes: Strided, data: [f32; 3]) -> bool {
    let mut total = 0f32;
    for k in 0..modes.len() {
        let g = modes.get(k);
        let m = g.mean;
        let num = data[0] * m[0] + data[1] * m[1] + data[2] * m[2];
        let den = m[0] * m[0] + m[1] * m[1] + m[2] * m[2];
        if den == 0.0 {
            return false;
        }
        if num <= den && num >= p.shadow_tau * den {
            let a = num / den;
            let mut d2 = 0f32;
            for c in 0..3 {
                let d = a * m[c] - data[c];
                d2 += d * d;
            }
            if d2 < p.var_threshold * g.var * a * a {
                return true;
            }
        }
        total += g.weight;
        if total > p.background_ratio {
            return false;
        }
    }
    false
}

/// One pixel's update (Zivkovic & van der Heijden 2006) in OpenCV's order; returns the
/// background test's result for `data`.
#[inline(always)]
fn update_pixel(
    p: &Mog2Params,
    modes: &mut [Mode],
    used: &mut u8,
    data: [f32; 3],
    r: Rate,
) -> bool {
    let mut background = false;
    let mut fits = false;
    let mut nmodes = *used as usize;
    let mut total = 0f32;
    let (var_min, var_max) = if p.var_min < p.var_max {
        (p.var_min, p.var_max)
    } else {
        (p.var_max, p.var_min)
    };
    let mut mode = 0;
    while mode < nmodes {
        let mut weight = r.one_minus_alpha * modes[mode].weight + r.prune;
        let mut swaps = 0;
        if !fits {
            let var = modes[mode].var;
            let (d2, d) = distance2(&modes[mode], data);
            if total < p.background_ratio && d2 < p.var_threshold * var {
                background = true;
            }
            if d2 < p.var_threshold_gen * var {
                fits = true;
                weight += r.alpha;
                let k = r.alpha / weight;
                let g = &mut modes[mode];
                for (m, dc) in g.mean.iter_mut().zip(d) {
                    *m -= k * dc;
                }
                // OpenCV's MAX then MIN (plain comparisons: `f32::max` handles NaN and cost
                // a fifth of the pass).
                let v = var + k * (d2 - var);
                let v = if v < var_min { var_min } else { v };
                g.var = if v > var_max { var_max } else { v };
                // Only the matched mode's weight grew: move it up to its place.
                let mut i = mode;
                while i > 0 {
                    if weight < modes[i - 1].weight {
                        break;
                    }
                    swaps += 1;
                    modes.swap(i, i - 1);
                    i -= 1;
                }
            }
        }
        if weight < -r.prune {
            weight = 0.0;
            nmodes -= 1;
        }
        modes[mode - swaps].weight = weight;
        total += weight;
        mode += 1;
    }
    // A pixel that agrees with no mode keeps weights of zero (a new mode follows).
    let inv = if total.abs() > f32::EPSILON {
        1.0 / total
    } else {
        0.0
    };
    for g in &mut modes[..nmodes] {
        g.weight *= inv;
    }
    if !fits && r.alpha > 0.0 {
        let k = modes.len();
        let m = if nmodes == k {
            k - 1
        } else {
            nmodes += 1;
            nmodes - 1
        };
        if nmodes == 1 {
            modes[m].weight = 1.0;
        } else {
            modes[m].weight = r.alpha;
            for g in &mut modes[..nmodes - 1] {
                g.weight *= r.one_minus_alpha;
            }
        }
        modes[m].mean = data;
        modes[m].var = p.var_init;
        let mut i = nmodes - 1;
        while i > 0 {
            if r.alpha < modes[i - 1].weight {
                break;
            }
            modes.swap(i, i - 1);
            i -= 1;
        }
    }
    *used = nmodes as u8;
    background
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Mat, Ptr};
    use opencv::prelude::*;
    use opencv::video;
    use rand::{Rng, SeedableRng};

    const W: usize = 64;
    const H: usize = 48;

    /// A road-like background with noise, a moving bright and a moving dark block, a darker copy
    /// of the background (a shadow) beside the bright one, and a global lighting drift.
    fn frames(n: usize, seed: u64) -> Vec<Vec<u8>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|t| {
                let mut f = vec![0u8; 3 * W * H];
                let light = 1.0 + 0.002 * t as f32;
                for y in 0..H {
                    for x in 0..W {
                        let base = [
                            90.0 + x as f32,
                            100.0 + y as f32,
                            110.0 + (x + y) as f32 / 2.0,
                        ];
                        let (bx, dx) = ((t * 2) % W, (W - 1) - (t * 3) % W);
                        let bright = x >= bx && x < bx + 8 && (10..20).contains(&y);
                        let shadow = x >= bx && x < bx + 8 && (20..26).contains(&y);
                        let dark = x + 6 > dx && x <= dx && (30..40).contains(&y);
                        for c in 0..3 {
                            let mut v = base[c] * light + rng.gen_range(-3.0..3.0);
                            if bright {
                                v = 230.0 - 20.0 * c as f32;
                            } else if shadow {
                                v *= 0.65;
                            } else if dark {
                                v = 20.0 + 5.0 * c as f32;
                            }
                            f[3 * (y * W + x) + c] = v.clamp(0.0, 255.0) as u8;
                        }
                    }
                }
                f
            })
            .collect()
    }

    fn opencv_model(p: &Mog2Params) -> Ptr<video::BackgroundSubtractorMOG2> {
        let mut m = video::create_background_subtractor_mog2(
            p.history as i32,
            p.var_threshold as f64,
            p.detect_shadows,
        )
        .unwrap();
        m.set_n_mixtures(p.mixtures as i32).unwrap();
        m.set_shadow_threshold(p.shadow_tau as f64).unwrap();
        m
    }

    fn mat_of(f: &[u8]) -> Mat {
        Mat::new_rows_cols_with_data(H as i32, (3 * W) as i32, f)
            .unwrap()
            .reshape(3, H as i32)
            .unwrap()
            .try_clone()
            .unwrap()
    }

    fn cv_apply(m: &mut Ptr<video::BackgroundSubtractorMOG2>, f: &[u8], rate: f64) -> Vec<u8> {
        let mut fg = Mat::default();
        BackgroundSubtractorMOG2Trait::apply(m, &mat_of(f), &mut fg, rate).unwrap();
        fg.data_bytes().unwrap().to_vec()
    }

    fn cv_background(m: &Ptr<video::BackgroundSubtractorMOG2>) -> Vec<u8> {
        let mut bg = Mat::default();
        m.get_background_image(&mut bg).unwrap();
        bg.data_bytes().unwrap().to_vec()
    }

    /// The rates of the test sequence: the first frame, automatic, fixed, none, re-initialised.
    fn rate_at(t: usize) -> f64 {
        match t {
            0..=9 => -1.0,
            30 => 1.0,
            _ if t.is_multiple_of(7) => 0.0,
            _ => 0.02,
        }
    }

    #[test]
    fn rounding_is_to_the_nearest_even_and_saturates() {
        for (v, r) in [
            (0.5f32, 0u8),
            (1.5, 2),
            (2.5, 2),
            (2.4999, 2),
            (2.5001, 3),
            (-3.0, 0),
            (254.5, 254),
            (254.6, 255),
            (300.0, 255),
            (f32::NAN, 0),
        ] {
            assert_eq!(round_to_u8(v), r, "{v}");
        }
        for k in 0..=2550 {
            let v = k as f32 / 10.0;
            assert_eq!(round_to_u8(v), v.round_ties_even() as u8, "{v}");
        }
    }

    #[test]
    fn apply_matches_opencv() {
        for mixtures in [3, 5] {
            let p = Mog2Params {
                mixtures,
                ..Mog2Params::default()
            };
            let mut ours = Mog2::new(W * H, p);
            let mut cv = opencv_model(&p);
            let mut mask = vec![0u8; W * H];
            let mut labels = [0usize; 3];
            for (t, f) in frames(400, 7).iter().enumerate() {
                let theirs = cv_apply(&mut cv, f, rate_at(t));
                ours.apply(f, rate_at(t), &mut mask);
                assert_eq!(mask, theirs, "mask of frame {t}, {mixtures} modes");
                for &v in &mask {
                    labels[match v {
                        0 => 0,
                        127 => 1,
                        _ => 2,
                    }] += 1;
                }
                if t % 10 == 9 {
                    assert_eq!(
                        ours.background_image(),
                        cv_background(&cv),
                        "background at {t}"
                    );
                }
            }
            // The sequence exercises every label.
            assert!(labels.iter().all(|&n| n > 100), "{labels:?}");
        }
    }

    #[test]
    fn classification_matches_opencv_at_rate_zero() {
        let p = Mog2Params {
            mixtures: 3,
            ..Mog2Params::default()
        };
        let mut ours = Mog2::new(W * H, p);
        let mut cv = opencv_model(&p);
        let fs = frames(40, 11);
        let mut mask = vec![0u8; W * H];
        for (t, f) in fs.iter().enumerate() {
            if t == 0 {
                cv_apply(&mut cv, f, 1.0);
                ours.apply(f, 1.0, &mut mask);
                continue;
            }
            // OpenCV classifies at rate 0 (and rewrites the weights), then both learn.
            let theirs = cv_apply(&mut cv, f, 0.0);
            ours.classify(f, &mut mask);
            assert_eq!(mask, theirs, "frame {t}");
            cv_apply(&mut cv, f, 0.05);
            ours.apply(f, 0.05, &mut mask);
        }
    }

    #[test]
    fn learning_carried_into_the_next_classification_is_the_same_as_two_passes() {
        let p = Mog2Params {
            mixtures: 3,
            ..Mog2Params::default()
        };
        let fs = frames(30, 3);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut a, mut b) = (Mog2::new(W * H, p), Mog2::new(W * H, p));
        let (mut ma, mut mb) = (vec![0u8; W * H], vec![0u8; W * H]);
        a.apply(&fs[0], 1.0, &mut ma);
        b.apply(&fs[0], 1.0, &mut mb);
        for t in 1..fs.len() {
            // A learning image unlike the frame: some pixels replaced by the background.
            let bg = a.background_image();
            let mut learn = fs[t - 1].clone();
            for i in 0..W * H {
                if rng.gen_bool(0.3) {
                    learn[3 * i..3 * i + 3].copy_from_slice(&bg[3 * i..3 * i + 3]);
                }
            }
            let rate = if t % 4 == 0 { -1.0 } else { 0.04 };
            // With and without a pending step; the background image in the same pass.
            let pending = (t % 3 != 0).then_some((learn.as_slice(), rate));
            if let Some((l, r)) = pending {
                a.learn(l, r);
            }
            a.classify(&fs[t], &mut ma);
            let mut bg_b = vec![0u8; 3 * W * H];
            b.learn_then_classify(pending, &fs[t], &mut mb, Some(&mut bg_b));
            assert_eq!(a.background_image(), bg_b, "frame {t}");
            assert_eq!(ma, mb, "frame {t}");
            assert_eq!(a.pixel_modes(), b.pixel_modes());
        }
    }

    /// Threads become bands of at least 64 Ki pixels, at most 4.
    #[test]
    fn threads_are_capped_by_the_band_size_and_count() {
        let p = Mog2Params {
            mixtures: 1,
            ..Mog2Params::default()
        };
        for (pixels, threads, bands) in [
            (W * H, 8, 1),
            (3 << 16, 8, 3),
            (5 << 16, 8, MAX_BANDS),
            (5 << 16, 2, 2),
            (5 << 16, 1, 1),
            (5 << 16, 0, 1),
        ] {
            let m = Mog2::with_threads(pixels, p, threads);
            assert_eq!(m.bands(), bands, "{pixels} px on {threads} threads");
        }
    }

    /// Bands change nothing: 1, 3 and 7 bands (uneven sizes) through every pass, with a
    /// re-initialisation and a new shadow threshold, give the same masks, background images
    /// and modes bit for bit.
    #[test]
    fn bands_give_the_same_model_as_one() {
        let p = Mog2Params {
            mixtures: 3,
            ..Mog2Params::default()
        };
        let fs = frames(60, 11);
        let mut models: Vec<Mog2> = [1, 3, 7]
            .iter()
            .map(|&k| Mog2::with_bands(W * H, p, k))
            .collect();
        assert_eq!(
            models.iter().map(Mog2::bands).collect::<Vec<_>>(),
            [1, 3, 7]
        );
        let mut foreground_frames = 0;
        for (t, f) in fs.iter().enumerate() {
            let mut outs = Vec::new();
            for m in &mut models {
                let mut mask = vec![0u8; W * H];
                let mut bg = vec![0u8; 3 * W * H];
                if t == 20 {
                    m.set_shadow_tau(0.7);
                }
                match t % 4 {
                    0 => m.apply(f, rate_at(t), &mut mask),
                    1 => {
                        m.learn(f, rate_at(t));
                        m.classify(f, &mut mask);
                    }
                    2 => {
                        m.learn_then_classify(Some((&fs[t - 1], 0.05)), f, &mut mask, Some(&mut bg))
                    }
                    _ => m.learn_then_classify(None, f, &mut mask, None),
                }
                outs.push((mask, bg, m.background_image(), m.pixel_modes()));
            }
            // Not a test of nothing: the road users show as foreground.
            foreground_frames += usize::from(outs[0].0.contains(&255));
            for o in &outs[1..] {
                assert!(o == &outs[0], "frame {t}");
            }
        }
        eprintln!("{foreground_frames} of {} frames with foreground", fs.len());
        assert!(
            foreground_frames >= fs.len() / 2,
            "{foreground_frames} frames"
        );
    }
}
