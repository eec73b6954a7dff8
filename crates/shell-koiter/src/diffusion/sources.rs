//! Source terms of the diffusion: prescribed fluxes, ambient exchange and
//! heat sources, as plain data that scenes configure.
//!
//! ## Semantics
//! Every source acts on the top face (z = +h/2, the side the face normal
//! (v₁ − v₀) × (v₂ − v₀) points to) or the bottom face (z = −h/2) of the
//! prisms, as a **flux per unit rest area** q: the amount of m·volume that
//! enters through a unit of face area per unit time (so q has units of
//! length / time when m is dimensionless). This is the boundary condition of
//! thesis eq. 2.4 at z = ±h/2. Its Galerkin load on unknown m^±ᵥ is
//! fᵥ = ∫ q λᵥ dA over that face, and because the basis functions sum to one
//! and the stiffness annihilates constants, ∫ m dV grows by exactly
//! Δt Σ fᵥ = Δt ∫ q dA per step (up to round-off). In the notation of
//! thesis eq. 2.5 the nodal source is s = M⁻¹ f.
//!
//! Areas are rest areas ½√det ā, so a swollen sheet takes up more water over
//! the same faces.
//!
//! ## Timing
//! A step from t to t + Δt uses the time average of each source over that
//! interval: a source whose [`TimeWindow`] covers the fraction θ of the step
//! acts with θ times its rate. A flux window that does not line up with the
//! steps therefore still injects exactly rate × area × (window length).

use geom_common::TriMesh;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::element::{FaceGeometry, face_mass};
use crate::error::{Result, ShellError};

/// Which face of the shell a source acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Side {
    /// z = +h/2, on the side of the face normal.
    Top,
    /// z = −h/2.
    Bottom,
    /// Both faces, each with the full rate (the injected amount doubles).
    Both,
}

impl Side {
    /// Multipliers of the rate on the top and bottom face.
    fn weights(self) -> [f64; 2] {
        match self {
            Side::Top => [1.0, 0.0],
            Side::Bottom => [0.0, 1.0],
            Side::Both => [1.0, 1.0],
        }
    }
}

/// A time interval \[start, end) during which a source is on; a missing end
/// is unbounded.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeWindow {
    /// Switch-on time; `None` means since forever.
    #[serde(default)]
    pub start: Option<f64>,
    /// Switch-off time; `None` means never.
    #[serde(default)]
    pub end: Option<f64>,
}

impl TimeWindow {
    /// Always on.
    pub const ALWAYS: Self = Self {
        start: None,
        end: None,
    };

    /// On during \[start, end).
    pub fn between(start: f64, end: f64) -> Self {
        Self {
            start: Some(start),
            end: Some(end),
        }
    }

    /// The fraction θ ∈ \[0, 1\] of the step \[t, t + dt\] the window covers.
    pub fn fraction(&self, t: f64, dt: f64) -> f64 {
        // A step inside the window gets exactly 1 (not ((t + dt) − t) / dt,
        // which rounds), so a steady exchange keeps its factorisation.
        let starts_before = self.start.is_none_or(|s| s <= t);
        let ends_after = self.end.is_none_or(|e| e >= t + dt);
        if starts_before && ends_after {
            return 1.0;
        }
        let lo = self.start.map_or(t, |s| s.max(t));
        let hi = self.end.map_or(t + dt, |e| e.min(t + dt));
        ((hi - lo) / dt).clamp(0.0, 1.0)
    }

    fn validate(&self, name: &str) -> Result<()> {
        for (what, v) in [("start", self.start), ("end", self.end)] {
            if let Some(v) = v
                && !v.is_finite()
            {
                return Err(invalid(
                    format!("{name}.window.{what}"),
                    v,
                    "must be finite",
                ));
            }
        }
        if let (Some(s), Some(e)) = (self.start, self.end)
            && e < s
        {
            return Err(invalid(
                format!("{name}.window.end"),
                e,
                "must not precede start",
            ));
        }
        Ok(())
    }
}

