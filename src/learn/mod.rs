//! The list-prediction learner of the paper (sections 2-4): losses, surrogates, linear
//! scorers, their solvers, greedy level-by-level list training, the baselines and the metrics.
//!
//! Why it is shaped this way:
//! - It is plain library code over flat row-major `f64` slices (no `Table`, no IO), so the
//!   stages can feed it whatever they read and the tests can feed it small hand-made problems.
//! - Both feature cases of the paper (3.1.1 `phi(x, xi)`, 3.1.2 `phi(x)`) go through one
//!   [`Phi`] enum; internally each becomes a *design* (see `design.rs`) that maps a weight
//!   vector to the scores of the training pairs and back. Every solver works on a design, so
//!   the subgradient method, conjugate gradients, Newton-CG on the smoothed hinge and ADMM
//!   share one code path for both cases.
//! - The training features are first projected onto an orthonormal basis of their own span
//!   (representer theorem: the loss sees the weights only through the training features and
//!   the L2 penalty kills the orthogonal part), so a problem with d = 1620 features and
//!   N = 675 environments is solved in at most 675 dimensions. Weights are mapped back to the
//!   full feature space for storage, so a [`Scorer`] is just standardisation + weights.
//! - Greedy list training ([`train_level`]) is one call per level, so each level can be its
//!   own pipeline stage: it takes the predictions of the earlier levels and returns this
//!   level's.
//!
//! Notation follows the paper: `c_ij` costs, `l_ij = c_ij - min_j c_ij` losses, `l^k_ij` the
//! marginal losses at level k, `s_ij` scores, `psi` the surrogate, `lambda` the L2 weight.
//! Element ids are `u32` indices `0..l` into the library.

mod active_set;
mod baselines;
mod data;
mod design;
mod gemm;
mod levels;
mod linalg;
mod metrics;
mod scorer;
mod solvers;

pub use baselines::{
    append_features, fit_regression, oracle_list, random_list_expected_loss,
    random_solve_probability, static_list, train_level_regression,
};
pub use data::{argmax_predict, best_so_far, marginal_losses, FeatureKind, Phi, Standardizer};
pub use levels::{
    fit, fit_standardized, fold_of, train_level, train_level_cv, CrossFit, Fit, LambdaResult,
    LevelFit, Marginals, LAMBDA_RANGE,
};
pub use metrics::{
    bootstrap_ci, bootstrap_ci_with, gap_remaining, list_losses, mean, seed_for, solved_fraction,
    solved_tol, solved_tol_of_span, static_list_losses, SplitMix64, SOLVED_TOL,
};
pub use scorer::{scores, Scorer, SCORES_OVERFLOW};
pub use solvers::{SolverKind, SolverOpts, Surrogate};

crate::named_enum! {
    /// The methods whose lists lp trains or computes (learned, baselines, bound).
    pub enum Method: "method" {
        /// The paper's greedy list of loss-sensitive classifiers (eq. 12-13).
        Conseqopt = "conseqopt",
        /// Dey et al.: regress the marginal losses, predict the argmin.
        LossRegression = "loss_regression",
        /// CONSEQOPT with features appended down the levels (eq. 25).
        Appended = "appended",
        /// The greedy list without features (SeqOpt), fitted on train.
        Static = "static",
        /// A uniformly random list of distinct elements (exact expectation).
        Random = "random",
        /// The best element of every environment: loss 0 by definition.
        Oracle = "oracle",
    }
}

crate::named_enum! {
    /// Which part of the data an environment belongs to.
    pub enum Split: "split" {
        Train = "train",
        Validation = "validation",
        Test = "test",
    }
}

/// Errors of the learner: bad shapes, bad parameters, bad values. Messages name the value.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LearnError {
    /// A slice does not have the length its shape parameters imply.
    #[error("{what}: expected length {expected}, got {got}")]
    Shape {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    /// A row index is not below the number of environments.
    #[error("{what}: row {row} out of range (n = {n})")]
    RowOutOfRange {
        what: &'static str,
        row: usize,
        n: usize,
    },
    /// An element id is not below the library size.
    #[error("{what}: element {element} out of range (l = {l})")]
    ElementOutOfRange {
        what: &'static str,
        element: u32,
        l: usize,
    },
    /// A parameter has an invalid value (negative lambda, zero budget, ...).
    #[error("invalid {name} = {value}: {why}")]
    Parameter {
        name: &'static str,
        value: String,
        why: &'static str,
    },
    /// An input contains NaN or an infinity where a finite number is required.
    #[error("{what}: non-finite value {value} at index {index}")]
    NonFinite {
        what: &'static str,
        index: usize,
        value: f64,
    },
    /// A required row set is empty.
    #[error("{0}: no rows")]
    Empty(&'static str),
    /// The scorer and the features disagree on the feature case or dimensions.
    #[error("scorer/features mismatch: {0}")]
    Mismatch(String),
}

pub(crate) type Result<T> = std::result::Result<T, LearnError>;

#[cfg(test)]
mod tests;
