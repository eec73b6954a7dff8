//! `kind = "isometry"`: MLS isometric shells (thesis chapter 3).

use std::path::Path;

use anyhow::Result;
use geom_common::sdf::ObstacleSpec;
use serde::{Deserialize, Serialize};

use super::time::TimeStepping;
use super::{Geometry, MeshSource, check};

/// An isometric-shell scene; the samples are the vertices of `mesh`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct IsometryScene {
    /// `[mesh]`: the flat-at-rest sheet whose vertices are the samples.
    pub mesh: MeshSource,
    /// `[material]`.
    pub material: SheetMaterial,
    /// `[time]`.
    pub time: TimeStepping,
    /// `[projection]`.
    #[serde(default)]
    pub projection: Projection,
    /// `[sheet]`: sampling, constraints, pins, gravity.
    #[serde(default)]
    pub sheet: Sheet,
    /// `[bending]`: the discrete Laplacian of the quadratic bending energy.
    #[serde(default)]
    pub bending: Bending,
    /// `[substrate]`: a compressed substrate the sheet is coupled to (skin).
    pub substrate: Option<Substrate>,
    /// `[relaxation]`: damping and a stop at rest, to reach a static
    /// equilibrium (the locking square).
    #[serde(default)]
    pub relaxation: Relaxation,
}

/// `[relaxation]`: how a run reaches its relaxed equilibrium. Both keys are
/// off by default (undamped, fixed duration).
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Relaxation {
    /// Time constant τ in seconds of mass-proportional damping `−(1/τ) M v`
    /// ([`mls_isometry::StepOptions::damping_time`]); absent: undamped.
    pub damping_time: Option<f64>,
    /// The run stops once every sample's mean speed over the last
    /// `rest_window` seconds (its displacement over the window divided by
    /// the window) is below this (m/s); `time.duration` is then an upper
    /// bound. Absent: the run lasts `time.duration`. (The samples' own
    /// speeds do not settle: each projection stops anywhere below the
    /// tolerance, which leaves a velocity noise of order tolerance ×
    /// spacing / Δt.)
    pub rest_speed: Option<f64>,
    /// Seconds of the window (default 0.2 s).
    pub rest_window: Option<f64>,
}

impl Relaxation {
    /// Seconds of `rest_window`, 0.2 s when absent.
    pub fn window(&self) -> f64 {
        self.rest_window.unwrap_or(0.2)
    }

    /// Checks that each given key is a finite positive number and that
    /// `rest_window` comes with `rest_speed`.
    pub fn check(&self) -> Result<()> {
        if let Some(tau) = self.damping_time {
            check::positive("relaxation.damping_time", tau)?;
        }
        if let Some(speed) = self.rest_speed {
            check::positive("relaxation.rest_speed", speed)?;
        }
        if let Some(window) = self.rest_window {
            check::positive("relaxation.rest_window", window)?;
            if self.rest_speed.is_none() {
                anyhow::bail!("key `relaxation.rest_window` needs `relaxation.rest_speed`");
            }
        }
        Ok(())
    }
}

