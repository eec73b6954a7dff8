//! `[environment]` of a shell scene: moisture or heat diffusing through the
//! sheet and swelling its rest state (thesis §2.3–2.4).

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};
use shell_koiter::diffusion::Side;

use super::super::check;

/// `[environment]`: diffusion, initial values, swelling law, per-region
/// overrides and sources.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSpec {
    /// What diffuses: names the recorded field.
    #[serde(default)]
    pub quantity: Quantity,
    /// Diffusion coefficient D (m²/s).
    pub diffusion: f64,
    /// Prism mass matrix: "consistent" (default) or "lumped".
    #[serde(default)]
    pub mass: shell_koiter::diffusion::MassMatrix,
    /// Initial m⁺ (top face, the side of the face normals).
    #[serde(default)]
    pub initial_top: f64,
    /// Initial m⁻ (bottom face).
    #[serde(default)]
    pub initial_bottom: f64,
    /// Recompute lumped masses as ā swells (moisture: yes; heat-shrinking
    /// plastic: no). Defaults to true for moisture, false for temperature.
    pub update_masses: Option<bool>,
    /// How m changes the rest forms.
    pub swelling: SwellingSpec,
    /// Which m the rest state follows: "current" (default, reversible) or
    /// "peak" (the largest m each face has seen: heat-shrink plastic keeps
    /// its shrinkage when it cools).
    #[serde(default)]
    pub memory: shell_koiter::environment::SwellingMemory,
    /// Per-face overrides; a face takes the last region containing it.
    #[serde(default)]
    pub regions: Vec<RegionOverride>,
    /// Fluxes, exchanges and heat sources.
    #[serde(default)]
    pub sources: Vec<SourceSpec>,
}

/// What the diffusing field is.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    /// Extra moisture (percent).
    #[default]
    Moisture,
    /// Temperature above ambient (kelvin).
    Temperature,
}

impl Quantity {
    /// The name of the recorded field and series.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::Moisture => "moisture",
            Quantity::Temperature => "temperature",
        }
    }
}

/// A swelling law (thesis §2.3), selected by `law`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(tag = "law", rename_all = "snake_case", deny_unknown_fields)]
pub enum SwellingSpec {
    /// ā = (1 + m̄μ)² a⁰, b̄ = b⁰ with m̄ = (m⁺ + m⁻)/2.
    Isotropic {
        /// μ (negative: shrinks).
        mu: f64,
    },
    /// Linear differential swelling.
    Linear {
        /// μ.
        mu: f64,
    },
    /// Piecewise-constant bilayer (van Rees).
    Bilayer {
        /// μ⁺ of the top layer.
        mu_plus: f64,
        /// μ⁻ of the bottom layer.
        mu_minus: f64,
    },
    /// Linear swelling with μ along a machine direction and μ⊥ across it.
    MachineDirection {
        /// μ along the fibres.
        mu: f64,
        /// μ⊥ across them.
        mu_perp: f64,
        /// World-space fibre direction, projected into each face.
        direction: [f64; 3],
    },
}

impl SwellingSpec {
    fn check(&self, key: &str) -> Result<()> {
        let finite = |name: &str, v: f64| -> Result<()> {
            if !v.is_finite() {
                bail!("key `{key}.{name}` = {v}: must be finite");
            }
            Ok(())
        };
        match self {
            SwellingSpec::Isotropic { mu } | SwellingSpec::Linear { mu } => finite("mu", *mu),
            SwellingSpec::Bilayer { mu_plus, mu_minus } => {
                finite("mu_plus", *mu_plus)?;
                finite("mu_minus", *mu_minus)
            }
            SwellingSpec::MachineDirection {
                mu,
                mu_perp,
                direction,
            } => {
                finite("mu", *mu)?;
                finite("mu_perp", *mu_perp)?;
                let norm = direction.iter().map(|c| c * c).sum::<f64>().sqrt();
                if !(norm.is_finite() && norm > 0.0) {
                    bail!("key `{key}.direction` = {direction:?}: must be a non-zero vector");
                }
                Ok(())
            }
        }
    }
}

