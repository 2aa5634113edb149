//! The params of case study A's four stages, defaulted to the paper's values.
//!
//! Each stage gets only its own params, so what two stages must agree on appears in both:
//! the library stage samples its own environments (`library.env`, same defaults as
//! `sample`) and runs CHOMP to judge its seeds (`library.chomp`, same defaults as `costs`);
//! the features stage needs G and w_obs (`features.lambda_obs`, `features.epsilon`). Keys are
//! flat where the brief fixes them and nested where a group is shared.

use serde::{Deserialize, Serialize};

use crate::domains::{ParamError, Params, Sizes};
use crate::planning::chomp::ChompParams;

fn finite_pos(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// The most squares an environment may have (sampled, or given to `lp predict`): far
/// above the paper's 20, and a bound on every environment's collision checks.
pub const MAX_SQUARES: usize = 10_000;

/// p(x) of section 5.2: `n_random_squares` squares of side `side`, centres uniform in
/// `centre_range`^2, plus one fixed square at (0.5, 0.5) (stored last).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct EnvParams {
    pub n_random_squares: u32,
    pub side: f64,
    pub centre_range: [f64; 2],
}

impl Default for EnvParams {
    fn default() -> Self {
        EnvParams {
            n_random_squares: 20,
            side: 0.1,
            centre_range: [0.1, 0.9],
        }
    }
}

impl EnvParams {
    /// Checks ranges; `prefix` is the key path of this group within its section
    /// (`""` or `env.`).
    pub fn check(&self, prefix: &str) -> Result<(), ParamError> {
        if !finite_pos(self.side) {
            return Err(ParamError::new(
                &format!("{prefix}side"),
                format!("must be a positive number, got {}", self.side),
            ));
        }
        let [lo, hi] = self.centre_range;
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(ParamError::new(
                &format!("{prefix}centre_range"),
                format!("must be [lo, hi] with lo <= hi, got [{lo}, {hi}]"),
            ));
        }
        if self.n_random_squares as usize > MAX_SQUARES {
            return Err(ParamError::new(
                &format!("{prefix}n_random_squares"),
                format!(
                    "must be at most {MAX_SQUARES}, got {}",
                    self.n_random_squares
                ),
            ));
        }
        Ok(())
    }
}

/// `sample` stage: split sizes (Table 2) and p(x).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SampleParams {
    pub n_train: usize,
    pub n_validation: usize,
    pub n_test: usize,
    pub n_random_squares: u32,
    pub side: f64,
    pub centre_range: [f64; 2],
}

impl Default for SampleParams {
    fn default() -> Self {
        let e = EnvParams::default();
        SampleParams {
            n_train: 700,
            n_validation: 200,
            n_test: 100,
            n_random_squares: e.n_random_squares,
            side: e.side,
            centre_range: e.centre_range,
        }
    }
}

impl SampleParams {
    pub fn sizes(&self) -> Sizes {
        Sizes {
            n_train: self.n_train,
            n_validation: self.n_validation,
            n_test: self.n_test,
        }
    }

    pub fn env(&self) -> EnvParams {
        EnvParams {
            n_random_squares: self.n_random_squares,
            side: self.side,
            centre_range: self.centre_range,
        }
    }
}

impl Params for SampleParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.sizes().validate()?;
        self.env().check("")
    }
}

/// `costs` stage: CHOMP of section 5.4 (Table 1) and the step rule (see `planning::chomp`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct CostParams {
    /// lambda_obs (Table 1: 100).
    pub lambda_obs: f64,
    /// epsilon, obstacle clearance (Table 1: 0.05).
    pub epsilon: f64,
    /// Maximum iteration limit (Table 1: 100).
    pub max_iterations: u32,
    /// Relative cost improvement limit (Table 1: 1e-5).
    pub rel_improvement: f64,
    /// Largest step size eta of eq. (23), the first one tried by Armijo backtracking
    /// (1 = the Newton step of G_smooth); each iteration halves it until G decreases enough.
    pub step_size: f64,
    /// Armijo sufficient-decrease constant.
    pub armijo: f64,
    /// Halvings tried per iteration before the run stops for lack of descent.
    pub max_backtracks: u32,
    /// Free waypoints per trajectory (section 5.3: 100); must match the library.
    pub n_waypoints: u32,
}

