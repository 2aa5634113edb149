//! The picture of one environment for the report (paper Figs. 3 and 4).
//!
//! Like the paper's figures: the obstacle field as a grayscale image (squares dark, the
//! epsilon clearance band shaded by w_obs, free space white), start and goal as cyan dots,
//! and for each listed element (level 1 first) its CHOMP-optimised trajectory in the level's
//! colour (red, blue, green as in the paper, then the plot palette) over its seed, dashed in
//! a paler tone. The trajectories are recomputed with the costs stage's params, so the
//! picture shows exactly what the cost matrix scored.

use crate::domains::DomainError;
use crate::planning::chomp::w_obs;
use crate::plot::{level_colour, Canvas, PixelRect, Rgb, Viewport};
use crate::table::Table;

use super::{element_waypoints, env_squares, optimise, CostParams, GOAL, START};

/// Side of the square picture, in pixels.
pub const SIZE: usize = 420;

fn plot_err(e: crate::plot::PlotError) -> DomainError {
    DomainError::Data(format!("figure: {e}"))
}

/// Draws environment row `env_row` with the listed elements' seeds and optimised trajectories.
pub fn draw(
    p: &CostParams,
    envs: &Table,
    library: &Table,
    env_row: usize,
    elements: &[u32],
) -> Result<Canvas, DomainError> {
    let squares = env_squares(envs, env_row, p.epsilon)?;
    let ids = library.u32("element_id")?;
    let mut canvas = Canvas::new(SIZE, SIZE, Rgb::WHITE).map_err(plot_err)?;
    let rect = PixelRect {
        left: 0.0,
        top: 0.0,
        width: SIZE as f64,
        height: SIZE as f64,
    };
    let vp = Viewport::fit((-0.05, 1.05), (-0.05, 1.05), rect).map_err(plot_err)?;
    let eps = p.epsilon;
    let inside = Rgb(70, 70, 70);
    let band = Rgb(190, 190, 190);
    canvas.shade(&vp, |x, y| {
        let d = squares.signed_distance([x, y]);
        if d < 0.0 {
            inside
        } else {
            // w_obs / w_obs(0) runs from 1 on the boundary to 0 at epsilon.
            Rgb::WHITE.mix(band, w_obs(d, eps).0 / (0.5 * eps))
        }
    });
    // The unit square, for scale.
    let corners = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)];
    let px: Vec<(f64, f64)> = corners.iter().map(|&(x, y)| vp.to_pixel(x, y)).collect();
    canvas.polyline(&px, 1.0, Rgb::LIGHT_GRAY);
    let to_px = |traj: &[[f64; 2]]| -> Vec<(f64, f64)> {
        std::iter::once(&START)
            .chain(traj.iter())
            .chain(std::iter::once(&GOAL))
            .map(|q| vp.to_pixel(q[0], q[1]))
            .collect()
    };
    for (k, &e) in elements.iter().enumerate() {
        let row = ids.iter().position(|&i| i == e).ok_or_else(|| {
            DomainError::Data(format!("figure: the library has no element_id {e}"))
        })?;
        let seed = element_waypoints(library, row)?;
        let result = optimise(&squares, &seed, p)?;
        let colour = level_colour(k);
        canvas.dashed_polyline(&to_px(&seed), 1.5, 6.0, 4.0, colour.mix(Rgb::WHITE, 0.45));
        canvas.polyline(&to_px(&result.trajectory), 2.5, colour);
    }
    for q in [START, GOAL] {
        let (x, y) = vp.to_pixel(q[0], q[1]);
        canvas.fill_circle(x, y, 6.0, Rgb::CYAN);
    }
    Ok(canvas)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domains::seeds2d::{LibraryParams, SampleParams, Seeds2d};
    use crate::domains::{Domain, NoProgress};

    #[test]
    fn figure_shows_obstacles_endpoints_and_level_colours() {
        let s = SampleParams {
            n_train: 2,
            n_validation: 0,
            n_test: 0,
            ..SampleParams::default()
        };
        let envs = Seeds2d.sample(&s, 5).unwrap();
        let l = LibraryParams {
            size: 2,
            ..LibraryParams::default()
        };
        let lib = Seeds2d.library(&l, 5, &envs, &NoProgress).unwrap();
        let c = Seeds2d
            .figure(&CostParams::default(), &envs, &lib, 1, &[1, 0], 0)
            .unwrap()
            .unwrap();
        assert_eq!((c.width(), c.height()), (SIZE, SIZE));
        let count = |rgb: Rgb| {
            (0..SIZE)
                .flat_map(|y| (0..SIZE).map(move |x| (x, y)))
                .filter(|&(x, y)| c.get(x, y) == Some(rgb))
                .count()
        };
        // The fixed centre square is drawn dark: its middle pixel (0.5, 0.5) -> pixel 210.
        assert_eq!(c.get(210, 210), Some(Rgb(70, 70, 70)));
        assert!(count(Rgb::RED) > 100 && count(Rgb::BLUE) > 100);
        assert!(count(Rgb::CYAN) > 50);
        assert!(Seeds2d
            .figure(&CostParams::default(), &envs, &lib, 0, &[7], 0)
            .unwrap()
            .is_err());
    }
}