/// Where a source or an override acts, selected by `type`; geometric
/// selectors test face centroids of the rest mesh.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum RegionSpec {
    /// Every face.
    #[default]
    All,
    /// These faces.
    Faces {
        /// Face indices.
        list: Vec<usize>,
    },
    /// These vertices (each for its barycentric cell).
    Vertices {
        /// Vertex indices.
        list: Vec<usize>,
    },
    /// Faces whose centroid lies in the axis-aligned box [min, max].
    Box {
        /// Lower corner.
        min: [f64; 3],
        /// Upper corner.
        max: [f64; 3],
    },
    /// Faces whose centroid lies within `radius` of `center`.
    Ball {
        /// Centre.
        center: [f64; 3],
        /// Radius (> 0).
        radius: f64,
    },
    /// Faces whose centroid's distance from `center` in the (x, y) plane
    /// falls in one of the bands [r_in, r_out).
    Rings {
        /// Centre in the plane.
        #[serde(default)]
        center: [f64; 2],
        /// Radial bands.
        bands: Vec<[f64; 2]>,
    },
}

impl RegionSpec {
    fn check(&self, key: &str) -> Result<()> {
        match self {
            RegionSpec::All | RegionSpec::Faces { .. } | RegionSpec::Vertices { .. } => {}
            RegionSpec::Box { min, max } => {
                if !min.iter().chain(max).all(|c| c.is_finite()) {
                    bail!("key `{key}`: box corners must be finite");
                }
                if min.iter().zip(max).any(|(a, b)| a > b) {
                    bail!("key `{key}.min` = {min:?} must not exceed `{key}.max` = {max:?}");
                }
            }
            RegionSpec::Ball { center, radius } => {
                if !center.iter().all(|c| c.is_finite()) {
                    bail!("key `{key}.center` = {center:?}: must be finite");
                }
                check::positive(&format!("{key}.radius"), *radius)?;
            }
            RegionSpec::Rings { center, bands } => {
                if !center.iter().all(|c| c.is_finite()) {
                    bail!("key `{key}.center` = {center:?}: must be finite");
                }
                for (i, [lo, hi]) in bands.iter().enumerate() {
                    if !(lo.is_finite() && hi.is_finite() && *lo >= 0.0 && lo < hi) {
                        bail!(
                            "key `{key}.bands[{i}]` = [{lo}, {hi}]: needs 0 <= r_in < r_out, finite"
                        );
                    }
                }
            }
        }
        Ok(())
    }
}

/// `[[environment.regions]]`: per-face thickness, stiffness, diffusivity or
/// swelling law on a region.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RegionOverride {
    /// Which faces.
    pub region: RegionSpec,
    /// Thickness h on these faces (m).
    pub thickness: Option<f64>,
    /// Young's modulus on these faces (Pa).
    pub young: Option<f64>,
    /// D_f / D on these faces (less porous: < 1).
    pub diffusivity: Option<f64>,
    /// The swelling law on these faces.
    pub swelling: Option<SwellingSpec>,
}

/// `[[environment.sources]]`, selected by `type`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum SourceSpec {
    /// A prescribed flux q per unit rest area: the amount of m·volume
    /// entering a unit of area per second.
    Flux {
        /// "top", "bottom" or "both".
        side: Side,
        /// Where it enters.
        #[serde(default)]
        region: RegionSpec,
        /// q (negative: extraction).
        rate: f64,
        /// Switch-on time (s).
        start: Option<f64>,
        /// Switch-off time (s).
        end: Option<f64>,
    },
    /// Exchange κ (m_ambient − m) with the surroundings.
    Exchange {
        /// "top", "bottom" or "both".
        side: Side,
        /// Where it exchanges.
        #[serde(default)]
        region: RegionSpec,
        /// κ ≥ 0 (m/s).
        rate: f64,
        /// m_ambient.
        #[serde(default)]
        ambient: f64,
        /// Switch-on time (s).
        start: Option<f64>,
        /// Switch-off time (s).
        end: Option<f64>,
    },
    /// A heat source with Gaussian falloff q = intensity · exp(−d²/(2 width²)).
    Heat {
        /// A point at `position`, or a beam from `origin` along `direction`.
        shape: HeatShapeSpec,
        /// Peak flux.
        intensity: f64,
        /// Gaussian width σ (m).
        width: f64,
        /// "facing" (into the face turned to the source) or "both_faces".
        #[serde(default = "facing")]
        feed: HeatFeedSpec,
        /// Switch-on time (s).
        start: Option<f64>,
        /// Switch-off time (s).
        end: Option<f64>,
    },
}