/// `[sheet]`: how the sheet is sampled and constrained.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Sheet {
    /// Neighbourhoods: `{ type = "ring", k = 2 }` (mesh k-ring),
    /// `{ type = "knn", k = 8 }` or `{ type = "radius", radius = 0.05 }`.
    #[serde(default)]
    pub neighbourhood: Neighbourhood,
    /// Rest coordinates: "plane_fit" (default; calibrated so that the
    /// initial mesh satisfies the constraints exactly, also when curved) or
    /// "pattern" (the mesh's texture coordinates, a garment's sewing
    /// pattern).
    #[serde(default)]
    pub rest: RestCoordinatesFrom,
    /// Seconds over which the MLS rest coordinates blend linearly from the
    /// calibrated plane fit of the initial mesh to `rest` (0: `rest` from the
    /// start). A sewn garment whose initial mesh is stretched away from its
    /// pattern is pulled onto it gradually.
    #[serde(default)]
    pub rest_ramp: f64,
    /// "mls" (thesis eq. 3.2, default), "edges" (every mesh edge) or
    /// "warp_weft" (grid edges without diagonals; needs a grid mesh).
    #[serde(default)]
    pub constraints: ConstraintKind,
    /// The pair of MLS constraints: "trace_determinant" (g_tr, g_det of
    /// thesis eq. 3.2, default) or "trace_deviator" (g_tr and the
    /// deviatoric strain, which converges at tight tolerances).
    #[serde(default)]
    pub isometry: IsometryPair,
    /// Samples held fixed.
    #[serde(default)]
    pub pins: Vec<usize>,
    /// `[[sheet.pin_regions]]`: every sample whose rest position lies inside
    /// one of these shapes (the obstacle shapes) is pinned too.
    #[serde(default)]
    pub pin_regions: Vec<ObstacleSpec>,
    /// `[sheet.pin_motion]`: the samples of `pins` and `pin_regions` move
    /// (a hanger, a clamp).
    pub pin_motion: Option<PinMotionSpec>,
    /// `[[sheet.pin_groups]]`: further pinned samples by region, each group
    /// with its own motion (two clamps, or a clamp and a held end).
    #[serde(default)]
    pub pin_groups: Vec<PinGroup>,
    /// Gravitational acceleration in m/s².
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    /// `[[sheet.obstacles]]`: analytic obstacles the samples stay out of,
    /// e.g. `{ shape = "sphere", centre = [0.5, 0.5, -0.3], radius = 0.25 }`.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// Velocity of each obstacle in m/s (empty: all at rest), e.g. two
    /// plates moving together.
    #[serde(default)]
    pub obstacle_velocities: Vec<[f64; 3]>,
    /// Seeded random displacement of the initial positions, to break
    /// symmetry (the rest coordinates stay those of the unperturbed sheet).
    pub perturbation: Option<Perturbation>,
}

/// One of `[[sheet.pin_groups]]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PinGroup {
    /// The samples whose rest position lies inside this shape (an obstacle
    /// shape) are pinned.
    pub region: ObstacleSpec,
    /// Their motion; absent: they stay where they start.
    pub motion: Option<PinMotionSpec>,
}

/// `sheet.pin_motion`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PinMotionSpec {
    /// Translation at `velocity`.
    Translation {
        /// Velocity in m/s.
        velocity: [f64; 3],
        /// Seconds over which the speed grows from 0.
        #[serde(default)]
        ramp: f64,
    },
    /// Rotation about an axis through `centre`.
    Rotation {
        /// A point on the axis.
        centre: [f64; 3],
        /// Axis direction.
        axis: [f64; 3],
        /// Angular velocity in rad/s.
        angular_velocity: f64,
        /// Seconds over which the speed grows from 0.
        #[serde(default)]
        ramp: f64,
    },
}

impl PinMotionSpec {
    /// Range-checks the motion of key `key`.
    fn check(&self, key: &str) -> Result<()> {
        match self {
            Self::Translation { ramp, .. } => {
                check::in_half_open(&format!("{key}.ramp"), *ramp, 0.0, f64::INFINITY)
            }
            Self::Rotation { axis, ramp, .. } => {
                check::in_half_open(&format!("{key}.ramp"), *ramp, 0.0, f64::INFINITY)?;
                let norm = axis.iter().map(|a| a * a).sum::<f64>().sqrt();
                check::positive(&format!("{key}.axis (its length)"), norm)
            }
        }
    }
}

/// `sheet.perturbation`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Perturbation {
    /// Largest displacement per coordinate, relative to the mean rest edge
    /// length.
    pub amplitude: f64,
    /// Random seed.
    #[serde(default)]
    pub seed: u64,
}

/// `[substrate]`: the sheet is held by coupling constraints (thesis §3.5)
/// at points of a lattice, each the mass-weighted average of a sample and
/// its mesh neighbours, whose targets follow a substrate compressed in the
/// rest plane z = const.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Substrate {
    /// "uniaxial" (along x), "biaxial" (x and y) or "pinch" (along x,
    /// localised around `centre`).
    pub mode: SubstrateMode,
    /// Final relative shortening, in (0, 1).
    pub compression: f64,
    /// Seconds over which the compression grows linearly to its final value.
    pub ramp: f64,
    /// Spacing of the coupling lattice in metres.
    pub spacing: f64,
    /// Centre of the compression in the rest plane (default: the centroid).
    pub centre: Option<[f64; 2]>,
    /// Width w of the pinch: the displacement is damped by exp(−r²/w²).
    #[serde(default = "default_pinch_width")]
    pub pinch_width: f64,
}

