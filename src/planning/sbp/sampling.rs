//! The samplers of the RRT* family and BIT*: OMPL's direct informed sampler, and the tunnel
//! and obstacle samplers of RRT* Tunnel and RRT* Obstacle.
//!
//! - **Informed** (OMPL's `PathLengthDirectInfSampler` for one start and one goal): once a
//!   solution of cost `c` exists, samples are uniform over the prolate hyperspheroid
//!   `{x : |x - start| + |x - goal| <= c}` intersected with the space. As OMPL does, it
//!   samples the ellipsoid and rejects states outside the bounds when the ellipsoid's measure
//!   is below the space's, and samples the space and rejects states outside the ellipsoid
//!   otherwise, within a number of attempts. Without a solution it is the uniform sampler.
//! - **Tunnel** (*decision*, after CASE_STUDIES.md D: no public definition of the Planner
//!   Ensemble's RRT*-Tunnel was found): samples uniform over the tunnel of half-width `w`
//!   around the straight start-goal segment, `{x : dist(x, [start, goal]) <= w}`, intersected
//!   with the space, by rejection from the tunnel's bounding box clipped to the space. In case
//!   study D (start and goal on the left and right walls) the tunnel is the band
//!   `[0, 2000] x [1000 - w, 1000 + w]` and no sample is rejected. Every non-goal sample of the
//!   planner comes from the tunnel, so its tree stays inside it (steering between two tunnel
//!   states stays in the convex tunnel).
//! - **Obstacle** (*decision*, after CASE_STUDIES.md D): samples uniform over the free band
//!   within `t` of an obstacle boundary, `{x : 0 < clearance(x) <= t}`, by rejection from the
//!   uniform sampler. Each candidate costs one clearance query, counted as a state check (it is
//!   a question to the collision checker, as OMPL's obstacle-based valid-state sampler counts
//!   its `isValid` calls). After OMPL's `number_sampling_attempts` (100) failed candidates the
//!   iteration is skipped, as RRT* skips it when its informed sampler fails.

use super::space::{distance2, RealVectorSpace, SpaceInformation, StateValidityChecker};
use crate::rng::Rng;

/// Volume of the unit ball in R^d (OMPL's `unitNBallMeasure`).
pub fn unit_ball_measure(d: usize) -> f64 {
    let d = d as f64;
    std::f64::consts::PI.powf(d / 2.0) / gamma_half_plus_one(d)
}

/// Gamma(d/2 + 1) for integer d.
fn gamma_half_plus_one(d: f64) -> f64 {
    // Gamma(n + 1) = n!; Gamma(n + 1/2 + 1) = (n + 1/2)(n - 1/2)...(1/2) sqrt(pi).
    let mut x = d / 2.0;
    let mut g = 1.0;
    while x > 0.75 {
        g *= x;
        x -= 1.0;
    }
    if (x - 0.5).abs() < 1e-9 {
        g *= std::f64::consts::PI.sqrt() * 0.5;
    }
    g
}

/// A state uniform in the unit ball of R^D.
fn unit_ball<const D: usize>(rng: &mut Rng) -> [f64; D] {
    loop {
        let mut v = [0.0; D];
        let mut n2 = 0.0;
        for x in v.iter_mut() {
            *x = rng.normal();
            n2 += *x * *x;
        }
        if n2 > 1e-300 {
            let scale = rng.uniform().powf(1.0 / D as f64) / n2.sqrt();
            for x in v.iter_mut() {
                *x *= scale;
            }
            return v;
        }
    }
}

/// The prolate hyperspheroid with foci `start` and `goal`, for transverse diameters >= their
/// distance.
#[derive(Debug, Clone, Copy)]
pub struct Phs<const D: usize> {
    start: [f64; D],
    goal: [f64; D],
    centre: [f64; D],
    c_min: f64,
    /// Householder vector mapping e_1 to the unit focal axis (`None`: identity).
    householder: Option<[f64; D]>,
}

impl<const D: usize> Phs<D> {
    pub fn new(start: [f64; D], goal: [f64; D]) -> Self {
        let c_min = distance2(&start, &goal).sqrt();
        let mut centre = [0.0; D];
        let mut axis = [0.0; D];
        for i in 0..D {
            centre[i] = 0.5 * (start[i] + goal[i]);
            axis[i] = if c_min > 0.0 {
                (goal[i] - start[i]) / c_min
            } else if i == 0 {
                1.0
            } else {
                0.0
            };
        }
        // H = I - 2 v v^T / |v|^2 with v = e_1 - axis maps e_1 to axis.
        let mut v = axis;
        for x in v.iter_mut() {
            *x = -*x;
        }
        v[0] += 1.0;
        let n2: f64 = v.iter().map(|x| x * x).sum();
        let householder = if n2 > 1e-24 { Some(v) } else { None };
        Phs {
            start,
            goal,
            centre,
            c_min,
            householder,
        }
    }

