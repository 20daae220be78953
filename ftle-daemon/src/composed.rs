//! FTLE⁽⁻⁾ by composition (issue 17): each frame's interval gradient
//! `D_k = ∂x_{k−1}/∂x_k`, matched by id to the frame before, and the products
//! `G = ∂X/∂x` that [`ftle::compose`] builds from them, so a long window does
//! not saturate (see that module for the why and the measured effect).
//!
//! How each particle of a new frame continues (its *origin* in the frame
//! before):
//! - the same id, the same material point (no reference reset in between):
//!   its own product;
//! - a split daughter (`lineage::mother_of`) whose mother is in the frame
//!   before: the mother's product (the chain rule through the split); in
//!   that interval's estimate each mother's daughters stand as one particle
//!   at their centre, where the mother is (`IntervalGradients::evaluate_origins`);
//! - anything else (new, or its reference reset by eq. 19 when it was
//!   recycled): a new product `G = I`; in a sliding window, a particle whose
//!   chain starts inside the window is unmatched (`NaN`), as in the direct
//!   evaluation.
//!
//! A reset particle is no neighbour in that interval's estimate (its earlier
//! position is not where the material was).

use crate::daemon::{DaemonError, DirectionResult};
use crate::daemon_store::StoredFrame;
use ftle::compose::{identity, lambda_t, times, ComposedGradients, Product};
use ftle::{FtleParams, FtleVector, IntervalGradient, IntervalGradients, Origin, Validity};
use rayon::prelude::*;
use sph_core::frame::lineage;
use sph_core::Matrix as _;
use sph_wire::ftle_flags;
use std::collections::VecDeque;

/// How FTLE⁽⁻⁾ is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum BackwardMethod {
    /// The paper's direct evaluation (eqs. 16–18) against the reference
    /// configuration.
    #[default]
    Direct,
    /// The product of frame-to-frame gradients ([`ftle::compose`]).
    Composed,
}

impl BackwardMethod {
    /// The name used by flags, scene files and run metadata.
    pub fn name(self) -> &'static str {
        match self {
            BackwardMethod::Direct => "direct",
            BackwardMethod::Composed => "composed",
        }
    }

    /// Parse a name given by [`BackwardMethod::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "direct" => Some(BackwardMethod::Direct),
            "composed" => Some(BackwardMethod::Composed),
            _ => None,
        }
    }
}

impl std::str::FromStr for BackwardMethod {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::from_name(s)
            .ok_or_else(|| format!("`{s}` is not an FTLE method: use direct or composed"))
    }
}

/// One frame's step: the interval gradient of every particle and where each
/// came from in the frame before (index there; `None`: a new material point).
#[derive(Debug, Clone, Default)]
struct Step<V, M> {
    d: Vec<IntervalGradient<M>>,
    origin: Vec<Origin<V>>,
}

/// The composition state of a stream of frames.
#[derive(Debug)]
pub struct Composer<V: FtleVector> {
    ig: IntervalGradients<V>,
    /// Products since the reference, in the newest frame's order.
    cumulative: ComposedGradients<V>,
    /// The last steps, newest last (only with a sliding window).
    steps: VecDeque<Step<V, V::Matrix>>,
    keep: usize,
}

impl<V: FtleVector> Composer<V> {
    /// For operator `params`; `window` frames of steps are kept (sliding
    /// window), none for the cumulative product.
    pub fn new(params: FtleParams, window: Option<usize>) -> Result<Self, DaemonError> {
        let ig = IntervalGradients::new(params).map_err(|e| DaemonError::Evaluate {
            index: 0,
            message: e.to_string(),
        })?;
        Ok(Self {
            ig,
            cumulative: ComposedGradients::new(0),
            steps: VecDeque::new(),
            keep: window.unwrap_or(0),
        })
    }