impl Default for CostParams {
    fn default() -> Self {
        let c = ChompParams::default();
        CostParams {
            lambda_obs: c.lambda_obs,
            epsilon: c.epsilon,
            max_iterations: c.max_iterations as u32,
            rel_improvement: c.rel_improvement,
            step_size: c.step_size,
            armijo: c.armijo,
            max_backtracks: c.max_backtracks,
            n_waypoints: 100,
        }
    }
}

impl CostParams {
    pub fn chomp(&self) -> ChompParams {
        ChompParams {
            lambda_obs: self.lambda_obs,
            epsilon: self.epsilon,
            max_iterations: self.max_iterations as usize,
            rel_improvement: self.rel_improvement,
            step_size: self.step_size,
            armijo: self.armijo,
            max_backtracks: self.max_backtracks,
        }
    }

    pub fn check(&self, prefix: &str) -> Result<(), ParamError> {
        if !(self.lambda_obs.is_finite() && self.lambda_obs >= 0.0) {
            return Err(ParamError::new(
                &format!("{prefix}lambda_obs"),
                format!("must be finite and >= 0, got {}", self.lambda_obs),
            ));
        }
        if !finite_pos(self.epsilon) {
            return Err(ParamError::new(
                &format!("{prefix}epsilon"),
                format!("must be a positive number, got {}", self.epsilon),
            ));
        }
        if !(self.rel_improvement.is_finite() && self.rel_improvement >= 0.0) {
            return Err(ParamError::new(
                &format!("{prefix}rel_improvement"),
                format!("must be finite and >= 0, got {}", self.rel_improvement),
            ));
        }
        if !finite_pos(self.step_size) {
            return Err(ParamError::new(
                &format!("{prefix}step_size"),
                format!("must be a positive number, got {}", self.step_size),
            ));
        }
        if !(self.armijo > 0.0 && self.armijo < 1.0) {
            return Err(ParamError::new(
                &format!("{prefix}armijo"),
                format!("must be in (0, 1), got {}", self.armijo),
            ));
        }
        if self.n_waypoints == 0 || self.n_waypoints > 100_000 {
            return Err(ParamError::new(
                &format!("{prefix}n_waypoints"),
                format!("must be in 1..=100000, got {}", self.n_waypoints),
            ));
        }
        Ok(())
    }
}

impl Params for CostParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.check("")
    }
}

/// `library` stage: iterative library addition of section 5.5 (see `library`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct LibraryParams {
    /// L, the library size (Table 2: 39).
    pub size: u32,
    /// Cap on the environments drawn; reaching it before `size` elements is an error.
    pub max_iterations: u32,
    /// The library is acceptable on an environment when some seed optimises to a
    /// collision-free trajectory with G <= (1 + acceptance_rel) * G of the global routine.
    /// 0.1 because CHOMP's 100 iterations leave even a seed of the right homotopy class a
    /// median 7% above its converged optimum (measured; see `library`): a tighter test would
    /// add elements for slow convergence rather than for a missing homotopy class.
    pub acceptance_rel: f64,
    /// Grid spacing of the global routine's shortest path.
    pub grid_resolution: f64,
    /// CHOMP iterations of the global routine's refinement (run to this budget, ignoring
    /// `chomp.rel_improvement`: CHOMP needs thousands of iterations to converge here).
    pub global_iterations: u32,
    /// p(x) for the library's own environments.
    pub env: EnvParams,
    /// CHOMP used to judge seeds and to refine the global path.
    pub chomp: CostParams,
}

impl Default for LibraryParams {
    fn default() -> Self {
        LibraryParams {
            size: 39,
            max_iterations: 5000,
            acceptance_rel: 0.1,
            grid_resolution: 0.01,
            global_iterations: 5000,
            env: EnvParams::default(),
            chomp: CostParams::default(),
        }
    }
}

impl Params for LibraryParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.size == 0 {
            return Err(ParamError::new("size", "must be at least 1"));
        }
        if self.max_iterations < self.size {
            return Err(ParamError::new(
                "max_iterations",
                format!(
                    "must be at least library.size ({}), got {}",
                    self.size, self.max_iterations
                ),
            ));
        }
        if !(self.acceptance_rel.is_finite() && self.acceptance_rel >= 0.0) {
            return Err(ParamError::new(
                "acceptance_rel",
                format!("must be finite and >= 0, got {}", self.acceptance_rel),
            ));
        }
        if !(self.grid_resolution.is_finite()
            && self.grid_resolution >= 1e-3
            && self.grid_resolution <= 0.1)
        {
            return Err(ParamError::new(
                "grid_resolution",
                format!("must be in [0.001, 0.1], got {}", self.grid_resolution),
            ));
        }
        if self.global_iterations == 0 {
            return Err(ParamError::new("global_iterations", "must be at least 1"));
        }
        self.env.check("env.")?;
        self.chomp.check("chomp.")
    }
}