    pub fn min_transverse_diameter(&self) -> f64 {
        self.c_min
    }

    /// Heuristic cost of a solution through `x`: `|x - start| + |x - goal|`.
    pub fn path_length(&self, x: &[f64; D]) -> f64 {
        distance2(x, &self.start).sqrt() + distance2(x, &self.goal).sqrt()
    }

    /// Measure of the ellipsoid of transverse diameter `c` (OMPL's `getPhsMeasure`).
    pub fn measure(&self, c: f64) -> f64 {
        if c <= self.c_min {
            return 0.0;
        }
        let conj = (c * c - self.c_min * self.c_min).sqrt() / 2.0;
        unit_ball_measure(D) * (c / 2.0) * conj.powi(D as i32 - 1)
    }

    /// A state uniform in the ellipsoid of transverse diameter `c >= c_min`.
    pub fn sample(&self, rng: &mut Rng, c: f64) -> [f64; D] {
        let ball = unit_ball::<D>(rng);
        let r1 = c / 2.0;
        let r2 = (c * c - self.c_min * self.c_min).max(0.0).sqrt() / 2.0;
        let mut y = ball;
        y[0] *= r1;
        for v in y.iter_mut().skip(1) {
            *v *= r2;
        }
        if let Some(h) = self.householder {
            let n2: f64 = h.iter().map(|x| x * x).sum();
            let dot: f64 = h.iter().zip(&y).map(|(a, b)| a * b).sum();
            let f = 2.0 * dot / n2;
            for (yi, hi) in y.iter_mut().zip(&h) {
                *yi -= f * hi;
            }
        }
        for (yi, ci) in y.iter_mut().zip(&self.centre) {
            *yi += ci;
        }
        y
    }
}

/// OMPL's `PathLengthDirectInfSampler::sampleUniform(state, maxCost)`: uniform in the
/// informed set of cost `c_best` intersected with the space, within `attempts` tries;
/// uniform over the space while `c_best` is infinite.
pub fn sample_informed<const D: usize>(
    space: &RealVectorSpace<D>,
    phs: &Phs<D>,
    c_best: f64,
    attempts: u64,
    rng: &mut Rng,
) -> Option<[f64; D]> {
    if !c_best.is_finite() {
        return Some(space.sample_uniform(rng));
    }
    let sample_space = space.measure() < phs.measure(c_best);
    for _ in 0..attempts {
        if sample_space {
            let x = space.sample_uniform(rng);
            if phs.path_length(&x) <= c_best {
                return Some(x);
            }
        } else {
            let x = phs.sample(rng, c_best);
            if space.satisfies_bounds(&x) {
                return Some(x);
            }
        }
    }
    None
}

/// The tunnel of half-width `w` around the segment `[a, b]`, clipped to the space.
#[derive(Debug, Clone, Copy)]
pub struct Tunnel<const D: usize> {
    a: [f64; D],
    b: [f64; D],
    half_width: f64,
    lo: [f64; D],
    hi: [f64; D],
}

impl<const D: usize> Tunnel<D> {
    pub fn new(space: &RealVectorSpace<D>, a: [f64; D], b: [f64; D], half_width: f64) -> Self {
        let mut lo = [0.0; D];
        let mut hi = [0.0; D];
        for i in 0..D {
            lo[i] = (a[i].min(b[i]) - half_width).max(space.low()[i]);
            hi[i] = (a[i].max(b[i]) + half_width).min(space.high()[i]);
        }
        Tunnel {
            a,
            b,
            half_width,
            lo,
            hi,
        }
    }