fn default_pinch_width() -> f64 {
    0.1
}

/// `substrate.mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SubstrateMode {
    /// Compressed along x.
    Uniaxial,
    /// Compressed along x and y.
    Biaxial,
    /// Compressed along x near the centre only.
    Pinch,
}

impl Substrate {
    /// Where the substrate point at rest position `p` is at time `t`.
    pub fn displaced(&self, p: [f64; 3], centre: [f64; 2], t: f64) -> [f64; 3] {
        let c = self.compression * (t / self.ramp).clamp(0.0, 1.0);
        let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
        match self.mode {
            SubstrateMode::Uniaxial => [p[0] - c * dx, p[1], p[2]],
            SubstrateMode::Biaxial => [p[0] - c * dx, p[1] - c * dy, p[2]],
            SubstrateMode::Pinch => {
                let damping = (-(dx * dx + dy * dy) / (self.pinch_width * self.pinch_width)).exp();
                [p[0] - c * dx * damping, p[1], p[2]]
            }
        }
    }
}

impl Default for Sheet {
    fn default() -> Self {
        Self {
            neighbourhood: Neighbourhood::default(),
            rest: RestCoordinatesFrom::default(),
            rest_ramp: 0.0,
            constraints: ConstraintKind::default(),
            isometry: IsometryPair::default(),
            pins: Vec::new(),
            gravity: default_gravity(),
            pin_regions: Vec::new(),
            pin_motion: None,
            pin_groups: Vec::new(),
            obstacles: Vec::new(),
            obstacle_velocities: Vec::new(),
            perturbation: None,
        }
    }
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

/// `sheet.neighbourhood`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Neighbourhood {
    /// Mesh vertices within `k` edge hops (`boundary_k` for the vertices on
    /// the mesh's boundary, if given).
    Ring {
        /// Hops.
        k: usize,
        /// Hops for boundary vertices.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        boundary_k: Option<usize>,
    },
    /// The `k` nearest samples.
    Knn {
        /// Neighbours.
        k: usize,
    },
    /// Samples within a rest distance.
    Radius {
        /// Distance in metres.
        radius: f64,
    },
}

impl Default for Neighbourhood {
    fn default() -> Self {
        Neighbourhood::Ring {
            k: 2,
            boundary_k: None,
        }
    }
}

/// `sheet.rest`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RestCoordinatesFrom {
    /// Tangent-plane fit of the rest positions.
    #[default]
    PlaneFit,
    /// The mesh's texture coordinates.
    Pattern,
}

/// `sheet.constraints`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintKind {
    /// Two MLS isometry constraints per sample.
    #[default]
    Mls,
    /// One length constraint per mesh edge.
    Edges,
    /// Warp and weft edges of a grid (Goldenthal et al. 2007).
    WarpWeft,
}

/// `sheet.isometry`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IsometryPair {
    /// `g_tr`, `g_det` (thesis eq. 3.2).
    #[default]
    TraceDeterminant,
    /// `g_tr`, `g_dev` ([`mls_isometry::IsometryForm::TraceDeviator`]).
    TraceDeviator,
}

impl IsometryPair {
    /// The library's form.
    pub fn form(self) -> mls_isometry::IsometryForm {
        match self {
            Self::TraceDeterminant => mls_isometry::IsometryForm::TraceDeterminant,
            Self::TraceDeviator => mls_isometry::IsometryForm::TraceDeviator,
        }
    }
}

/// `[bending]` (thesis §3.4: `L` "computed from a meshless discretization,
/// or from a triangulation of the input surface").
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Bending {
    /// "cotan" (the mesh's cotangent Laplacian, default) or "meshless"
    /// (weighted least-squares quadratic reproduction on the samples'
    /// neighbourhoods and rest coordinates; needs at least 5 neighbours per
    /// sample). Both skip the boundary rows.
    #[serde(default)]
    pub laplacian: LaplacianKind,
}