/// The geometry of a heat source.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum HeatShapeSpec {
    /// A point.
    Point {
        /// Its position.
        position: [f64; 3],
    },
    /// A ray.
    Beam {
        /// Its start.
        origin: [f64; 3],
        /// Its direction (non-zero).
        direction: [f64; 3],
    },
}

/// Which faces a heat source feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HeatFeedSpec {
    /// The face turned toward the source.
    Facing,
    /// Half into each face.
    BothFaces,
}

fn facing() -> HeatFeedSpec {
    HeatFeedSpec::Facing
}

impl EnvironmentSpec {
    /// Range-checks every value, naming its key under `environment`.
    pub fn check(&self) -> Result<()> {
        check::positive("environment.diffusion", self.diffusion)?;
        for (name, v) in [
            ("initial_top", self.initial_top),
            ("initial_bottom", self.initial_bottom),
        ] {
            if !v.is_finite() {
                bail!("key `environment.{name}` = {v}: must be finite");
            }
        }
        self.swelling.check("environment.swelling")?;
        for (i, r) in self.regions.iter().enumerate() {
            let key = format!("environment.regions[{i}]");
            r.region.check(&format!("{key}.region"))?;
            if let Some(h) = r.thickness {
                check::positive(&format!("{key}.thickness"), h)?;
            }
            if let Some(e) = r.young {
                check::positive(&format!("{key}.young"), e)?;
            }
            if let Some(d) = r.diffusivity {
                check::positive(&format!("{key}.diffusivity"), d)?;
            }
            if let Some(s) = &r.swelling {
                s.check(&format!("{key}.swelling"))?;
            }
        }
        for (i, s) in self.sources.iter().enumerate() {
            let key = format!("environment.sources[{i}]");
            let window = |start: Option<f64>, end: Option<f64>| -> Result<()> {
                for (name, v) in [("start", start), ("end", end)] {
                    if let Some(v) = v
                        && !v.is_finite()
                    {
                        bail!("key `{key}.{name}` = {v}: must be finite");
                    }
                }
                if let (Some(s), Some(e)) = (start, end)
                    && e < s
                {
                    bail!("key `{key}.end` = {e} must not precede `{key}.start` = {s}");
                }
                Ok(())
            };
            match s {
                SourceSpec::Flux {
                    region,
                    rate,
                    start,
                    end,
                    ..
                } => {
                    region.check(&format!("{key}.region"))?;
                    if !rate.is_finite() {
                        bail!("key `{key}.rate` = {rate}: must be finite");
                    }
                    window(*start, *end)?;
                }
                SourceSpec::Exchange {
                    region,
                    rate,
                    ambient,
                    start,
                    end,
                    ..
                } => {
                    region.check(&format!("{key}.region"))?;
                    check::in_half_open(&format!("{key}.rate"), *rate, 0.0, f64::INFINITY)?;
                    if !ambient.is_finite() {
                        bail!("key `{key}.ambient` = {ambient}: must be finite");
                    }
                    window(*start, *end)?;
                }
                SourceSpec::Heat {
                    shape,
                    intensity,
                    width,
                    start,
                    end,
                    ..
                } => {
                    if !intensity.is_finite() {
                        bail!("key `{key}.intensity` = {intensity}: must be finite");
                    }
                    check::positive(&format!("{key}.width"), *width)?;
                    let (point, direction) = match shape {
                        HeatShapeSpec::Point { position } => (position, None),
                        HeatShapeSpec::Beam { origin, direction } => (origin, Some(direction)),
                    };
                    if !point.iter().all(|c| c.is_finite()) {
                        bail!("key `{key}.shape`: position must be finite");
                    }
                    if let Some(d) = direction {
                        let norm = d.iter().map(|c| c * c).sum::<f64>().sqrt();
                        if !(norm.is_finite() && norm > 0.0) {
                            bail!("key `{key}.shape.direction` = {d:?}: must be a non-zero vector");
                        }
                    }
                    window(*start, *end)?;
                }
            }
        }
        Ok(())
    }

    /// Whether lumped masses follow ā.
    pub fn updates_masses(&self) -> bool {
        self.update_masses
            .unwrap_or(self.quantity == Quantity::Moisture)
    }
}
