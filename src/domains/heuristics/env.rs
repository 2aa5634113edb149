//! The environments and elements of case study C as plain structs, and their
//! conversion from the sample and library tables.
//!
//! Why it is shaped this way: the costs and features stages see only tables,
//! so an environment row carries everything needed to rebuild its scene (the
//! block centres and the block geometry of the sample params), and the lead's
//! figure code can rebuild the same scene from the same rows.

use crate::domains::DomainError;
use crate::planning::arm2d::{Rect, Scene};
use crate::table::Table;

/// The workspace box of the paper, `[-0.4, 0.4] x [-0.3, 0.3]`.
pub const BOUNDS: Rect = Rect {
    x_min: -0.4,
    x_max: 0.4,
    y_min: -0.3,
    y_max: 0.3,
};

/// One environment: two blocks (upper and lower) in the box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmEnv {
    pub env_id: u32,
    /// Centre x of the upper block.
    pub x_upper: f64,
    /// Centre x of the lower block.
    pub x_lower: f64,
    /// Centre y of the upper block.
    pub y_upper: f64,
    /// Centre y of the lower block.
    pub y_lower: f64,
    pub block_width: f64,
    pub block_height: f64,
}

impl ArmEnv {
    /// The block rectangles, upper first.
    pub fn blocks(&self) -> [Rect; 2] {
        [
            Rect::centered(
                self.x_upper,
                self.y_upper,
                self.block_width,
                self.block_height,
            ),
            Rect::centered(
                self.x_lower,
                self.y_lower,
                self.block_width,
                self.block_height,
            ),
        ]
    }

    /// The collision scene: [`BOUNDS`] and the two blocks.
    pub fn scene(&self) -> Result<Scene, DomainError> {
        Scene::new(BOUNDS, self.blocks().to_vec())
            .map_err(|e| DomainError::Data(format!("env {}: {e}", self.env_id)))
    }
}

/// One library element: an attractor heuristic, or none (weighted A*).
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    pub element_id: u32,
    pub name: String,
    /// Attractor joint angles theta^d_1..3 (eq. 26); `None` for no heuristic.
    pub attractor: Option<[f64; 3]>,
}

impl Element {
    /// A full arm pose showing the attractor (for figures): the attractor's
    /// joints 1..3 after a base angle `theta0` (the heuristic ignores theta_0).
    pub fn pose(&self, theta0: f64) -> Option<[f64; 4]> {
        self.attractor.map(|a| [theta0, a[0], a[1], a[2]])
    }
}

/// The environments of a sample table.
pub fn envs_from_table(t: &Table) -> Result<Vec<ArmEnv>, DomainError> {
    let ids = t.u32("env_id")?;
    let cols = [
        t.f64("x_upper")?,
        t.f64("x_lower")?,
        t.f64("y_upper")?,
        t.f64("y_lower")?,
        t.f64("block_width")?,
        t.f64("block_height")?,
    ];
    let mut out = Vec::with_capacity(ids.len());
    for (i, &env_id) in ids.iter().enumerate() {
        let v = cols.map(|c| c[i]);
        if v.iter().any(|x| !x.is_finite()) || v[4] <= 0.0 || v[5] <= 0.0 {
            return Err(DomainError::Data(format!(
                "sample row {i} (env {env_id}) has a non-finite or empty block: {v:?}"
            )));
        }
        out.push(ArmEnv {
            env_id,
            x_upper: v[0],
            x_lower: v[1],
            y_upper: v[2],
            y_lower: v[3],
            block_width: v[4],
            block_height: v[5],
        });
    }
    Ok(out)
}

/// The elements of a library table.
pub fn elements_from_table(t: &Table) -> Result<Vec<Element>, DomainError> {
    let ids = t.u32("element_id")?;
    let names = t.str("name")?;
    let has = t.bool("has_heuristic")?;
    let (width, attractors) = t.f64_fixed("attractor")?;
    if width != 3 {
        return Err(DomainError::Data(format!(
            "library column `attractor` has width {width}, expected 3"
        )));
    }
    let mut out = Vec::with_capacity(ids.len());
    for i in 0..ids.len() {
        let a = [
            attractors[3 * i],
            attractors[3 * i + 1],
            attractors[3 * i + 2],
        ];
        let attractor = if has[i] {
            if a.iter().any(|x| !x.is_finite()) {
                return Err(DomainError::Data(format!(
                    "library element {} has a heuristic but attractor {a:?}",
                    ids[i]
                )));
            }
            Some(a)
        } else {
            None
        };
        out.push(Element {
            element_id: ids[i],
            name: names[i].clone(),
            attractor,
        });
    }
    Ok(out)
}