/// `bending.laplacian`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LaplacianKind {
    /// The cotangent Laplacian of the mesh.
    #[default]
    Cotan,
    /// The meshless Laplacian of the samples.
    Meshless,
}

/// `[material]` of an inextensible sheet: the bending stiffness follows from
/// E h³.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SheetMaterial {
    /// Thickness h in metres.
    pub thickness: f64,
    /// Young's modulus E in pascals.
    pub young: f64,
    /// Density ρ in kg/m³.
    pub density: f64,
    /// Poisson's ratio ν of the bending modulus E h³ / (12 (1 − ν²)).
    #[serde(default = "default_poisson")]
    pub poisson: f64,
}

fn default_poisson() -> f64 {
    0.3
}

/// `[projection]`: Fast Projections settings.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Projection {
    /// Largest allowed constraint violation as a relative strain, in (0, 1].
    pub tolerance: f64,
    /// Fast Projections iterations per step before the fallback; 0: every
    /// step is the fallback's true projection (augmented Lagrangian).
    pub max_iterations: usize,
    /// Geometric stiffness (Tournier et al. 2015) and the stationarity
    /// residual in the projection's iterations after the first.
    #[serde(default)]
    pub geometric_stiffness: bool,
    /// Augmented-Lagrangian fallback when Fast Projections stalls.
    #[serde(default = "default_true")]
    pub fallback: bool,
    /// Project the velocity onto the isometry constraints' tangent space
    /// after each step ([`mls_isometry::Projector::project_velocity`]).
    #[serde(default)]
    pub velocity_projection: bool,
    /// Post-stabilisation: project the unconstrained step's velocity, so
    /// that the projection's position corrections add none
    /// ([`mls_isometry::ProjectionOptions::post_stabilisation`]; implies the
    /// velocity projection).
    #[serde(default)]
    pub post_stabilisation: bool,
    /// A step whose projection stops above the tolerance is kept (and
    /// counted in `result.solver.stalled_steps`) when its violation is at
    /// most this multiple (≥ 1) of the tolerance; beyond it the run stops.
    #[serde(default = "default_accept_stalled")]
    pub accept_stalled: f64,
}

fn default_true() -> bool {
    true
}

fn default_accept_stalled() -> f64 {
    mls_isometry::ProjectionOptions::default().accept_stalled
}

impl Default for Projection {
    fn default() -> Self {
        Self {
            tolerance: 1e-3,
            max_iterations: 10,
            geometric_stiffness: false,
            fallback: true,
            velocity_projection: false,
            post_stabilisation: false,
            accept_stalled: default_accept_stalled(),
        }
    }
}

impl IsometryScene {
    /// Makes file paths absolute.
    pub fn resolve_paths(&mut self, base: &Path) {
        self.mesh.resolve_paths(base);
        for o in self
            .sheet
            .obstacles
            .iter_mut()
            .chain(&mut self.sheet.pin_regions)
            .chain(self.sheet.pin_groups.iter_mut().map(|g| &mut g.region))
        {
            o.resolve_paths(base);
        }
    }

