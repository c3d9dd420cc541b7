//! A football demonstration on a drawn pitch in metres (the paper's Figs. 3-4, left
//! panels): attackers in blues and greens, defenders in reds and oranges (one shade per
//! player), the ball yellow, passes and the shot marked.

use super::dataset::Provenance;
use super::labels::{self, GOAL_HALF_WIDTH, HALF_WIDTH};
use super::pitch::{markings, HALF_LENGTH_M, HALF_WIDTH_M};
use crate::demo::{Dataset, Episode};
use crate::figure::{equal_aspect, err, register_font, team_colour};
use anyhow::Context;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

const BALL: RGBColor = RGBColor(230, 190, 0);
const LINES: RGBColor = RGBColor(120, 160, 120);

/// Draws episode `episode` of a football dataset to `out/football_episode_K.{svg,png}`;
/// returns the files written.
pub fn plot(data: &Dataset, episode: usize, out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let prov = Provenance::of(data)
        .with_context(|| format!("task {} is not a football task", data.meta.task))??;
    let e = data.episodes.get(episode).with_context(|| {
        format!(
            "--episode {episode}: the dataset has {} episodes",
            data.episodes.len()
        )
    })?;
    let rec = &prov.sequences[episode];
    let who = |i: usize| {
        let p = &rec.players[i];
        p.number
            .map_or(p.name.clone(), |n| format!("{} ({n})", p.name))
    };
    let title = format!(
        "match {}, {} {}: {} to {}, {} steps, ended: {}",
        rec.match_id,
        rec.clock,
        rec.team,
        who(0),
        who(1),
        e.len,
        serde_json::to_value(rec.ending)?.as_str().unwrap_or("")
    );
    register_font();
    std::fs::create_dir_all(out).with_context(|| out.display().to_string())?;
    let mut files = Vec::new();
    for ext in ["svg", "png"] {
        let path = out.join(format!("football_episode_{episode}.{ext}"));
        let size = (1100, 560);
        if ext == "svg" {
            draw(
                SVGBackend::new(&path, size).into_drawing_area(),
                data,
                episode,
                &title,
            )?;
        } else {
            draw(
                BitMapBackend::new(&path, size).into_drawing_area(),
                data,
                episode,
                &title,
            )?;
        }
        files.push(path);
    }
    Ok(files)
}

/// A pitch chart in metres.
type Pitch<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Object `i` of `w` at step `t` of positions `v`, in metres: positions are normalised
/// (x / 52.5 m, y * 0.42 / 34 m).
fn metres(v: &[f32], t: usize, i: usize, w: usize) -> (f64, f64) {
    (
        f64::from(v[(t * w + i) * 2]) * HALF_LENGTH_M,
        f64::from(v[(t * w + i) * 2 + 1]) * (HALF_WIDTH_M / HALF_WIDTH),
    )
}

/// Every player's path from a dot at its start (the passer and receiver named), then the
/// ball's.
fn draw_paths<DB: DrawingBackend>(
    chart: &mut Pitch<DB>,
    e: &Episode,
    n: usize,
    na: usize,
) -> anyhow::Result<()> {
    for i in 0..n {
        let colour = if i < na {
            team_colour(true, i)
        } else {
            team_colour(false, i - na)
        };
        let path: Vec<(f64, f64)> = (0..=e.len).map(|t| metres(&e.positions, t, i, n)).collect();
        chart
            .draw_series([PathElement::new(path.clone(), colour.stroke_width(2))])
            .map_err(err)?;
        chart
            .draw_series([Circle::new(path[0], 6, colour.filled())])
            .map_err(err)?;
        let label = match i {
            0 => "passer".to_string(),
            1 => "receiver".to_string(),
            _ => String::new(),
        };
        chart
            .draw_series([Text::new(
                label,
                (path[0].0 + 0.8, path[0].1 + 1.2),
                ("sans-serif", 14),
            )])
            .map_err(err)?;
    }
    let ball: Vec<(f64, f64)> = (0..=e.len).map(|t| metres(&e.objects, t, 0, 1)).collect();
    chart
        .draw_series([PathElement::new(ball.clone(), BALL.stroke_width(3))])
        .map_err(err)?;
    chart
        .draw_series([Circle::new(ball[0], 4, BALL.filled())])
        .map_err(err)?;
    Ok(())
}

/// Passes and shots where the labels put them: a red line towards the receiver's place
/// eight steps on (a shot: towards the goal), named.
fn draw_marked<DB: DrawingBackend>(
    chart: &mut Pitch<DB>,
    e: &Episode,
    n: usize,
    na: usize,
) -> anyhow::Result<()> {
    let marked = super::task::info(na, n - na).marked_actions;
    for t in 0..e.len {
        for i in 0..n {
            let a = e.actions[t * n + i];
            let Some(&(_, name)) = marked.iter().find(|(m, _)| *m == usize::from(a)) else {
                continue;
            };
            let p = metres(&e.positions, t, i, n);
            let to = if a == labels::SHOT {
                (HALF_LENGTH_M, 0.0)
            } else {
                metres(&e.positions, (t + 8).min(e.len), 1, n)
            };
            chart
                .draw_series([PathElement::new(vec![p, to], RED.stroke_width(2))])
                .map_err(err)?;
            chart
                .draw_series([Text::new(
                    name.to_string(),
                    (p.0 + 0.8, p.1 - 2.4),
                    ("sans-serif", 14).into_font().color(&RED),
                )])
                .map_err(err)?;
        }
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    data: &Dataset,
    k: usize,
    title: &str,
) -> anyhow::Result<()> {
    let e = &data.episodes[k];
    let n = data.meta.spec.n_agents;
    let na = e.initial[0] as usize;
    root.fill(&WHITE).map_err(err)?;
    let (w, h) = root.dim_in_pixel();
    let (xr, yr) = equal_aspect(
        (-HALF_LENGTH_M - 3.0, HALF_LENGTH_M + 3.0),
        (-HALF_WIDTH_M - 5.0, HALF_WIDTH_M + 3.0),
        (w.saturating_sub(28), h.saturating_sub(28 + 30)),
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 17))
        .margin(14)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(err)?;
    let my = HALF_WIDTH_M / HALF_WIDTH;
    chart
        .draw_series(
            markings()
                .into_iter()
                .map(|pts| PathElement::new(pts, LINES.stroke_width(2))),
        )
        .map_err(err)?;
    chart
        .draw_series([PathElement::new(
            vec![
                (HALF_LENGTH_M, -GOAL_HALF_WIDTH * my),
                (HALF_LENGTH_M, GOAL_HALF_WIDTH * my),
            ],
            BALL.stroke_width(5),
        )])
        .map_err(err)?;
    draw_paths(&mut chart, e, n, na)?;
    draw_marked(&mut chart, e, n, na)?;
    chart
        .draw_series([Text::new(
            "blues and greens: attackers (towards +x), reds and oranges: defenders, yellow: ball; dots: start; red lines: the passes and the shot; metres".to_string(),
            (-HALF_LENGTH_M, -HALF_WIDTH_M - 2.0),
            ("sans-serif", 13),
        )])
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}