    /// Take in `present`, the frame after `prev` (`None` for the first).
    pub fn on_frame(
        &mut self,
        prev: Option<&StoredFrame<V>>,
        present: &StoredFrame<V>,
    ) -> Result<(), DaemonError> {
        let n = present.len();
        let step = match prev {
            None => Step {
                d: vec![
                    IntervalGradient {
                        d: V::Matrix::IDENTITY,
                        validity: Validity::Valid,
                    };
                    n
                ],
                origin: (0..n)
                    .map(|i| Origin::Same {
                        index: i as u32,
                        earlier: present.pos[i],
                    })
                    .collect(),
            },
            Some(prev) => {
                let origin: Vec<Origin<V>> = (0..n)
                    .map(|i| {
                        let same = prev
                            .find(present.id[i])
                            .filter(|&j| present.same_material_point(i, prev, j));
                        if let Some(j) = same {
                            return Origin::Same {
                                index: j as u32,
                                earlier: prev.pos[j],
                            };
                        }
                        lineage::mother_of(present.id[i])
                            .and_then(|m| prev.find(m))
                            .filter(|&j| present.same_material_point(i, prev, j))
                            .map_or(Origin::New, |j| Origin::Daughter {
                                mother: j as u32,
                                earlier: prev.pos[j],
                            })
                    })
                    .collect();
                let mut d = Vec::with_capacity(n);
                self.ig
                    .evaluate_origins(&present.volume, &present.pos, &origin, &mut d)
                    .map_err(|e| DaemonError::Evaluate {
                        index: present.header.index,
                        message: e.to_string(),
                    })?;
                Step { d, origin }
            }
        };
        // The cumulative product is kept only without a sliding window.
        if self.keep == 0 {
            self.cumulative = if prev.is_none() {
                ComposedGradients::new(n)
            } else {
                self.cumulative.advance(&step.origin, &step.d)
            };
        } else {
            if self.steps.len() == self.keep {
                self.steps.pop_front();
            }
            self.steps.push_back(step);
        }
        Ok(())
    }

    /// FTLE⁽⁻⁾ of the newest frame over `window` seconds: with `back = None`
    /// since the reference (the cumulative product), or over the last `back`
    /// frames (a sliding window: the caller caps `back` at the frames held
    /// before the newest, as the direct evaluation does).
    pub fn backward(&self, n: usize, window: f64, back: Option<usize>) -> DirectionResult {
        let products: Vec<Option<Product<V::Matrix>>> = match back {
            // (Empty when the composer keeps a sliding window instead.)
            None => (0..n)
                .map(|i| (i < self.cumulative.len()).then(|| *self.cumulative.product(i)))
                .collect(),
            Some(w) => {
                let w = w.min(self.steps.len());
                (0..n).into_par_iter().map(|i| self.chain(i, w)).collect()
            }
        };
        let mut res = DirectionResult {
            lambda: vec![f64::NAN; n],
            flags: vec![ftle_flags::UNMATCHED; n],
            window,
            unmatched: 0,
        };
        for (i, p) in products.iter().enumerate() {
            let Some(p) = p else {
                res.unmatched += 1;
                continue;
            };
            if window <= FtleParams::DEFAULT_MIN_WINDOW {
                res.lambda[i] = 0.0;
                res.flags[i] =
                    ftle_flags::DEGENERATE | (u32::from(Validity::ZeroWindow.code()) << 8);
                continue;
            }
            res.lambda[i] = lambda_t::<V>(p) / window;
            res.flags[i] = match p.worst() {
                Validity::Valid => 0,
                v => ftle_flags::DEGENERATE | (u32::from(v.code()) << 8),
            };
        }
        res
    }

    /// The product of the newest `w` steps' factors for particle `i` of the
    /// newest frame, oldest factor leftmost; `None` when its chain starts
    /// inside the window.
    fn chain(&self, i: usize, w: usize) -> Option<Product<V::Matrix>> {
        let mut idx = i;
        let mut factors = Vec::with_capacity(w);
        for s in 0..w {
            let step = &self.steps[self.steps.len() - 1 - s];
            factors.push(step.d.get(idx)?);
            idx = step.origin.get(idx)?.index()? as usize;
        }
        Some(
            factors
                .iter()
                .rev()
                .fold(identity::<V>(), |p, d| times::<V>(&p, d)),
        )
    }
}
