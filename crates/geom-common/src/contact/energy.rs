//! Self-contact of a triangle mesh as an element energy: one element per
//! candidate pair, E_c = κ Σ_pairs b(s_pair(x)) with the barrier b of
//! [`Barrier`] and the squared distance s of [`super::distance`].
//!
//! The pair list changes as the mesh moves, so the pairs are chosen for a
//! motion: [`SelfContact::update_for_motion`] keeps every pair that may come
//! within the activation distance along the straight path between two
//! states, and [`SelfContact::missing_pairs`] checks afterwards that a
//! solver's end state did not bring any other pair that close. Each element
//! also bounds the feasible step by continuous collision detection
//! ([`super::ccd::additive_ccd`]), so a line search that respects
//! [`ElementEnergy::element_max_step`] never lets a pair touch.
//!
//! Positions are the first `3 n` degrees of freedom (vertex `v` at
//! `3v..3v + 3`); other DOFs (for example a shell's director angles) may
//! follow and are not read.

use nalgebra::DMatrixViewMut;
use rayon::prelude::*;

use super::barrier::Barrier;
use super::candidates::{ContactPair, candidate_pairs};
use super::ccd::additive_ccd;
use super::distance::{
    PairKind, edge_mollifier_derivatives, edge_mollifier_generic, squared_distance,
    squared_distance_derivatives,
};
use super::intersections::edge_face_crossings;
use crate::assembly::ElementEnergy;
use crate::autodiff::Derivatives12;

/// Pairs kept for a predicted motion come within this multiple of the
/// activation distance, so that a solver's end state rarely needs more.
const PREDICTION_MARGIN: f64 = 2.0;

/// A list grown by [`SelfContact::update_for_motion`] is cut back to the
/// pairs needed when it exceeds this multiple of them plus
/// [`LIST_SLACK_PER_VERTEX`] pairs per mesh vertex.
const LIST_SLACK_FACTOR: usize = 4;
/// See [`LIST_SLACK_FACTOR`].
const LIST_SLACK_PER_VERTEX: usize = 4;

/// CCD looks this far along a search direction; a step beyond it is free.
const CCD_HORIZON: f64 = 2.0;

/// The self-contact barrier energy over a list of candidate pairs.
#[derive(Debug, Clone)]
pub struct SelfContact {
    barrier: Barrier,
    stiffness: f64,
    pairs: Vec<ContactPair>,
    dofs: Vec<usize>,
}

impl SelfContact {
    /// Contact acting below distance `activation` = d̂ with stiffness κ
    /// (joules), with no pairs yet.
    pub fn new(activation: f64, stiffness: f64) -> Self {
        Self {
            barrier: Barrier::new(activation),
            stiffness,
            pairs: Vec::new(),
            dofs: Vec::new(),
        }
    }

    /// The activation distance d̂.
    pub fn activation(&self) -> f64 {
        self.barrier.activation()
    }

    /// The stiffness κ.
    pub fn stiffness(&self) -> f64 {
        self.stiffness
    }

    /// The current candidate pairs, sorted.
    pub fn pairs(&self) -> &[ContactPair] {
        &self.pairs
    }

    /// Whether `pair` is in the list.
    pub fn holds(&self, pair: &ContactPair) -> bool {
        self.pairs.binary_search(pair).is_ok()
    }

    /// Replaces the pairs by `pairs` (sorted and deduplicated here).
    pub fn set_pairs(&mut self, mut pairs: Vec<ContactPair>) {
        pairs.sort_unstable();
        pairs.dedup();
        self.dofs = pairs
            .iter()
            .flat_map(|p| {
                p.vertices
                    .iter()
                    .flat_map(|&v| [3 * v, 3 * v + 1, 3 * v + 2])
            })
            .collect();
        self.pairs = pairs;
    }

    /// Adds `extra` to the list.
    pub fn add_pairs(&mut self, mut extra: Vec<ContactPair>) {
        extra.extend_from_slice(&self.pairs);
        self.set_pairs(extra);
    }