/// Where on the sheet a flux or an exchange acts.
///
/// Every region is resolved into a weight w_f ∈ \[0, 1\] per face, constant
/// over the face, and the source's rate is multiplied by it; the region's
/// area is Σ_f w_f A_f.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Region {
    /// The whole sheet (w_f = 1).
    All,
    /// These faces (w_f = 1 on them, 0 elsewhere; repeats count once).
    Faces(Vec<usize>),
    /// These vertices, each standing for its barycentric cell: w_f is the
    /// fraction of f's corners in the set, so the area is Σ_v Σ_{f ∋ v} A_f / 3
    /// (repeats count once).
    Vertices(Vec<usize>),
}

impl Region {
    /// The faces of `mesh` whose centroid satisfies `predicate`.
    pub fn faces_where(mesh: &TriMesh, predicate: impl Fn(&Vector3<f64>) -> bool) -> Self {
        let x = mesh.positions();
        Region::Faces(
            mesh.faces()
                .iter()
                .enumerate()
                .filter(|(_, f)| predicate(&((x[f[0]] + x[f[1]] + x[f[2]]) / 3.0)))
                .map(|(i, _)| i)
                .collect(),
        )
    }

    /// The vertices of `mesh` whose position satisfies `predicate`.
    pub fn vertices_where(mesh: &TriMesh, predicate: impl Fn(&Vector3<f64>) -> bool) -> Self {
        Region::Vertices(
            mesh.positions()
                .iter()
                .enumerate()
                .filter(|(_, p)| predicate(p))
                .map(|(i, _)| i)
                .collect(),
        )
    }

    /// The weight w_f of every face.
    pub(crate) fn face_weights(
        &self,
        faces: &[[usize; 3]],
        num_vertices: usize,
        name: &str,
    ) -> Result<Vec<f64>> {
        let check = |list: &[usize], len: usize, what: &str| match list.iter().find(|&&i| i >= len)
        {
            Some(&index) => Err(ShellError::IndexOutOfRange {
                name: format!("{name}.region ({what})"),
                index,
                len,
            }),
            None => Ok(()),
        };
        Ok(match self {
            Region::All => vec![1.0; faces.len()],
            Region::Faces(list) => {
                check(list, faces.len(), "faces")?;
                let mut w = vec![0.0; faces.len()];
                for &f in list {
                    w[f] = 1.0;
                }
                w
            }
            Region::Vertices(list) => {
                check(list, num_vertices, "vertices")?;
                let mut selected = vec![false; num_vertices];
                for &v in list {
                    selected[v] = true;
                }
                faces
                    .iter()
                    .map(|f| f.iter().filter(|&&v| selected[v]).count() as f64 / 3.0)
                    .collect()
            }
        })
    }
}

/// A prescribed flux into one or both faces over a region during a time
/// window (painting water on paper).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Flux {
    /// Which face the flux enters.
    pub side: Side,
    /// Where it enters.
    pub region: Region,
    /// Flux q per unit rest area and time (negative: extraction).
    pub rate: f64,
    /// When it is on.
    #[serde(default)]
    pub window: TimeWindow,
}

/// Exchange with an ambient value through one or both faces (drying, or
/// cooling to room temperature): the flux κ (m_ambient − m), added
/// implicitly, so it enters the system matrix as κ times the face mass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Exchange {
    /// Which face exchanges.
    pub side: Side,
    /// Where it exchanges.
    pub region: Region,
    /// Transfer coefficient κ ≥ 0 (length / time): flux per unit area and
    /// unit difference to the ambient value.
    pub rate: f64,
    /// The ambient value m_ambient.
    pub ambient: f64,
    /// When it is on.
    #[serde(default)]
    pub window: TimeWindow,
}

/// The geometry of a heat source.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeatShape {
    /// A point; d is the distance to it.
    Point {
        /// Its position.
        position: [f64; 3],
    },
    /// A beam: the ray from `origin` along `direction` (any nonzero length);
    /// d is the distance to the ray (to `origin` for points behind it).
    Beam {
        /// Where the beam starts.
        origin: [f64; 3],
        /// Where it points.
        direction: [f64; 3],
    },
}

