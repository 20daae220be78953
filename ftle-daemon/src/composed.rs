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
//!
//! FTLE⁽⁺⁾ of frame k, once frame k + L is in, is `ln σ_max` of
//! `F(t_k → t_{k+L}) = F_{k+L−1} ⋯ F_k`, each `F_j` the inverse of the
//! interval gradient of frame j + 1 at the same particle
//! ([`ftle::compose::forward_factor`]); the last L steps (gradients,
//! factors, origins) are kept, O(N·L). The product is built from the newest
//! frame back along each particle's origins: a particle of frame k whose
//! material point is in frame k + L continues it; a mother whose daughters
//! are all there takes the mean of their products (the gradient of their
//! centre, as the direct evaluation takes the centre's position); one that
//! left, or was reset (eq. 19) after frame k, has no partner (`NaN`,
//! unmatched), as in the direct evaluation.

use crate::daemon::{DaemonError, DirectionResult};
use crate::daemon_store::StoredFrame;
use ftle::compose::{forward_factors, identity, lambda_t, mean, times, ComposedGradients, Product};
use ftle::{FtleParams, FtleVector, IntervalGradient, IntervalGradients, Origin, Validity};
use rayon::prelude::*;
use sph_core::frame::lineage;
use sph_core::Matrix as _;
use sph_wire::ftle_flags;
use std::collections::VecDeque;

/// How FTLE⁽⁻⁾ and FTLE⁽⁺⁾ are evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum BackwardMethod {
    /// The paper's direct evaluation (eqs. 16–18) against the reference
    /// configuration.
    #[default]
    Direct,
    /// The product of frame-to-frame gradients ([`ftle::compose`]), both
    /// directions.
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

/// One frame's step: the interval gradient of every particle, its forward
/// factor (only with a forward lag), where each came from in the frame
/// before, and that frame's particle count.
#[derive(Debug, Clone, Default)]
struct Step<V, M> {
    d: Vec<IntervalGradient<M>>,
    f: Vec<IntervalGradient<M>>,
    origin: Vec<Origin<V>>,
    n_prev: usize,
}

/// The composition state of a stream of frames.
#[derive(Debug)]
pub struct Composer<V: FtleVector> {
    ig: IntervalGradients<V>,
    /// Products since the reference, in the newest frame's order.
    cumulative: ComposedGradients<V>,
    /// The last steps, newest last (with a sliding window or a forward lag).
    steps: VecDeque<Step<V, V::Matrix>>,
    keep: usize,
    /// The cumulative product is kept (no sliding window).
    cumulative_mode: bool,
    /// Forward lag L in frames (0: no FTLE⁽⁺⁾).
    lag: usize,
    max_condition: f64,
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
            cumulative_mode: window.is_none(),
            lag: 0,
            max_condition: params.max_condition,
        })
    }

    /// Also compose FTLE⁽⁺⁾ over a lag of `lag` frames
    /// ([`Composer::forward`]): the last `lag` steps are kept.
    pub fn with_forward_lag(mut self, lag: usize) -> Self {
        self.lag = lag;
        self.keep = self.keep.max(lag);
        self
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
                f: Vec::new(),
                origin: (0..n)
                    .map(|i| Origin::Same {
                        index: i as u32,
                        earlier: present.pos[i],
                    })
                    .collect(),
                n_prev: n,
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
                let f = if self.lag > 0 {
                    forward_factors::<V>(&d, self.max_condition)
                } else {
                    Vec::new()
                };
                Step {
                    d,
                    f,
                    origin,
                    n_prev: prev.len(),
                }
            }
        };
        // The cumulative product is kept only without a sliding window.
        if self.cumulative_mode {
            self.cumulative = if prev.is_none() {
                ComposedGradients::new(n)
            } else {
                self.cumulative.advance(&step.origin, &step.d)
            };
        }
        if self.keep > 0 {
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
        result::<V>(&products, window)
    }

    /// FTLE⁽⁺⁾ of the frame `lag` frames before the newest (`n_old`
    /// particles) over `window` seconds, `lag` ≤ the lag given to
    /// [`Composer::with_forward_lag`]: per particle of that frame,
    /// `λ⁺ = ln σ_max(F)/window` with `F` the product of the forward factors
    /// of the `lag` intervals after it (see the module doc); unmatched where
    /// its material point does not reach the newest frame whole.
    pub fn forward(&self, n_old: usize, window: f64, lag: usize) -> DirectionResult {
        let products = match self.forward_products(lag) {
            Some(p) if p.len() == n_old => p,
            // Fewer steps than the lag, or a caller out of step: unmatched.
            _ => vec![None; n_old],
        };
        result::<V>(&products, window)
    }

    /// The forward products of the particles of the frame `lag` before the
    /// newest, built from the newest frame back (`A ← A · F_j`).
    fn forward_products(&self, lag: usize) -> Option<Vec<Option<Product<V::Matrix>>>> {
        if lag == 0 || lag > self.steps.len() || lag > self.lag {
            return None;
        }
        let newest = self.steps.back()?;
        let mut acc: Vec<Option<Product<V::Matrix>>> =
            vec![Some(identity::<V>()); newest.origin.len()];
        let family = 1usize << V::DIM;
        for s in 0..lag {
            let step = &self.steps[self.steps.len() - 1 - s];
            let contrib: Vec<Option<Product<V::Matrix>>> = acc
                .par_iter()
                .zip(step.f.par_iter())
                .map(|(a, f)| a.as_ref().map(|a| times::<V>(a, f)))
                .collect();
            if contrib.len() != step.origin.len() {
                return None;
            }
            // Per particle of the frame before: its one continuation, or
            // its daughters (all of them), else nothing.
            const NONE: u32 = u32::MAX;
            let mut same = vec![NONE; step.n_prev];
            let mut bad = vec![false; step.n_prev];
            let mut daughters: std::collections::HashMap<u32, Vec<u32>> =
                std::collections::HashMap::new();
            for (c, o) in step.origin.iter().enumerate() {
                match *o {
                    Origin::Same { index, .. } => {
                        let k = index as usize;
                        if k >= step.n_prev {
                            return None;
                        }
                        if same[k] != NONE || daughters.contains_key(&index) {
                            bad[k] = true;
                        }
                        same[k] = c as u32;
                    }
                    Origin::Daughter { mother, .. } => {
                        let k = mother as usize;
                        if k >= step.n_prev {
                            return None;
                        }
                        if same[k] != NONE {
                            bad[k] = true;
                        }
                        daughters.entry(mother).or_default().push(c as u32);
                    }
                    Origin::New => {}
                }
            }
            acc = (0..step.n_prev)
                .map(|k| {
                    if bad[k] {
                        return None;
                    }
                    if same[k] != NONE {
                        return contrib[same[k] as usize];
                    }
                    let kids = daughters.get(&(k as u32))?;
                    if kids.len() != family {
                        return None;
                    }
                    let ps: Option<Vec<Product<V::Matrix>>> =
                        kids.iter().map(|&c| contrib[c as usize]).collect();
                    mean::<V>(&ps?)
                })
                .collect();
        }
        Some(acc)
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

/// λ = λT / window and the flags of each particle's product (`None`:
/// unmatched).
fn result<V: FtleVector>(products: &[Option<Product<V::Matrix>>], window: f64) -> DirectionResult {
    let n = products.len();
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
            res.flags[i] = ftle_flags::DEGENERATE | (u32::from(Validity::ZeroWindow.code()) << 8);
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