    /// Range-checks every value.
    pub fn check(&self) -> Result<()> {
        self.mesh.check("mesh")?;
        check::positive("material.thickness", self.material.thickness)?;
        check::positive("material.young", self.material.young)?;
        check::positive("material.density", self.material.density)?;
        check::in_half_open("material.poisson", self.material.poisson, 0.0, 0.5)?;
        match self.sheet.neighbourhood {
            Neighbourhood::Ring { k, boundary_k } => {
                check::at_least("sheet.neighbourhood.k", k, 1)?;
                if let Some(b) = boundary_k {
                    check::at_least("sheet.neighbourhood.boundary_k", b, 1)?;
                }
            }
            Neighbourhood::Knn { k } => check::at_least("sheet.neighbourhood.k", k, 2)?,
            Neighbourhood::Radius { radius } => {
                check::positive("sheet.neighbourhood.radius", radius)?
            }
        }
        if self.sheet.constraints == ConstraintKind::WarpWeft
            && !matches!(self.mesh, MeshSource::Grid { .. })
        {
            anyhow::bail!("key `sheet.constraints` = \"warp_weft\" needs a `grid` mesh");
        }
        check::in_half_open("sheet.rest_ramp", self.sheet.rest_ramp, 0.0, f64::INFINITY)?;
        if self.sheet.isometry != IsometryPair::default()
            && self.sheet.constraints != ConstraintKind::Mls
        {
            anyhow::bail!("key `sheet.isometry` needs `sheet.constraints` = \"mls\"");
        }
        if self.sheet.rest_ramp > 0.0 && self.sheet.constraints != ConstraintKind::Mls {
            anyhow::bail!("key `sheet.rest_ramp` needs `sheet.constraints` = \"mls\"");
        }
        let velocities = self.sheet.obstacle_velocities.len();
        if velocities != 0 && velocities != self.sheet.obstacles.len() {
            anyhow::bail!(
                "key `sheet.obstacle_velocities` has {velocities} entries for {} obstacles",
                self.sheet.obstacles.len()
            );
        }
        if let Some(p) = &self.sheet.perturbation {
            check::in_half_open("sheet.perturbation.amplitude", p.amplitude, 0.0, 0.5)?;
        }
        if let Some(motion) = &self.sheet.pin_motion {
            motion.check("sheet.pin_motion")?;
        }
        for (g, group) in self.sheet.pin_groups.iter().enumerate() {
            if let Some(motion) = &group.motion {
                motion.check(&format!("sheet.pin_groups[{g}].motion"))?;
            }
        }
        if let Some(s) = &self.substrate {
            check::in_open_closed("substrate.compression", s.compression, 0.0, 0.99)?;
            check::positive("substrate.ramp", s.ramp)?;
            check::positive("substrate.spacing", s.spacing)?;
            check::positive("substrate.pinch_width", s.pinch_width)?;
        }
        self.time.check()?;
        self.relaxation.check()?;
        check::in_open_closed("projection.tolerance", self.projection.tolerance, 0.0, 1.0)?;
        check::in_half_open(
            "projection.accept_stalled",
            self.projection.accept_stalled,
            1.0,
            f64::INFINITY,
        )?;
        if self.projection.max_iterations == 0 && !self.projection.fallback {
            anyhow::bail!(
                "key `projection.max_iterations` = 0 (the fallback's true projection only) \
                 needs `projection.fallback` = true"
            );
        }
        Ok(())
    }

