//! A small domain with planted structure, for tests and `configs/synthetic.yaml`.
//!
//! Environments fall into `n_groups` latent groups with skewed frequencies
//! (`group_weights`, default geometric), so a single prediction tends to serve
//! the frequent group and a list can serve the rare ones. Element `j < n_groups`
//! is the specialist of group `j` (cost about 0), element `(g + 1) % n_groups`
//! is a runner-up for group `g`, the last element is a generalist (moderate cost
//! everywhere), and every other pairing is costly. Each environment carries a
//! noisy observation of its group (`obs`), from which the features reveal the
//! group with noise: either phi(x) = obs plus `extra_dims` noise dimensions, or
//! phi(x, xi_j) = (obs[spec(j)], [j is generalist], noise...).

use serde::{Deserialize, Serialize};

use crate::domains::{Domain, DomainError, ParamError, Params, Progress, Sizes};
use crate::rng::Rng;
use crate::table::{Column, Table};

pub struct Synthetic;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SampleParams {
    pub n_train: usize,
    pub n_validation: usize,
    pub n_test: usize,
    pub n_groups: usize,
    /// Relative frequency of each group; empty means geometric (ratio 0.5).
    pub group_weights: Vec<f64>,
    /// Standard deviation of the observation noise.
    pub obs_noise: f64,
}

impl Default for SampleParams {
    fn default() -> Self {
        Self {
            n_train: 300,
            n_validation: 100,
            n_test: 100,
            n_groups: 4,
            group_weights: Vec::new(),
            obs_noise: 0.3,
        }
    }
}

impl SampleParams {
    fn sizes(&self) -> Sizes {
        Sizes {
            n_train: self.n_train,
            n_validation: self.n_validation,
            n_test: self.n_test,
        }
    }

    fn weights(&self) -> Vec<f64> {
        if self.group_weights.is_empty() {
            (0..self.n_groups).map(|g| 0.5f64.powi(g as i32)).collect()
        } else {
            self.group_weights.clone()
        }
    }
}