    /// The pairs of the mesh that may come within `margin` × d̂ along the
    /// straight path from `x0` to `x1` (conservatively, by broad phase and
    /// CCD).
    pub fn pairs_near_path(
        &self,
        faces: &[[usize; 3]],
        edges: &[[usize; 2]],
        x0: &[f64],
        x1: &[f64],
        margin: f64,
    ) -> Vec<ContactPair> {
        let distance = margin * self.activation();
        candidate_pairs(faces, edges, x0, x1, distance)
            .into_par_iter()
            .filter(|p| {
                let (a, da) = local(p, x0, x1);
                additive_ccd(p.kind, &a, &da, distance, 1.0) < 1.0
            })
            .collect()
    }

    /// Chooses the pairs for a motion from `x0` to the predicted `x1`: those
    /// that may come within 2 d̂ on the way. The list is kept if it already
    /// holds them all (so the Hessian pattern does not change); otherwise
    /// the new ones are added, and pairs no longer needed are dropped only
    /// when the list has grown past four times the needed ones plus four per
    /// vertex, so that pairs hovering near 2 d̂, or added once by
    /// [`Self::missing_pairs`], do not change the pattern at every step.
    /// Returns whether the list changed.
    pub fn update_for_motion(
        &mut self,
        faces: &[[usize; 3]],
        edges: &[[usize; 2]],
        x0: &[f64],
        x1: &[f64],
    ) -> bool {
        let needed = self.pairs_near_path(faces, edges, x0, x1, PREDICTION_MARGIN);
        if needed.iter().all(|p| self.holds(p)) {
            return false;
        }
        let limit = LIST_SLACK_FACTOR * needed.len() + LIST_SLACK_PER_VERTEX * (x0.len() / 3);
        if self.pairs.len() + needed.len() <= limit {
            self.add_pairs(needed);
        } else {
            self.set_pairs(needed);
        }
        true
    }

    /// The pairs not in the list that may come within d̂ on the straight
    /// path from `x0` to `x1`: empty when a solve from `x0` that ended at
    /// `x1` saw every pair it should have.
    pub fn missing_pairs(
        &self,
        faces: &[[usize; 3]],
        edges: &[[usize; 2]],
        x0: &[f64],
        x1: &[f64],
    ) -> Vec<ContactPair> {
        self.pairs_near_path(faces, edges, x0, x1, 1.0)
            .into_iter()
            .filter(|p| !self.holds(p))
            .collect()
    }

    /// The pairs, not in the list, through which edges of the mesh at `x`
    /// came to cross faces (see [`edge_face_crossings`]): for an edge p–q
    /// through face a, b, c, the vertex–face pairs of p and q with the face
    /// and the edge–edge pairs of p–q with the face's edges. A solve that
    /// ends with crossings must have let one of these touch on its way.
    pub fn pairs_of_crossings(
        &self,
        faces: &[[usize; 3]],
        edges: &[[usize; 2]],
        x: &[f64],
    ) -> Vec<ContactPair> {
        let mut pairs = Vec::new();
        for (e, f) in edge_face_crossings(faces, edges, x) {
            let [p, q] = edges[e];
            let [a, b, c] = faces[f];
            pairs.push(ContactPair::point_triangle(p, faces[f]));
            pairs.push(ContactPair::point_triangle(q, faces[f]));
            for [u, w] in [[a, b], [b, c], [c, a]] {
                if ![u, w].contains(&p) && ![u, w].contains(&q) {
                    pairs.push(ContactPair::edge_edge([p, q], [u, w]));
                }
            }
        }
        pairs.sort_unstable();
        pairs.dedup();
        pairs.retain(|p| !self.holds(p));
        pairs
    }

