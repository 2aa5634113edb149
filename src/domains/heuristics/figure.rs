//! The picture of one environment for the report (paper Fig. 5): one panel per
//! list level, each with the box, the two blocks, and snapshots of the arm along
//! the path MHA* found with that level's predicted heuristic (light to dark from
//! start to goal), its attractor pose dashed, and the expansion count. The paths
//! are re-planned with the costs stage's params, so the picture shows exactly
//! what the cost matrix scored.

use crate::domains::DomainError;
use crate::plot::{self, level_colour, Canvas, PixelRect, Rgb, Viewport};
use crate::table::Table;

use super::{elements_from_table, envs_from_table, link_points, plan, CostParams, BOUNDS};

const W: usize = 320;
const H: usize = 250;

fn plot_err(e: plot::PlotError) -> DomainError {
    DomainError::Data(format!("figure: {e}"))
}

fn arm(cv: &mut Canvas, vp: &Viewport, theta: [f64; 4], width: f64, c: Rgb, dashed: bool) {
    let pts: Vec<(f64, f64)> = link_points(theta)
        .iter()
        .map(|p| vp.to_pixel(p[0], p[1]))
        .collect();
    if dashed {
        cv.dashed_polyline(&pts, width, 4.0, 3.0, c);
    } else {
        cv.polyline(&pts, width, c);
    }
    for p in &pts[1..4] {
        cv.fill_circle(p.0, p.1, width * 0.9, c);
    }
}

pub fn draw(
    p: &CostParams,
    envs: &Table,
    library: &Table,
    env_row: usize,
    elements: &[u32],
) -> Result<Canvas, DomainError> {
    let env = *envs_from_table(envs)?
        .get(env_row)
        .ok_or_else(|| DomainError::Data(format!("figure: no environment row {env_row}")))?;
    let lib = elements_from_table(library)?;
    let mut panels = Vec::new();
    for (k, &e) in elements.iter().enumerate() {
        let element = lib
            .get(e as usize)
            .ok_or_else(|| DomainError::Data(format!("figure: no element {e}")))?;
        let plan = plan(&env, element, p)?;
        let mut cv = Canvas::new(W, H, Rgb::WHITE).map_err(plot_err)?;
        let vp = Viewport::fit(
            (BOUNDS.x_min, BOUNDS.x_max),
            (BOUNDS.y_min, BOUNDS.y_max),
            PixelRect {
                left: 6.0,
                top: 6.0,
                width: (W - 12) as f64,
                height: (H - 30) as f64,
            },
        )
        .map_err(plot_err)?;
        let (x0, y0) = vp.to_pixel(BOUNDS.x_min, BOUNDS.y_max);
        let (x1, y1) = vp.to_pixel(BOUNDS.x_max, BOUNDS.y_min);
        cv.stroke_rect(
            x0 as i64,
            y0 as i64,
            (x1 - x0) as i64,
            (y1 - y0) as i64,
            1,
            Rgb::GRAY,
        );
        for b in env.blocks() {
            let (bx0, by0) = vp.to_pixel(b.x_min, b.y_max);
            let (bx1, by1) = vp.to_pixel(b.x_max, b.y_min);
            cv.fill_rect(
                bx0 as i64,
                by0 as i64,
                (bx1 - bx0).ceil() as i64,
                (by1 - by0).ceil() as i64,
                Rgb(90, 90, 90),
            );
        }
        let colour = level_colour(k);
        if let Some(pose) = element.pose(0.0) {
            arm(&mut cv, &vp, pose, 1.5, colour.mix(Rgb::WHITE, 0.3), true);
        }
        let n = plan.path.len();
        let step = (n / 8).max(1);
        for (t, theta) in plan.path.iter().enumerate() {
            if t % step != 0 && t + 1 != n {
                continue;
            }
            let shade = 0.75 * (1.0 - t as f64 / (n.max(2) - 1) as f64);
            arm(
                &mut cv,
                &vp,
                *theta,
                2.0,
                colour.mix(Rgb::WHITE, shade),
                false,
            );
        }
        let (bx, by) = vp.to_pixel(0.0, 0.0);
        cv.fill_circle(bx, by, 3.0, Rgb::BLACK);
        let label = format!(
            "level {}: {} ({} exp.{})",
            k + 1,
            element.name,
            plan.search.expansions,
            if plan.search.found { "" } else { ", no path" }
        );
        cv.text(8, (H - 18) as i64, &label, 1, Rgb::BLACK);
        panels.push(cv);
    }
    if panels.is_empty() {
        return Err(DomainError::Data("figure: no elements to draw".into()));
    }
    plot::panel_grid(&panels, panels.len(), 4, Rgb::WHITE).map_err(plot_err)
}
