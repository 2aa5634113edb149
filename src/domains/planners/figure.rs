//! The picture of one environment for the report (the paper's Figure 7): one panel
//! per list level, each with the square, the discs, the tree the level's predicted
//! planner grew (light) and the best path it found (bold), start and goal, and the
//! planner's name with the path's length. Each plan is re-run with the costs stage's
//! params and seed, so the picture shows exactly what the cost matrix scored.

use crate::domains::DomainError;
use crate::plot::{self, level_colour, Canvas, PixelRect, Rgb, Viewport};
use crate::table::Table;

use super::{plan, planner_name, planners_from_table, worlds_from_table, CostParams};
use crate::planning::discs2d::CASE_D_SIDE;

const W: usize = 300;
const H: usize = 330;

fn plot_err(e: plot::PlotError) -> DomainError {
    DomainError::Data(format!("figure: {e}"))
}

pub fn draw(
    p: &CostParams,
    envs: &Table,
    library: &Table,
    env_row: usize,
    elements: &[u32],
    seed: u64,
) -> Result<Canvas, DomainError> {
    let worlds = worlds_from_table(envs)?;
    let (env_id, world) = worlds
        .get(env_row)
        .ok_or_else(|| DomainError::Data(format!("figure: no environment row {env_row}")))?;
    let planners = planners_from_table(library)?;
    let mut panels = Vec::new();
    for (k, &e) in elements.iter().enumerate() {
        let (spec, calibrated) = planners
            .get(e as usize)
            .ok_or_else(|| DomainError::Data(format!("figure: no planner {e}")))?;
        let r = plan(world, spec, *calibrated, p, seed, *env_id, e, true)?;
        let mut cv = Canvas::new(W, H, Rgb::WHITE).map_err(plot_err)?;
        let vp = Viewport::fit(
            (0.0, CASE_D_SIDE),
            (0.0, CASE_D_SIDE),
            PixelRect {
                left: 6.0,
                top: 6.0,
                width: (W - 12) as f64,
                height: (H - 42) as f64,
            },
        )
        .map_err(plot_err)?;
        let (x0, y0) = vp.to_pixel(0.0, CASE_D_SIDE);
        let (x1, y1) = vp.to_pixel(CASE_D_SIDE, 0.0);
        let scale = vp.scale().0;
        for d in world.discs() {
            let (cx, cy) = vp.to_pixel(d[0], d[1]);
            cv.fill_circle(cx, cy, (d[2] * scale).max(1.0), Rgb(90, 90, 90));
        }
        // The square is the world: what lies outside it is cut away.
        let (x0i, y0i, x1i, y1i) = (x0 as i64, y0 as i64, x1.ceil() as i64, y1.ceil() as i64);
        let (w, h) = (W as i64, H as i64);
        cv.fill_rect(0, 0, w, y0i, Rgb::WHITE);
        cv.fill_rect(0, y1i, w, h - y1i, Rgb::WHITE);
        cv.fill_rect(0, 0, x0i, h, Rgb::WHITE);
        cv.fill_rect(x1i, 0, w - x1i, h, Rgb::WHITE);
        cv.stroke_rect(x0i, y0i, x1i - x0i, y1i - y0i, 1, Rgb::GRAY);
        let colour = level_colour(k);
        let light = colour.mix(Rgb::WHITE, 0.7);
        for (a, b) in &r.edges {
            let (ax, ay) = vp.to_pixel(a[0], a[1]);
            let (bx, by) = vp.to_pixel(b[0], b[1]);
            cv.line(ax, ay, bx, by, 0.6, light);
        }
        let pts: Vec<(f64, f64)> = r.path.iter().map(|s| vp.to_pixel(s[0], s[1])).collect();
        if pts.len() >= 2 {
            cv.polyline(&pts, 2.5, colour);
        }
        for s in [world.start(), world.goal()] {
            let (sx, sy) = vp.to_pixel(s[0], s[1]);
            cv.fill_circle(sx, sy, 4.0, Rgb(200, 160, 60));
        }
        let outcome = if r.solved {
            format!("length {:.0}", r.length)
        } else {
            "no path".to_string()
        };
        let label = format!("level {}: {} ({outcome})", k + 1, planner_name(spec));
        cv.text(8, (H - 30) as i64, &label, 1, Rgb::BLACK);
        panels.push(cv);
    }
    if panels.is_empty() {
        return Err(DomainError::Data("figure: no elements to draw".into()));
    }
    plot::panel_grid(&panels, panels.len(), 4, Rgb::WHITE).map_err(plot_err)
}
