//! The environment distribution p(x) of case study D (paper section 8.2, CASE_STUDIES.md D).
//!
//! One environment is drawn from `Rng::derive(seed, "sample", &[env_id])`, in this order:
//!
//! 1. one disc radius `r`, uniform in `radius = [lo, hi]` (default `[10, 150]`);
//! 2. the disc count, Poisson with mean `intensity * 2000^2` (default `1e-5` per unit area,
//!    mean 40);
//! 3. each disc's centre, uniform in the square `[0, 2000]^2` (x, then y);
//! 4. then the fixed disc of radius 7 at `(1000, 1000)`, listed last.
//!
//! **Start and goal must be free** (*decision*): a centre that would put the start
//! `(0, 1000)` or the goal `(2000, 1000)` inside or on its disc (`|s - c| <= r`) is redrawn
//! (a fresh uniform centre from the same stream) until neither is covered. Equivalently, the
//! centres are uniform on the square minus the two half-discs of radius `r` around the start
//! and the goal, and the count keeps its Poisson law; the radius-7 disc never covers either.
//! Both are then valid states (strictly outside every disc). They may still be walled in by
//! several discs: p(x) includes environments without a path, where every planner costs 20.
//!
//! The function is pure: the same `(seed, env_id, params)` gives the same world, whatever
//! else has been drawn.

use crate::planning::discs2d::{DiscWorld, DiscsError, CASE_D_GOAL, CASE_D_SIDE, CASE_D_START};
use crate::rng::Rng;

/// The disc of radius 7 at the centre of every environment.
pub const CENTRE_DISC: [f64; 3] = [1000.0, 1000.0, 7.0];

/// Redraws allowed per disc before giving up (a disc covers the start or the goal with
/// probability below 2% at the default radii; this bound is never reached in practice).
pub const MAX_REDRAWS: u32 = 10_000;

/// The parameters of p(x).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvParams {
    /// The range `[lo, hi]` of the per-environment disc radius.
    pub radius: [f64; 2],
    /// Discs per unit area (the Poisson intensity).
    pub intensity: f64,
}

impl Default for EnvParams {
    fn default() -> Self {
        EnvParams {
            radius: [10.0, 150.0],
            intensity: 1e-5,
        }
    }
}

/// Why an environment cannot be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error("radius must be [lo, hi] with 0 < lo <= hi < 1000 (half the square), got {0:?}")]
    Radius([f64; 2]),
    #[error("intensity must be finite in [0, 1e-3] discs per unit area, got {0}")]
    Intensity(f64),
    #[error("env {env_id}: no centre leaving the start and goal free after {MAX_REDRAWS} draws")]
    Redraws { env_id: u64 },
    #[error(transparent)]
    World(#[from] DiscsError),
}

impl EnvParams {
    pub fn validate(&self) -> Result<(), EnvError> {
        let [lo, hi] = self.radius;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi < CASE_D_SIDE / 2.0) {
            return Err(EnvError::Radius(self.radius));
        }
        if !(self.intensity.is_finite() && (0.0..=1e-3).contains(&self.intensity)) {
            return Err(EnvError::Intensity(self.intensity));
        }
        Ok(())
    }
}

/// Whether the disc at `(x, y)` of radius `r` covers `p` (`|p - c| <= r`).
fn covers(x: f64, y: f64, r: f64, p: [f64; 2]) -> bool {
    let (dx, dy) = (p[0] - x, p[1] - y);
    dx * dx + dy * dy <= r * r
}

