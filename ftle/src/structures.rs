//! Coherent structures as connected sets of high-FTLE particles (issue 18,
//! the paper's Fig. 12): the particles with λT above a threshold, joined
//! wherever two lie within a link distance of each other (the kernel
//! support 2h by default), form the structures; a vortex tube along a hull
//! is one whose extent along the hull exceeds a given length.
//!
//! The search is O(N): points are hashed into cubic cells of the link
//! length and each is compared with the 27 cells around its own, joined by
//! union–find. The result does not depend on the order of the points beyond
//! the order of the list (structures are sorted by size, then by their
//! smallest member index).

use glam::DVec3;
use std::collections::HashMap;

/// One connected set of particles.
#[derive(Debug, Clone, PartialEq)]
pub struct Structure {
    /// Indices of its particles (into the positions given), ascending.
    pub members: Vec<usize>,
    /// Lower corner of its bounding box.
    pub lo: DVec3,
    /// Upper corner of its bounding box.
    pub hi: DVec3,
    /// Mean position of its particles.
    pub centroid: DVec3,
}

impl Structure {
    /// Its extent (bounding-box size) along each axis.
    pub fn extent(&self) -> DVec3 {
        self.hi - self.lo
    }
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// The connected components of `pos` under the relation "within `link` of
/// each other" (transitively), largest first. Non-finite positions belong to
/// none. `link` must be finite and positive; otherwise every finite point is
/// its own component.
pub fn components(pos: &[DVec3], link: f64) -> Vec<Structure> {
    let n = pos.len();
    let mut parent: Vec<usize> = (0..n).collect();
    let ok: Vec<bool> = pos.iter().map(|p| p.is_finite()).collect();
    if link.is_finite() && link > 0.0 {
        let cell = |p: DVec3| {
            let c = (p / link).floor();
            (c.x as i64, c.y as i64, c.z as i64)
        };
        let mut cells: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
        for i in (0..n).filter(|&i| ok[i]) {
            cells.entry(cell(pos[i])).or_default().push(i);
        }
        let l2 = link * link;
        for i in (0..n).filter(|&i| ok[i]) {
            let (cx, cy, cz) = cell(pos[i]);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let Some(js) = cells.get(&(cx + dx, cy + dy, cz + dz)) else {
                            continue;
                        };
                        for &j in js.iter().filter(|&&j| j > i) {
                            if pos[i].distance_squared(pos[j]) <= l2 {
                                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                                if a != b {
                                    parent[a.max(b)] = a.min(b);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    let mut by_root: HashMap<usize, Vec<usize>> = HashMap::new();
    for i in (0..n).filter(|&i| ok[i]) {
        let r = find(&mut parent, i);
        by_root.entry(r).or_default().push(i);
    }
    let mut out: Vec<Structure> = by_root
        .into_values()
        .map(|members| {
            let (mut lo, mut hi, mut sum) = (
                DVec3::splat(f64::INFINITY),
                DVec3::splat(f64::NEG_INFINITY),
                DVec3::ZERO,
            );
            for &i in &members {
                lo = lo.min(pos[i]);
                hi = hi.max(pos[i]);
                sum += pos[i];
            }
            let centroid = sum / members.len() as f64;
            Structure {
                members,
                lo,
                hi,
                centroid,
            }
        })
        .collect();
    out.sort_by(|a, b| {
        b.members
            .len()
            .cmp(&a.members.len())
            .then(a.members[0].cmp(&b.members[0]))
    });
    out
}

/// The structures of the particles whose value exceeds `threshold` (NaN
/// never does), their `members` indexing `pos`.
pub fn above(pos: &[DVec3], vals: &[f64], threshold: f64, link: f64) -> Vec<Structure> {
    let keep: Vec<usize> = (0..pos.len().min(vals.len()))
        .filter(|&i| vals[i] > threshold)
        .collect();
    let sub: Vec<DVec3> = keep.iter().map(|&i| pos[i]).collect();
    components(&sub, link)
        .into_iter()
        .map(|mut s| {
            for m in &mut s.members {
                *m = keep[*m];
            }
            s
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two tubes along x (40 points 0.05 apart at y = ±0.3), one short blob,
    /// a lone point and low-value points between the tubes that would join
    /// them if they passed the threshold.
    fn field() -> (Vec<DVec3>, Vec<f64>) {
        let mut pos = Vec::new();
        let mut vals = Vec::new();
        for k in 0..40 {
            let x = 0.05 * k as f64;
            pos.push(DVec3::new(x, 0.3, 0.0));
            vals.push(3.0);
            pos.push(DVec3::new(x, -0.3, 0.0));
            vals.push(2.5);
        }
        for k in 0..13 {
            // A bridge of low values from one tube to the other.
            pos.push(DVec3::new(1.0, -0.3 + 0.05 * k as f64, 0.0));
            vals.push(1.0);
        }
        for k in 0..5 {
            pos.push(DVec3::new(3.0 + 0.04 * k as f64, 0.0, 0.0));
            vals.push(4.0);
        }
        pos.push(DVec3::new(5.0, 5.0, 5.0));
        vals.push(9.0);
        pos.push(DVec3::new(f64::NAN, 0.0, 0.0));
        vals.push(9.0);
        (pos, vals)
    }

    #[test]
    fn tubes_are_the_long_components_above_the_threshold() {
        let (pos, vals) = field();
        let s = above(&pos, &vals, 2.0, 0.06);
        let sizes: Vec<usize> = s.iter().map(|s| s.members.len()).collect();
        assert_eq!(sizes, vec![40, 40, 5, 1], "the NaN position joins none");
        let long: Vec<&Structure> = s.iter().filter(|s| s.extent().x >= 1.5).collect();
        assert_eq!(long.len(), 2);
        assert!((long[0].extent().x - 1.95).abs() < 1e-12);
        assert!((long[0].centroid.y - 0.3).abs() < 1e-12, "{:?}", long[0]);
        assert!((long[1].centroid.y + 0.3).abs() < 1e-12);
        assert!(s[0].members.iter().all(|&i| vals[i] == 3.0));
        // With the bridge above the threshold the two tubes are one.
        let s = above(&pos, &vals, 0.5, 0.06);
        assert_eq!(s[0].members.len(), 93);
        // A link shorter than the spacing leaves every point alone.
        let s = above(&pos, &vals, 2.0, 0.03);
        assert_eq!(s.len(), 86);
    }
}
