//! The optional appearance term of the association (DeepSORT's idea, Wojke et al. 2017): each
//! detection may carry an embedding of its image crop from a re-identification model
//! ([`crate::masks::reid`]), each track keeps an exponential moving average of its detections'
//! embeddings (StrongSORT's EMA bank, Du et al. 2023, in place of DeepSORT's gallery of the last
//! 100: one vector per track, a bounded cost per pair), and a pair's cosine distance gates the
//! pair and adds to its cost. Off by default ([`super::TrackerOptions::appearance`]): the
//! simulator's road users are flat-coloured boxes, and the footprint on the ground already
//! separates road users a camera sees apart.
//!
//! Pure: no model, no I/O. The embeddings are L2-normalised where they are made
//! ([`crate::domain::normalized_embedding`]), so the cosine distance is `1 - a.b`, in [0, 2].

use crate::domain::cosine_distance;

/// How the appearance enters the association.
#[derive(Clone, Debug, PartialEq)]
pub struct AppearanceOptions {
    /// Weight of the cosine distance in the association cost (the distance term, `d^2 / gate`,
    /// and `1 - IoU` are in [0, 1] each). DeepSORT weighs appearance 1 against motion 0 and
    /// gates by motion; StrongSORT 0.98 / 0.02. 1 here: the ground footprint is a strong cue,
    /// which a crop's embedding should not outvote.
    pub weight: f64,
    /// A pair farther apart than this cosine distance is never associated (DeepSORT's
    /// `max_cosine_distance` 0.2; BoT-SORT 0.25). 0.4 here: the two cameras of a scene see a
    /// road user from different sides, and a track's average mixes them.
    pub max_distance: f64,
    /// The track's average keeps this share of itself per new embedding (StrongSORT: 0.9).
    pub ema_keep: f32,
}

impl Default for AppearanceOptions {
    fn default() -> Self {
        AppearanceOptions {
            weight: 1.0,
            max_distance: 0.4,
            ema_keep: 0.9,
        }
    }
}

/// A track's appearance: the running average of its detections' embeddings, kept unit length.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Appearance {
    mean: Option<Vec<f32>>,
}

impl Appearance {
    /// The average so far, unit length (`None` before the first embedding).
    pub fn mean(&self) -> Option<&[f32]> {
        self.mean.as_deref()
    }

    /// Takes one detection's embedding: `keep * mean + (1 - keep) * e`, normalised. An
    /// embedding of another length (another model) replaces the average.
    pub fn update(&mut self, e: &[f32], keep: f32) {
        match &mut self.mean {
            Some(m) if m.len() == e.len() => {
                for (x, y) in m.iter_mut().zip(e) {
                    *x = keep * *x + (1.0 - keep) * y;
                }
                let n = m.iter().map(|x| x * x).sum::<f32>().sqrt();
                if n > 0.0 && n.is_finite() {
                    for x in m.iter_mut() {
                        *x /= n;
                    }
                } else {
                    self.mean = Some(e.to_vec());
                }
            }
            _ => self.mean = Some(e.to_vec()),
        }
    }

    /// Cosine distance of a detection's embedding from the average; `None` when either is
    /// missing.
    pub fn distance(&self, e: Option<&[f32]>) -> Option<f64> {
        cosine_distance(self.mean.as_deref()?, e?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::normalized_embedding as normalized;

    #[test]
    fn normalised_vectors_have_cosine_distances_of_their_angle() {
        let a = normalized(vec![3.0, 0.0]).unwrap();
        let b = normalized(vec![1.0, 1.0]).unwrap();
        let d = cosine_distance(&a, &b).unwrap();
        assert!(
            (d - (1.0 - std::f64::consts::FRAC_1_SQRT_2)).abs() < 1e-6,
            "{d}"
        );
        assert!(cosine_distance(&a, &a).unwrap().abs() < 1e-7);
        assert_eq!(cosine_distance(&a, &[1.0, 0.0, 0.0]), None);
        assert!(normalized(vec![0.0, 0.0]).is_none());
        assert!(normalized(vec![f32::NAN, 1.0]).is_none());
        assert!(normalized(Vec::new()).is_none());
    }

    #[test]
    fn the_average_follows_its_embeddings_at_the_rate_it_keeps() {
        let red = normalized(vec![1.0, 0.0, 0.0]).unwrap();
        let blue = normalized(vec![0.0, 0.0, 1.0]).unwrap();
        let mut a = Appearance::default();
        assert_eq!(a.distance(Some(&red)), None);
        a.update(&red, 0.9);
        assert!(a.distance(Some(&red)).unwrap().abs() < 1e-7);
        assert!((a.distance(Some(&blue)).unwrap() - 1.0).abs() < 1e-7);
        // One blue view moves it a tenth of the way (before normalising): still red.
        a.update(&blue, 0.9);
        let m = a.mean().unwrap();
        assert!((m[2] / m[0] - 0.1 / 0.9).abs() < 1e-6);
        assert!(a.distance(Some(&red)).unwrap() < 0.01);
        // Many blue views make it blue.
        for _ in 0..60 {
            a.update(&blue, 0.9);
        }
        assert!(a.distance(Some(&blue)).unwrap() < 1e-3);
        assert_eq!(a.distance(None), None);
    }
}