/// Environment `env_id` of the config seeded `seed`.
pub fn sample_env(seed: u64, env_id: u64, params: &EnvParams) -> Result<DiscWorld, EnvError> {
    params.validate()?;
    let mut rng = Rng::derive(seed, "sample", &[env_id]);
    let [lo, hi] = params.radius;
    let r = if hi > lo { rng.range(lo, hi) } else { lo };
    let n = rng.poisson(params.intensity * CASE_D_SIDE * CASE_D_SIDE);
    let mut discs = Vec::with_capacity(n as usize + 1);
    for _ in 0..n {
        let mut placed = None;
        for _ in 0..MAX_REDRAWS {
            let x = rng.range(0.0, CASE_D_SIDE);
            let y = rng.range(0.0, CASE_D_SIDE);
            if !covers(x, y, r, CASE_D_START) && !covers(x, y, r, CASE_D_GOAL) {
                placed = Some([x, y, r]);
                break;
            }
        }
        match placed {
            Some(d) => discs.push(d),
            None => return Err(EnvError::Redraws { env_id }),
        }
    }
    discs.push(CENTRE_DISC);
    Ok(DiscWorld::case_d(discs)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn environments_follow_p_of_x() {
        let p = EnvParams::default();
        let n = 2000;
        let (mut count, mut radius) = (0.0, 0.0);
        for env_id in 0..n {
            let w = sample_env(11, env_id, &p).unwrap();
            let discs = w.discs();
            assert_eq!(*discs.last().unwrap(), CENTRE_DISC);
            let r = discs[0][2];
            assert!(discs[..discs.len() - 1].iter().all(|d| d[2] == r));
            assert!((10.0..150.0).contains(&r));
            assert!(w.is_valid_brute(&w.start()) && w.is_valid_brute(&w.goal()));
            for d in discs {
                assert!((0.0..2000.0).contains(&d[0]) && (0.0..2000.0).contains(&d[1]));
            }
            count += (discs.len() - 1) as f64;
            radius += r;
        }
        let (count, radius) = (count / n as f64, radius / n as f64);
        // Poisson mean 40 (sd of the mean 0.14); uniform radius mean 80 (sd of the mean 0.9).
        assert!((count - 40.0).abs() < 0.6, "{count}");
        assert!((radius - 80.0).abs() < 3.5, "{radius}");
    }

    #[test]
    fn sampling_is_pure_and_params_are_checked() {
        let p = EnvParams::default();
        let a = sample_env(3, 17, &p).unwrap();
        let b = sample_env(3, 17, &p).unwrap();
        assert_eq!(a.discs(), b.discs());
        assert_ne!(a.discs(), sample_env(3, 18, &p).unwrap().discs());
        assert_ne!(a.discs(), sample_env(4, 17, &p).unwrap().discs());
        for radius in [[0.0, 1.0], [5.0, 4.0], [1.0, 1000.0], [f64::NAN, 1.0]] {
            let bad = EnvParams { radius, ..p };
            assert!(matches!(sample_env(1, 0, &bad), Err(EnvError::Radius(_))));
        }
        for intensity in [-1.0, 1.0, f64::INFINITY] {
            let bad = EnvParams { intensity, ..p };
            assert!(matches!(
                sample_env(1, 0, &bad),
                Err(EnvError::Intensity(_))
            ));
        }
        // A fixed radius and no random discs: only the centre disc.
        let none = EnvParams {
            radius: [20.0, 20.0],
            intensity: 0.0,
        };
        assert_eq!(sample_env(1, 0, &none).unwrap().discs(), &[CENTRE_DISC]);
        // The params deserialize with defaults and reject unknown keys.
        let parsed: EnvParams = serde_json::from_str(r#"{"radius": [10, 150]}"#).unwrap();
        assert_eq!(parsed, p);
        assert!(serde_json::from_str::<EnvParams>(r#"{"radius": [10, 150], "r": 1}"#).is_err());
    }

    #[test]
    fn covered_starts_are_redrawn() {
        // Large discs cover the start often; every draw must still leave it free.
        let p = EnvParams {
            radius: [900.0, 999.0],
            intensity: 2e-6,
        };
        for env_id in 0..200 {
            let w = sample_env(5, env_id, &p).unwrap();
            for d in w.discs() {
                assert!(!covers(d[0], d[1], d[2], CASE_D_START));
                assert!(!covers(d[0], d[1], d[2], CASE_D_GOAL));
            }
        }
    }
}