    /// The closest of the pairs at `x` and its distance (`None` without
    /// pairs).
    pub fn closest_pair(&self, x: &[f64]) -> Option<(ContactPair, f64)> {
        self.pairs
            .iter()
            .map(|p| (*p, p.squared_distance(x).sqrt()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Number of pairs closer than d̂ at `x`.
    pub fn active_pairs(&self, x: &[f64]) -> usize {
        self.pairs
            .iter()
            .filter(|p| p.squared_distance(x) < self.barrier.squared_activation())
            .count()
    }

    fn local_array(x_e: &[f64]) -> [f64; 12] {
        std::array::from_fn(|i| x_e[i])
    }

    /// Energy, gradient and Hessian of pair `e` at `x_e`; `None` beyond d̂.
    /// For edges, E = κ b(s) m with the mollifier m, so
    /// ∇E = κ (m b′ ∇s + b ∇m) and
    /// ∇²E = κ (m (b″ ∇s∇sᵀ + b′ ∇²s) + b′ (∇s∇mᵀ + ∇m∇sᵀ) + b ∇²m).
    fn derivatives(&self, e: usize, x_e: &[f64]) -> Option<Derivatives12> {
        let x = Self::local_array(x_e);
        let kind = self.pairs[e].kind;
        let formula = kind.classify(&x);
        if squared_distance(formula, &x) >= self.barrier.squared_activation() {
            return None;
        }
        let s = squared_distance_derivatives(formula, &x);
        let (b, db, ddb) = self.barrier.derivatives(s.value);
        let k = self.stiffness;
        let mut out = Derivatives12 {
            value: k * b,
            gradient: s.gradient * (k * db),
            hessian: (s.gradient * s.gradient.transpose() * ddb + s.hessian * db) * k,
        };
        if kind == PairKind::EdgeEdge {
            let m = edge_mollifier_derivatives(&x);
            let cross = s.gradient * m.gradient.transpose();
            out.hessian = out.hessian * m.value
                + (cross + cross.transpose()) * (k * db)
                + m.hessian * (k * b);
            out.gradient = out.gradient * m.value + m.gradient * (k * b);
            out.value *= m.value;
        }
        Some(out)
    }
}

/// The twelve coordinates of pair `p` at `x0`, and its motion to `x1`.
fn local(p: &ContactPair, x0: &[f64], x1: &[f64]) -> ([f64; 12], [f64; 12]) {
    let (a, b) = (p.coordinates(x0), p.coordinates(x1));
    (a, std::array::from_fn(|i| b[i] - a[i]))
}

impl ElementEnergy for SelfContact {
    fn num_elements(&self) -> usize {
        self.pairs.len()
    }

    fn element_dofs(&self, e: usize) -> &[usize] {
        &self.dofs[12 * e..12 * e + 12]
    }

    fn element_value(&self, e: usize, x_e: &[f64]) -> f64 {
        let x = Self::local_array(x_e);
        let kind = self.pairs[e].kind;
        let b = self.barrier.value(squared_distance(kind.classify(&x), &x));
        match kind {
            PairKind::PointTriangle => self.stiffness * b,
            // 0 × ∞ would hide a contact of parallel edges; the vertex–face
            // pairs of those edges' faces see it anyway.
            PairKind::EdgeEdge if b.is_infinite() => b,
            PairKind::EdgeEdge => self.stiffness * b * edge_mollifier_generic(&x),
        }
    }

    fn element_gradient_into(&self, e: usize, x_e: &[f64], grad: &mut [f64]) {
        if let Some(d) = self.derivatives(e, x_e) {
            grad.copy_from_slice(d.gradient.as_slice());
        }
    }

    fn element_hessian_into(&self, e: usize, x_e: &[f64], mut hess: DMatrixViewMut<'_, f64>) {
        if let Some(d) = self.derivatives(e, x_e) {
            hess.copy_from(&d.hessian);
        }
    }

    /// One evaluation of [`Self::derivatives`] for all three.
    fn element_value_gradient_hessian_into(
        &self,
        e: usize,
        x_e: &[f64],
        grad: &mut [f64],
        mut hess: DMatrixViewMut<'_, f64>,
    ) -> f64 {
        match self.derivatives(e, x_e) {
            Some(d) => {
                grad.copy_from_slice(d.gradient.as_slice());
                hess.copy_from(&d.hessian);
                d.value
            }
            None => self.element_value(e, x_e),
        }
    }

    fn element_max_step(&self, e: usize, x_e: &[f64], dx_e: &[f64]) -> f64 {
        let (x, dx) = (Self::local_array(x_e), Self::local_array(dx_e));
        let t = additive_ccd(self.pairs[e].kind, &x, &dx, 0.0, CCD_HORIZON);
        if t >= CCD_HORIZON { f64::INFINITY } else { t }
    }
}