/// `features` stage: phi(x, xi) of section 5.6 (see `features`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureParams {
    /// Distance of the probes from a sampled waypoint (perpendicular and along the gradient).
    pub probe_offset: f64,
    /// Every `stride`-th waypoint is sampled: 100 / 10 = 10 samples, d = 3 + 7 * 10 = 73.
    pub stride: u32,
    /// lambda_obs of the G whose value and gradient enter the features.
    pub lambda_obs: f64,
    /// epsilon of w_obs (eq. 22) used for G and for the cost probes.
    pub epsilon: f64,
}

impl Default for FeatureParams {
    fn default() -> Self {
        FeatureParams {
            probe_offset: 0.1,
            stride: 10,
            lambda_obs: 100.0,
            epsilon: 0.05,
        }
    }
}

impl Params for FeatureParams {
    fn validate(&self) -> Result<(), ParamError> {
        if !(self.probe_offset.is_finite() && self.probe_offset >= 0.0) {
            return Err(ParamError::new(
                "probe_offset",
                format!("must be finite and >= 0, got {}", self.probe_offset),
            ));
        }
        if self.stride == 0 {
            return Err(ParamError::new("stride", "must be at least 1"));
        }
        if !(self.lambda_obs.is_finite() && self.lambda_obs >= 0.0) {
            return Err(ParamError::new(
                "lambda_obs",
                format!("must be finite and >= 0, got {}", self.lambda_obs),
            ));
        }
        if !finite_pos(self.epsilon) {
            return Err(ParamError::new(
                "epsilon",
                format!("must be a positive number, got {}", self.epsilon),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_paper_values_and_valid() {
        let s = SampleParams::default();
        assert_eq!((s.n_train, s.n_validation, s.n_test), (700, 200, 100));
        assert_eq!(
            (s.n_random_squares, s.side, s.centre_range),
            (20, 0.1, [0.1, 0.9])
        );
        let c = CostParams::default();
        assert_eq!(
            (
                c.lambda_obs,
                c.epsilon,
                c.max_iterations,
                c.rel_improvement,
                c.n_waypoints
            ),
            (100.0, 0.05, 100, 1e-5, 100)
        );
        assert_eq!(LibraryParams::default().size, 39);
        assert_eq!(LibraryParams::default().chomp, c);
        assert_eq!(LibraryParams::default().env, s.env());
        s.validate().unwrap();
        c.validate().unwrap();
        LibraryParams::default().validate().unwrap();
        FeatureParams::default().validate().unwrap();
    }

    #[test]
    fn bad_values_name_their_key() {
        let s = SampleParams {
            n_train: 0,
            ..SampleParams::default()
        };
        assert!(s.validate().unwrap_err().key() == "n_train");
        let s = SampleParams {
            side: -1.0,
            ..SampleParams::default()
        };
        assert!(s.validate().unwrap_err().key() == "side");
        let l = LibraryParams {
            chomp: CostParams {
                epsilon: 0.0,
                ..CostParams::default()
            },
            ..LibraryParams::default()
        };
        assert!(l.validate().unwrap_err().key() == "chomp.epsilon");
        let c = CostParams {
            step_size: f64::NAN,
            ..CostParams::default()
        };
        assert!(c.validate().unwrap_err().key() == "step_size");
        let f = FeatureParams {
            stride: 0,
            ..FeatureParams::default()
        };
        assert!(f.validate().unwrap_err().key() == "stride");
    }

    #[test]
    fn unknown_keys_are_refused_and_missing_keys_defaulted() {
        let p: LibraryParams =
            serde_json::from_str(r#"{"size": 5, "env": {"side": 0.2}}"#).unwrap();
        assert_eq!((p.size, p.env.side, p.env.n_random_squares), (5, 0.2, 20));
        let e = serde_json::from_str::<CostParams>(r#"{"lambda": 1}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `lambda`"), "{e}");
    }
}