    /// Loads the sheet.
    pub fn load_geometry(&self) -> Result<Geometry> {
        Ok(Geometry::Mesh(Box::new(self.mesh.load()?)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = r#"
[mesh]
type = "grid"
width = 1.0
height = 1.0
nx = 4
ny = 4
[material]
thickness = 1e-3
young = 1e6
density = 200.0
[time]
dt = 1e-3
duration = 1e-2
"#;

    fn parse(extra: &str) -> anyhow::Result<IsometryScene> {
        let scene: IsometryScene = crate::scene::typed(format!("{BASE}{extra}").parse()?)?;
        scene.check()?;
        Ok(scene)
    }

    #[test]
    fn a_ring_neighbourhood_may_widen_on_the_boundary() {
        let sheet = |n: &str| parse(&format!("[sheet]\nneighbourhood = {n}\n"));
        assert!(matches!(
            sheet("{ type = \"ring\", k = 1 }")
                .unwrap()
                .sheet
                .neighbourhood,
            Neighbourhood::Ring {
                k: 1,
                boundary_k: None
            }
        ));
        assert!(matches!(
            sheet("{ type = \"ring\", k = 1, boundary_k = 2 }")
                .unwrap()
                .sheet
                .neighbourhood,
            Neighbourhood::Ring {
                k: 1,
                boundary_k: Some(2)
            }
        ));
        let err = format!(
            "{:#}",
            sheet("{ type = \"ring\", k = 1, boundary_k = 0 }").unwrap_err()
        );
        assert!(err.contains("sheet.neighbourhood.boundary_k"), "{err}");
        let err = format!(
            "{:#}",
            sheet("{ type = \"knn\", k = 8, boundary_k = 2 }").unwrap_err()
        );
        assert!(err.contains("boundary_k"), "{err}");
    }

    #[test]
    fn bending_laplacian_defaults_to_cotan_and_rejects_unknown_values() {
        assert_eq!(parse("").unwrap().bending.laplacian, LaplacianKind::Cotan);
        let meshless = parse("[bending]\nlaplacian = \"meshless\"\n").unwrap();
        assert_eq!(meshless.bending.laplacian, LaplacianKind::Meshless);
        let err = parse("[bending]\nlaplacian = \"sph\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("bending.laplacian"), "{err}");
        assert!(err.contains("unknown variant `sph`"), "{err}");
    }

    #[test]
    fn relaxation_is_off_by_default_and_rejects_bad_values_by_key() {
        let default = parse("").unwrap().relaxation;
        assert_eq!(default.damping_time, None);
        assert_eq!(default.rest_speed, None);
        let set = parse("[relaxation]\ndamping_time = 0.2\nrest_speed = 1e-3\n")
            .unwrap()
            .relaxation;
        assert_eq!(set.damping_time, Some(0.2));
        assert_eq!(set.window(), 0.2);
        for (extra, key) in [
            ("damping_time = -0.1", "relaxation.damping_time"),
            ("damping_time = 0.0", "relaxation.damping_time"),
            ("damping_time = nan", "relaxation.damping_time"),
            ("damping_time = inf", "relaxation.damping_time"),
            ("rest_speed = -1e-3", "relaxation.rest_speed"),
            ("rest_speed = nan", "relaxation.rest_speed"),
            (
                "rest_speed = 1e-3\nrest_window = -1.0",
                "relaxation.rest_window",
            ),
            ("rest_window = 0.5", "relaxation.rest_window"),
        ] {
            let err = parse(&format!("[relaxation]\n{extra}\n"))
                .unwrap_err()
                .to_string();
            assert!(err.contains(key), "{extra}: {err}");
        }
        let err = parse("[projection]\ntolerance = 1e-2\nmax_iterations = 0\nfallback = false\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("projection.max_iterations"), "{err}");
        let err = parse("[relaxation]\ndamping = 0.1\n").unwrap_err();
        assert!(format!("{err:#}").contains("damping"), "{err:#}");
    }

    #[test]
    fn accept_stalled_defaults_to_the_library_band_and_must_be_at_least_one() {
        let projection = |extra: &str| {
            parse(&format!(
                "[projection]\ntolerance = 1e-2\nmax_iterations = 10\n{extra}\n"
            ))
        };
        assert_eq!(
            projection("").unwrap().projection.accept_stalled,
            mls_isometry::ProjectionOptions::default().accept_stalled
        );
        assert_eq!(
            projection("accept_stalled = 1.0")
                .unwrap()
                .projection
                .accept_stalled,
            1.0
        );
        for bad in ["0.5", "nan", "inf"] {
            let err = format!(
                "{:#}",
                projection(&format!("accept_stalled = {bad}")).unwrap_err()
            );
            assert!(err.contains("projection.accept_stalled"), "{err}");
        }
    }

    #[test]
    fn velocity_projection_key_parses_and_needs_a_boolean() {
        let projection = |extra: &str| {
            parse(&format!(
                "[projection]\ntolerance = 1e-2\nmax_iterations = 10\n{extra}\n"
            ))
        };
        assert!(!projection("").unwrap().projection.velocity_projection);
        let on = projection("velocity_projection = true").unwrap();
        assert!(on.projection.velocity_projection);
        let err = format!("{:#}", projection("velocity_projection = 1").unwrap_err());
        assert!(err.contains("velocity_projection"), "{err}");
        assert!(!projection("").unwrap().projection.post_stabilisation);
        let post = projection("post_stabilisation = true").unwrap();
        assert!(post.projection.post_stabilisation);
        let err = format!(
            "{:#}",
            projection("post_stabilisation = \"yes\"").unwrap_err()
        );
        assert!(err.contains("post_stabilisation"), "{err}");
    }
}