    /// Distance from `x` to the segment.
    #[allow(clippy::needless_range_loop)] // per-axis vector maths
    pub fn distance(&self, x: &[f64; D]) -> f64 {
        let mut ab2 = 0.0;
        let mut t = 0.0;
        for i in 0..D {
            let d = self.b[i] - self.a[i];
            ab2 += d * d;
            t += (x[i] - self.a[i]) * d;
        }
        let t = if ab2 > 0.0 {
            (t / ab2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let mut d2 = 0.0;
        for i in 0..D {
            let p = self.a[i] + t * (self.b[i] - self.a[i]);
            d2 += (x[i] - p) * (x[i] - p);
        }
        d2.sqrt()
    }

    /// A state uniform in the tunnel, by rejection from its clipped bounding box.
    #[allow(clippy::needless_range_loop)] // per-axis bounds
    pub fn sample(&self, rng: &mut Rng, attempts: u64) -> Option<[f64; D]> {
        for _ in 0..attempts {
            let mut x = [0.0; D];
            for i in 0..D {
                x[i] = if self.hi[i] > self.lo[i] {
                    rng.range(self.lo[i], self.hi[i])
                } else {
                    self.lo[i]
                };
            }
            if self.distance(&x) <= self.half_width {
                return Some(x);
            }
        }
        None
    }
}

/// A free state within `threshold` of an obstacle boundary (`0 < clearance <= threshold`),
/// by rejection from the uniform sampler; each candidate is one counted clearance query.
pub fn sample_near_obstacles<const D: usize, V: StateValidityChecker<D> + ?Sized>(
    si: &mut SpaceInformation<'_, D, V>,
    threshold: f64,
    attempts: u64,
    rng: &mut Rng,
) -> Option<[f64; D]> {
    for _ in 0..attempts {
        let x = si.space.sample_uniform(rng);
        let c = si.clearance(&x);
        if c > 0.0 && c <= threshold {
            return Some(x);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_ball_measures() {
        assert!((unit_ball_measure(1) - 2.0).abs() < 1e-12);
        assert!((unit_ball_measure(2) - std::f64::consts::PI).abs() < 1e-12);
        assert!((unit_ball_measure(3) - 4.0 / 3.0 * std::f64::consts::PI).abs() < 1e-12);
        assert!((unit_ball_measure(4) - std::f64::consts::PI.powi(2) / 2.0).abs() < 1e-12);
    }

    #[test]
    fn informed_samples_are_uniform_in_the_ellipse() {
        let space = RealVectorSpace::new([0.0, 0.0], [2000.0, 2000.0]).unwrap();
        let phs = Phs::new([0.0, 1000.0], [2000.0, 1000.0]);
        let mut rng = Rng::derive(3, "phs-test", &[]);
        let c = 2200.0;
        let n = 40_000;
        let (mut mx, mut my, mut inside_half) = (0.0, 0.0, 0);
        for _ in 0..n {
            let x = sample_informed(&space, &phs, c, 100, &mut rng).unwrap();
            assert!(phs.path_length(&x) <= c + 1e-9);
            assert!(space.satisfies_bounds(&x));
            mx += x[0];
            my += x[1];
            // The inner ellipse of half the axes holds a quarter of the area.
            let (u, v) = ((x[0] - 1000.0) / 1100.0, (x[1] - 1000.0) / (0.5 * 916.515));
            if u * u + v * v <= 0.25 {
                inside_half += 1;
            }
        }
        assert!((mx / n as f64 - 1000.0).abs() < 10.0);
        assert!((my / n as f64 - 1000.0).abs() < 5.0);
        let frac = inside_half as f64 / n as f64;
        assert!((frac - 0.25).abs() < 0.01, "{frac}");
        // A rotated 3D ellipsoid: samples satisfy the focal inequality.
        let phs3 = Phs::new([0.0, 0.0, 0.0], [1.0, 2.0, -2.0]);
        for _ in 0..1000 {
            let x = phs3.sample(&mut rng, 3.5);
            assert!(phs3.path_length(&x) <= 3.5 + 1e-9);
        }
        // Semi-axes 1.75 and sqrt(3.5^2 - 3^2) / 2 (twice).
        let expected = 4.0 / 3.0 * std::f64::consts::PI * 1.75 * (3.25 / 4.0);
        assert!((phs3.measure(3.5) - expected).abs() < 1e-12);
    }

    #[test]
    fn tunnel_samples_stay_in_the_tunnel() {
        let space = RealVectorSpace::new([0.0, 0.0], [2000.0, 2000.0]).unwrap();
        let t = Tunnel::new(&space, [0.0, 1000.0], [2000.0, 1000.0], 50.0);
        let mut rng = Rng::derive(4, "tunnel-test", &[]);
        for _ in 0..1000 {
            let x = t.sample(&mut rng, 1).unwrap();
            assert!((x[1] - 1000.0).abs() <= 50.0 && (0.0..=2000.0).contains(&x[0]));
        }
        let diag = Tunnel::new(&space, [0.0, 0.0], [2000.0, 2000.0], 10.0);
        for _ in 0..200 {
            if let Some(x) = diag.sample(&mut rng, 100) {
                assert!((x[0] - x[1]).abs() / 2f64.sqrt() <= 10.0 + 1e-9);
            }
        }
    }
}