impl Params for SampleParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.sizes().validate()?;
        if !(1..=MAX_GROUPS).contains(&self.n_groups) {
            return Err(ParamError::new(
                "n_groups",
                format!("must be in 1..={MAX_GROUPS}, got {}", self.n_groups),
            ));
        }
        if !self.group_weights.is_empty() && self.group_weights.len() != self.n_groups {
            return Err(ParamError::new(
                "group_weights",
                format!(
                    "has {} values, sample.n_groups is {}",
                    self.group_weights.len(),
                    self.n_groups
                ),
            ));
        }
        // The sum too must be finite: weights of 1e308 each are finite, their sum is not.
        let sum: f64 = self.group_weights.iter().sum();
        if self
            .group_weights
            .iter()
            .any(|w| !w.is_finite() || *w < 0.0)
            || !(self.group_weights.is_empty() || (sum > 0.0 && sum.is_finite()))
        {
            return Err(ParamError::new(
                "group_weights",
                format!(
                    "must be non-negative with a positive, finite sum, got {:?}",
                    self.group_weights
                ),
            ));
        }
        if !(0.0..=MAX_SCALE).contains(&self.obs_noise) {
            return Err(ParamError::new(
                "obs_noise",
                format!(
                    "must be from 0 to {}, got {}",
                    crate::params::short_number(MAX_SCALE),
                    crate::params::short_number(self.obs_noise)
                ),
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LibraryParams {
    /// Number of elements; at least n_groups + 1 (specialists plus the generalist).
    pub n_elements: usize,
}

impl Default for LibraryParams {
    fn default() -> Self {
        Self { n_elements: 8 }
    }
}

impl Params for LibraryParams {
    fn validate(&self) -> Result<(), ParamError> {
        if !(2..=MAX_ELEMENTS).contains(&self.n_elements) {
            return Err(ParamError::new(
                "n_elements",
                format!("must be in 2..={MAX_ELEMENTS}, got {}", self.n_elements),
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CostParams {
    /// Uniform noise amplitude added to every cost.
    pub noise: f64,
    pub specialist: f64,
    pub runner_up: f64,
    pub generalist: f64,
    pub mismatch: f64,
    /// Simulated evaluation time per environment, in milliseconds (0 = none):
    /// makes the costs stage slow enough to exercise progress, locking and
    /// interruption like a real planner would.
    pub simulated_ms: u64,
    /// Fault injection for the engine's tests: the costs stage panics (inside a
    /// rayon task, as a bug in a planner would) when it reaches this env id.
    pub panic_at_env: Option<u32>,
}

impl Default for CostParams {
    fn default() -> Self {
        Self {
            noise: 0.05,
            specialist: 0.0,
            runner_up: 0.4,
            generalist: 0.6,
            mismatch: 1.0,
            simulated_ms: 0,
            panic_at_env: None,
        }
    }
}

/// The largest cost scale or noise the synthetic domain takes: far past any useful value,
/// and far below where the learner's squares and sums of costs and features overflow
/// (`costs.noise: 1e308` gave NaN scorer weights, after the stages ran).
const MAX_SCALE: f64 = 1e6;

impl Params for CostParams {
    fn validate(&self) -> Result<(), ParamError> {
        for (k, v) in [
            ("noise", self.noise),
            ("specialist", self.specialist),
            ("runner_up", self.runner_up),
            ("generalist", self.generalist),
            ("mismatch", self.mismatch),
        ] {
            if !(0.0..=MAX_SCALE).contains(&v) {
                return Err(ParamError::new(
                    k,
                    format!(
                        "must be from 0 to {}, got {}",
                        crate::params::short_number(MAX_SCALE),
                        crate::params::short_number(v)
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureKind {
    /// phi(x): one vector per environment.
    Env,
    /// phi(x, xi): one vector per environment-element pair.
    Pair,
    /// A constant feature only: the learner must fall back to the static list.
    None,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureParams {
    pub kind: FeatureKind,
    /// Pure-noise dimensions appended to the informative ones.
    pub extra_dims: usize,
}

impl Default for FeatureParams {
    fn default() -> Self {
        Self {
            kind: FeatureKind::Env,
            extra_dims: 2,
        }
    }
}

impl Params for FeatureParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.extra_dims > MAX_EXTRA_DIMS {
            return Err(ParamError::new(
                "extra_dims",
                format!("must be at most {MAX_EXTRA_DIMS}, got {}", self.extra_dims),
            ));
        }
        Ok(())
    }
}

/// Upper bounds on the synthetic domain's sizes, far above any useful problem, so that
/// the feature and weight buffers' sizes cannot overflow.
const MAX_GROUPS: usize = 10_000;
const MAX_ELEMENTS: usize = 100_000;
const MAX_EXTRA_DIMS: usize = 1_000_000;

/// Which group element `j` specialises in, if any.
fn specialty(j: usize, n_groups: usize, n_elements: usize) -> Option<usize> {
    (j < n_groups && j + 1 < n_elements).then_some(j)
}

impl Domain for Synthetic {
    type SampleParams = SampleParams;
    type LibraryParams = LibraryParams;
    type CostParams = CostParams;
    type FeatureParams = FeatureParams;

    fn name(&self) -> &'static str {
        "synthetic"
    }

    fn library_size(&self, p: &LibraryParams) -> Option<usize> {
        Some(p.n_elements)
    }

    fn sample(&self, p: &SampleParams, seed: u64) -> Result<Table, DomainError> {
        let n = p.sizes().total();
        let w = p.weights();
        let total: f64 = w.iter().sum();
        let mut groups = Vec::with_capacity(n);
        let mut obs = Vec::with_capacity(n * p.n_groups);
        for env_id in 0..n {
            let mut rng = Rng::derive(seed, "sample", &[env_id as u64]);
            let mut u = rng.uniform() * total;
            let mut g = p.n_groups - 1;
            for (k, wk) in w.iter().enumerate() {
                if u < *wk {
                    g = k;
                    break;
                }
                u -= wk;
            }
            groups.push(g as u32);
            for k in 0..p.n_groups {
                let signal = if k == g { 1.0 } else { 0.0 };
                obs.push(signal + p.obs_noise * rng.normal());
            }
        }
        Ok(Table::new()
            .with("env_id", Column::U32((0..n as u32).collect()))?
            .with("split", Column::Str(p.sizes().labels()))?
            .with("group", Column::U32(groups))?
            .with(
                "obs",
                Column::F64Fixed {
                    width: p.n_groups,
                    values: obs,
                },
            )?)
    }

    /// `obs` (the `n_groups` noisy group observations the features read) and,
    /// optionally, `group` (the latent group, if known: the features do not read it;
    /// default the largest observation's).
    fn env_table(
        &self,
        p: &SampleParams,
        _library: &Table,
        envs: &[crate::domains::EnvRecord],
    ) -> Result<Table, DomainError> {
        let (mut ids, mut groups, mut obs) = (Vec::new(), Vec::new(), Vec::new());
        for r in envs {
            r.check_fields(&["obs", "group"])?;
            let o = r
                .opt_f64_list("obs")?
                .ok_or_else(|| r.error("obs", "is required"))?;
            if o.len() != p.n_groups {
                return Err(r.error(
                    "obs",
                    format!(
                        "has {} values; the config's sample.n_groups is {}",
                        o.len(),
                        p.n_groups
                    ),
                ));
            }
            let g = match r.opt_u32("group")? {
                Some(g) if g as usize >= p.n_groups => {
                    return Err(
                        r.error("group", format!("is {g}; the groups are 0..{}", p.n_groups))
                    )
                }
                Some(g) => g,
                None => crate::learn::argmax_predict(&o, p.n_groups)[0],
            };
            ids.push(r.id());
            groups.push(g);
            obs.extend(o);
        }
        Ok(Table::new()
            .with("env_id", Column::U32(ids))?
            .with("group", Column::U32(groups))?
            .with(
                "obs",
                Column::F64Fixed {
                    width: p.n_groups,
                    values: obs,
                },
            )?)
    }

    fn library(
        &self,
        p: &LibraryParams,
        _seed: u64,
        envs: &Table,
        _progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        let (n_groups, _) = envs.f64_fixed("obs")?;
        let l = p.n_elements;
        let names = (0..l)
            .map(|j| match specialty(j, n_groups, l) {
                Some(g) => format!("specialist_{g}"),
                None if j + 1 == l => "generalist".to_string(),
                None => format!("decoy_{j}"),
            })
            .collect();
        Ok(Table::new()
            .with("element_id", Column::U32((0..l as u32).collect()))?
            .with("name", Column::Str(names))?)
    }

    fn costs(
        &self,
        p: &CostParams,
        seed: u64,
        envs: &Table,
        library: &Table,
        progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        let env_ids = envs.u32("env_id")?;
        let groups = envs.u32("group")?;
        let (n_groups, _) = envs.f64_fixed("obs")?;
        let l = library.n_rows();
        progress.set_total((env_ids.len() * l) as u64);
        let mut e = Vec::new();
        let mut el = Vec::new();
        let mut cost = Vec::new();
        for (&env_id, &g) in env_ids.iter().zip(groups) {
            let g = g as usize;
            for j in 0..l {
                let mut rng = Rng::derive(seed, "costs", &[env_id as u64, j as u64]);
                let base = if j + 1 == l {
                    p.generalist
                } else if specialty(j, n_groups, l) == Some(g) {
                    p.specialist
                } else if specialty(j, n_groups, l) == Some((g + 1) % n_groups) {
                    p.runner_up
                } else {
                    p.mismatch
                };
                e.push(env_id);
                el.push(j as u32);
                cost.push(base + p.noise * rng.uniform());
            }
            if p.panic_at_env == Some(env_id) {
                rayon::join(|| panic!("synthetic fault injected at env {env_id}"), || ());
            }
            if p.simulated_ms > 0 {
                std::thread::sleep(std::time::Duration::from_millis(p.simulated_ms));
            }
            progress.inc(l as u64);
        }
        Ok(Table::new()
            .with("env_id", Column::U32(e))?
            .with("element_id", Column::U32(el))?
            .with("cost", Column::F64(cost))?)
    }

    fn features(
        &self,
        p: &FeatureParams,
        envs: &Table,
        library: &Table,
        _progress: &dyn Progress,
    ) -> Result<Table, DomainError> {
        let env_ids = envs.u32("env_id")?;
        let (n_groups, obs) = envs.f64_fixed("obs")?;
        let l = library.n_rows();
        // Noise dimensions are a fixed function of the ids, so features need no seed.
        let noise = |env: u32, j: u64, k: usize| {
            Rng::derive(0, "synthetic-features", &[env as u64, j, k as u64]).normal()
        };
        let mut t = Table::new();
        match p.kind {
            FeatureKind::Env | FeatureKind::None => {
                let d = if p.kind == FeatureKind::None {
                    1
                } else {
                    n_groups + p.extra_dims
                };
                let mut phi = Vec::with_capacity(env_ids.len() * d);
                for (i, &env) in env_ids.iter().enumerate() {
                    if p.kind == FeatureKind::None {
                        phi.push(1.0);
                        continue;
                    }
                    phi.extend_from_slice(&obs[i * n_groups..(i + 1) * n_groups]);
                    phi.extend((0..p.extra_dims).map(|k| noise(env, u64::MAX, k)));
                }
                t.push("env_id", Column::U32(env_ids.to_vec()))?;
                t.push(
                    "phi",
                    Column::F64Fixed {
                        width: d,
                        values: phi,
                    },
                )?;
            }
            FeatureKind::Pair => {
                let d = 2 + p.extra_dims;
                let mut e = Vec::new();
                let mut el = Vec::new();
                let mut phi = Vec::new();
                for (i, &env) in env_ids.iter().enumerate() {
                    for j in 0..l {
                        e.push(env);
                        el.push(j as u32);
                        let spec = specialty(j, n_groups, l);
                        phi.push(spec.map_or(0.0, |g| obs[i * n_groups + g]));
                        phi.push(if j + 1 == l { 1.0 } else { 0.0 });
                        phi.extend((0..p.extra_dims).map(|k| noise(env, j as u64, k)));
                    }
                }
                t.push("env_id", Column::U32(e))?;
                t.push("element_id", Column::U32(el))?;
                t.push(
                    "phi",
                    Column::F64Fixed {
                        width: d,
                        values: phi,
                    },
                )?;
            }
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domains::NoProgress;

    #[test]
    fn sizes_beyond_the_bounds_are_refused() {
        let s = |n_groups| SampleParams {
            n_groups,
            ..SampleParams::default()
        };
        assert!(s(MAX_GROUPS).validate().is_ok());
        let e = s(1 << 62).validate().unwrap_err();
        assert_eq!(e.key(), "n_groups", "{e:?}");
        let lib = |n_elements| LibraryParams { n_elements };
        assert!(lib(MAX_ELEMENTS).validate().is_ok());
        assert!(lib(MAX_ELEMENTS + 1).validate().is_err());
        let f = |extra_dims| FeatureParams {
            extra_dims,
            ..FeatureParams::default()
        };
        assert!(f(MAX_EXTRA_DIMS).validate().is_ok());
        assert!(f(1 << 61).validate().is_err());
        // Weights that are each finite but whose sum is not.
        let w = |group_weights: Vec<f64>| SampleParams {
            n_groups: group_weights.len(),
            group_weights,
            ..SampleParams::default()
        };
        assert!(w(vec![1e307; 4]).validate().is_ok());
        let e = w(vec![1e308; 4]).validate().unwrap_err();
        assert_eq!(e.key(), "group_weights", "{e:?}");
        assert!(e.message.contains("finite sum"), "{e}");
    }

    #[test]
    fn planted_structure_is_there() {
        let d = Synthetic;
        let envs = d.sample(&SampleParams::default(), 1).unwrap();
        let lib = d
            .library(&LibraryParams::default(), 1, &envs, &NoProgress)
            .unwrap();
        let costs = d
            .costs(&CostParams::default(), 1, &envs, &lib, &NoProgress)
            .unwrap();
        let l = lib.n_rows();
        let groups = envs.u32("group").unwrap();
        let c = costs.f64("cost").unwrap();
        // The specialist of an environment's group is its best element.
        for (i, &g) in groups.iter().enumerate() {
            let row = &c[i * l..(i + 1) * l];
            let best = (0..l).min_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
            assert_eq!(best, g as usize);
        }
        // Group frequencies are skewed: group 0 is the most common.
        let count = |g| groups.iter().filter(|&&x| x == g).count();
        assert!(count(0) > count(1) && count(1) > count(3));
    }

    #[test]
    fn bad_params_name_the_key() {
        let p = SampleParams {
            group_weights: vec![1.0],
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().key(), "group_weights");
    }
}
