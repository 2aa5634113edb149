//! The rows of the learner stages' tables: each artifact schema written once.
//!
//! `train_level`, `evaluate` and `report` write and read their tables through
//! these structs ([`crate::table_row!`]), so a column's name, type and order are
//! spelled in one place and a reader gets typed values (a method is a
//! [`Method`], not a string to compare). Baselines have no surrogate: their
//! `surrogate` column reads `none`.

use crate::learn::{Marginals, Method, Split, Surrogate};

crate::named_enum! {
    /// The paper's two feature cases (section 3.1).
    pub enum FeatureCase: "feature case" {
        /// phi(x, xi): one shared weight vector (3.1.1).
        Pair = "pair",
        /// phi(x): one weight vector per element (3.1.2).
        Env = "env",
    }
}

crate::table_row! {
    /// `split`: which split each environment is in.
    pub struct SplitRow {
        pub env_id: u32,
        pub split: Split,
    }
}

crate::table_row! {
    /// `train_level@k` `data`: the stored scorer. phi(x): one row per element with
    /// the centred beta_j for the standardised features followed by the bias;
    /// phi(x, xi): one row (element_id 0) with the shared beta. `mean`/`scale` are
    /// the training-split standardisation. `bias` is the bias feature's value the
    /// level was trained with (`train.bias`); the stored bias weight already
    /// includes it, so a score is always `beta . (std(phi), 1)`.
    pub struct WeightRow {
        pub method: Method,
        pub surrogate: Option<Surrogate>,
        pub marginals: Marginals,
        pub bias: f64,
        pub feature_case: FeatureCase,
        pub element_id: u32,
        pub lambda: f64,
        pub objective: f64,
        pub iterations: i64,
        pub converged: bool,
        pub beta: Vec<f64>,
        pub mean: Vec<f64>,
        pub scale: Vec<f64>,
    }
}

crate::table_row! {
    /// `train_level@k` `predictions`: this level's element for every environment, and for
    /// the training environments its out-of-fold element (the prediction of the fold
    /// scorer that did not see the environment; `element_id` elsewhere, and where no folds
    /// were fitted).
    pub struct LevelPredictionRow {
        pub env_id: u32,
        pub method: Method,
        pub surrogate: Option<Surrogate>,
        pub element_id: u32,
        pub oof_element_id: u32,
    }
}

crate::table_row! {
    /// `train_level@k` `lambdas`: one row per candidate lambda, the evidence for the choice.
    pub struct LambdaRow {
        pub method: Method,
        pub surrogate: Option<Surrogate>,
        pub marginals: Marginals,
        pub bias: f64,
        pub lambda: f64,
        pub validation_loss: f64,
        pub objective: f64,
        pub iterations: i64,
        pub converged: bool,
    }
}

crate::table_row! {
    /// `evaluate` `data`: a method's list of size `list_size` on a split.
    /// `gap_remaining = (m - oracle) / (static - oracle)` (NaN where static is 0);
    /// `[ci_low, ci_high]` is a percentile bootstrap interval over environments.
    pub struct MetricRow {
        pub method: Method,
        pub surrogate: Option<Surrogate>,
        pub list_size: u32,
        pub split: Split,
        pub mean_loss: f64,
        pub solved_fraction: f64,
        pub gap_remaining: f64,
        pub ci_low: f64,
        pub ci_high: f64,
        pub n: u32,
    }
}

crate::table_row! {
    /// `evaluate` `predictions`: the element each method puts at each level, and its cost.
    pub struct ListPredictionRow {
        pub env_id: u32,
        pub split: Split,
        pub method: Method,
        pub surrogate: Option<Surrogate>,
        pub level: u32,
        pub element_id: u32,
        pub cost: f64,
    }
}

crate::table_row! {
    /// `evaluate` `levels`: the lambda chosen at each level of each learned method.
    pub struct LevelRow {
        pub method: Method,
        pub surrogate: Option<Surrogate>,
        pub level: u32,
        pub marginals: Marginals,
        pub bias: f64,
        pub lambda: f64,
        pub validation_loss: f64,
        pub iterations: i64,
        pub converged: bool,
    }
}

crate::table_row! {
    /// `report` `data`: the test rows of the metrics, for programmatic use.
    pub struct ReportRow {
        pub method: Method,
        pub surrogate: Option<Surrogate>,
        pub list_size: u32,
        pub mean_loss: f64,
        pub ci_low: f64,
        pub ci_high: f64,
    }
}

crate::table_row! {
    /// `report` `against_static`: each learned list against the static list of the same
    /// size on one split, environment by environment (`compare::against`): `diff` is the
    /// mean of the learned list's loss minus the static list's (negative: better),
    /// `[ci_low, ci_high]` its paired percentile bootstrap interval, `better` / `worse` the
    /// environments below / above 0 (of `n`; the rest tie).
    pub struct AgainstRow {
        pub method: Method,
        pub surrogate: Option<Surrogate>,
        pub list_size: u32,
        pub split: Split,
        pub diff: f64,
        pub ci_low: f64,
        pub ci_high: f64,
        pub better: u32,
        pub worse: u32,
        pub n: u32,
    }
}