/// Which faces a heat source feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeatFeed {
    /// Half of the flux into each face (the absorbed total is the same as
    /// for [`HeatFeed::Facing`]).
    BothFaces,
    /// All of it into the face turned towards the source: the top face of f
    /// if n_f · t > 0, the bottom one if n_f · t < 0, half each if zero, with
    /// n_f the current face normal and t the direction from the face
    /// centroid to a point source, or minus the beam direction.
    Facing,
}

/// A heat source whose flux falls off with distance as a Gaussian:
/// q(d) = intensity · exp(−d² / (2 width²)), with d measured from the
/// current vertex positions and q interpolated linearly over each face.
///
/// No shadowing and no incidence-angle factor are modelled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeatSource {
    /// Point or beam.
    pub shape: HeatShape,
    /// Peak flux per unit area and time (at d = 0).
    pub intensity: f64,
    /// The Gaussian width σ > 0 (a length).
    pub width: f64,
    /// Which faces it feeds.
    pub feed: HeatFeed,
    /// When it is on.
    #[serde(default)]
    pub window: TimeWindow,
}

impl HeatSource {
    /// The flux q at point `x`.
    pub fn intensity_at(&self, x: &Vector3<f64>) -> f64 {
        let d2 = match self.shape {
            HeatShape::Point { position } => (x - Vector3::from(position)).norm_squared(),
            HeatShape::Beam { origin, direction } => {
                let o = Vector3::from(origin);
                let u = Vector3::from(direction).normalize();
                let t = (x - o).dot(&u).max(0.0);
                (x - o - t * u).norm_squared()
            }
        };
        self.intensity * (-0.5 * d2 / (self.width * self.width)).exp()
    }
}

/// One source term of the diffusion; a step takes a list of them and an
/// empty list is a closed system.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Source {
    /// A prescribed flux.
    Flux(Flux),
    /// Exchange with the ambient value.
    Exchange(Exchange),
    /// A point or beam heat source.
    Heat(HeatSource),
}

fn invalid(name: String, value: f64, reason: &'static str) -> ShellError {
    ShellError::InvalidParameter {
        name,
        value,
        reason,
    }
}

fn finite(name: String, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(invalid(name, value, "must be finite"))
    }
}

/// Everything the sources contribute to one step.
pub(crate) struct StepSources {
    /// Per face, the time-averaged exchange coefficients [κ⁺, κ⁻].
    pub exchange: Vec<[f64; 2]>,
    /// Full-length load vector (top values first, then bottom), per unit time.
    pub load: Vec<f64>,
}

/// The mesh data the sources are evaluated on.
pub(crate) struct SourceContext<'a> {
    pub faces: &'a [[usize; 3]],
    pub positions: &'a [Vector3<f64>],
    pub geometry: &'a [FaceGeometry],
}

