//! Point clouds with named per-point scalar attributes.

use std::collections::BTreeMap;

use nalgebra::Vector3;

use crate::error::{Error, MeshProblem, Result};

/// Points in 3-D with optional per-point scalar attributes (volume, μ, λ,
/// surface flag, …), kept in name order so files are written
/// deterministically.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    positions: Vec<Vector3<f64>>,
    attributes: BTreeMap<String, Vec<f64>>,
}

impl PointCloud {
    /// A cloud of finite positions, without attributes.
    pub fn try_new(positions: Vec<Vector3<f64>>) -> Result<Self> {
        if let Some((vertex, p)) = positions
            .iter()
            .enumerate()
            .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
        {
            return Err(Error::InvalidMesh {
                problem: MeshProblem::NonFiniteCoordinate {
                    vertex,
                    position: [p.x, p.y, p.z],
                },
                num_problems: 1,
            });
        }
        Ok(Self {
            positions,
            attributes: BTreeMap::new(),
        })
    }

    /// Adds or replaces attribute `name`; it must have one value per point.
    pub fn set_attribute(&mut self, name: impl Into<String>, values: Vec<f64>) -> Result<()> {
        let name = name.into();
        if values.len() != self.positions.len() {
            return Err(Error::AttributeLength {
                name,
                len: values.len(),
                expected: self.positions.len(),
            });
        }
        self.attributes.insert(name, values);
        Ok(())
    }

    /// Positions.
    pub fn positions(&self) -> &[Vector3<f64>] {
        &self.positions
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Attribute `name`, if present.
    pub fn attribute(&self, name: &str) -> Option<&[f64]> {
        self.attributes.get(name).map(Vec::as_slice)
    }

    /// All attributes, by name.
    pub fn attributes(&self) -> &BTreeMap<String, Vec<f64>> {
        &self.attributes
    }
}