impl SourceContext<'_> {
    /// Resolves `sources` for the step [t, t + dt] (dt validated by the
    /// caller).
    pub fn evaluate(&self, sources: &[Source], t: f64, dt: f64) -> Result<StepSources> {
        let nv = self.positions.len();
        let nf = self.faces.len();
        let mut out = StepSources {
            exchange: vec![[0.0; 2]; nf],
            load: vec![0.0; 2 * nv],
        };
        for (index, source) in sources.iter().enumerate() {
            let name = format!("sources[{index}]");
            match source {
                Source::Flux(flux) => {
                    finite(format!("{name}.rate"), flux.rate)?;
                    flux.window.validate(&name)?;
                    let theta = flux.window.fraction(t, dt);
                    let w = flux.region.face_weights(self.faces, nv, &name)?;
                    if theta > 0.0 {
                        let side = flux.side.weights();
                        for (f, &wf) in w.iter().enumerate() {
                            // ∫ q λᵥ dA = q A / 3 for a face-constant q.
                            let q = theta * flux.rate * wf * self.geometry[f].area / 3.0;
                            self.add_to_corners(f, [side[0] * q, side[1] * q], &mut out.load);
                        }
                    }
                }
                Source::Exchange(ex) => {
                    finite(format!("{name}.ambient"), ex.ambient)?;
                    if !(ex.rate.is_finite() && ex.rate >= 0.0) {
                        return Err(invalid(
                            format!("{name}.rate"),
                            ex.rate,
                            "must be finite and ≥ 0 (a negative rate breaks positive definiteness)",
                        ));
                    }
                    ex.window.validate(&name)?;
                    let theta = ex.window.fraction(t, dt);
                    let w = ex.region.face_weights(self.faces, nv, &name)?;
                    if theta > 0.0 && ex.rate > 0.0 {
                        let side = ex.side.weights();
                        for (f, &wf) in w.iter().enumerate() {
                            let kappa = theta * ex.rate * wf;
                            out.exchange[f][0] += side[0] * kappa;
                            out.exchange[f][1] += side[1] * kappa;
                            let q = kappa * ex.ambient * self.geometry[f].area / 3.0;
                            self.add_to_corners(f, [side[0] * q, side[1] * q], &mut out.load);
                        }
                    }
                }
                Source::Heat(heat) => {
                    self.validate_heat(heat, &name)?;
                    let theta = heat.window.fraction(t, dt);
                    if theta > 0.0 {
                        self.add_heat(heat, theta, &mut out.load);
                    }
                }
            }
        }
        Ok(out)
    }

    fn validate_heat(&self, heat: &HeatSource, name: &str) -> Result<()> {
        finite(format!("{name}.intensity"), heat.intensity)?;
        if !(heat.width.is_finite() && heat.width > 0.0) {
            return Err(invalid(
                format!("{name}.width"),
                heat.width,
                "must be finite and > 0",
            ));
        }
        heat.window.validate(name)?;
        let (point, direction) = match heat.shape {
            HeatShape::Point { position } => (position, None),
            HeatShape::Beam { origin, direction } => (origin, Some(direction)),
        };
        for c in point {
            finite(format!("{name}.shape position"), c)?;
        }
        if let Some(d) = direction {
            let d = Vector3::from(d);
            let n = d.norm();
            if !(n.is_finite() && n > 0.0) {
                return Err(invalid(
                    format!("{name}.shape direction"),
                    n,
                    "must be finite and nonzero (its length is shown)",
                ));
            }
        }
        Ok(())
    }

    fn add_heat(&self, heat: &HeatSource, theta: f64, load: &mut [f64]) {
        let nv = self.positions.len();
        let q: Vec<f64> = self
            .positions
            .iter()
            .map(|x| theta * heat.intensity_at(x))
            .collect();
        for (f, face) in self.faces.iter().enumerate() {
            let x = face.map(|v| self.positions[v]);
            let split = match heat.feed {
                HeatFeed::BothFaces => [0.5, 0.5],
                HeatFeed::Facing => {
                    let normal = (x[1] - x[0]).cross(&(x[2] - x[0]));
                    let towards = match heat.shape {
                        HeatShape::Point { position } => {
                            Vector3::from(position) - (x[0] + x[1] + x[2]) / 3.0
                        }
                        HeatShape::Beam { direction, .. } => -Vector3::from(direction),
                    };
                    let s = normal.dot(&towards);
                    if s > 0.0 {
                        [1.0, 0.0]
                    } else if s < 0.0 {
                        [0.0, 1.0]
                    } else {
                        [0.5, 0.5]
                    }
                }
            };
            // ∫ (Σ_w q_w λ_w) λᵥ dA = (P q)ᵥ with P the face mass.
            let p = face_mass(self.geometry[f].area);
            for (a, &v) in face.iter().enumerate() {
                let fv: f64 = (0..3).map(|b| p[(a, b)] * q[face[b]]).sum();
                load[v] += split[0] * fv;
                load[nv + v] += split[1] * fv;
            }
        }
    }

    /// Adds `[top, bottom]` to the loads of the three corners of face `f`.
    fn add_to_corners(&self, f: usize, amount: [f64; 2], load: &mut [f64]) {
        let nv = self.positions.len();
        for &v in &self.faces[f] {
            load[v] += amount[0];
            load[nv + v] += amount[1];
        }
    }
}
