//! A football demonstration on a drawn pitch (the paper's Figs. 3-4, left panels):
//! attackers grey, defenders black, the ball yellow, passes and the shot marked.

use super::dataset::Provenance;
use super::labels::{self, GOAL_HALF_WIDTH, HALF_WIDTH};
use crate::demo::Dataset;
use crate::figure::{err, register_font};
use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

const ATTACKER: RGBColor = RGBColor(150, 150, 150);
const DEFENDER: RGBColor = RGBColor(20, 20, 20);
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
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 17))
        .margin(14)
        .build_cartesian_2d(-1.05..1.05, -0.47..0.47)
        .map_err(err)?;
    // The pitch (105 x 68 m in normalised units).
    let (mx, my) = (52.5, 34.0 / HALF_WIDTH);
    let line = |pts: Vec<(f64, f64)>| PathElement::new(pts, LINES.stroke_width(2));
    let rect = |x0: f64, x1: f64, h: f64| vec![(x0, -h), (x1, -h), (x1, h), (x0, h), (x0, -h)];
    let mut marks = vec![
        line(rect(-1.0, 1.0, HALF_WIDTH)),
        line(vec![(0.0, -HALF_WIDTH), (0.0, HALF_WIDTH)]),
        line(
            (0..=64)
                .map(|i| {
                    let a = f64::from(i) / 64.0 * std::f64::consts::TAU;
                    (9.15 / mx * a.cos(), 9.15 / my * a.sin())
                })
                .collect(),
        ),
    ];
    for s in [-1.0, 1.0] {
        marks.push(line(rect(s, s * (1.0 - 16.5 / mx), 20.16 / my)));
        marks.push(line(rect(s, s * (1.0 - 5.5 / mx), 9.16 / my)));
    }
    chart.draw_series(marks).map_err(err)?;
    chart
        .draw_series([PathElement::new(
            vec![(1.0, -GOAL_HALF_WIDTH), (1.0, GOAL_HALF_WIDTH)],
            BALL.stroke_width(5),
        )])
        .map_err(err)?;
    let at = |v: &[f32], t: usize, i: usize, w: usize| {
        (
            f64::from(v[(t * w + i) * 2]),
            f64::from(v[(t * w + i) * 2 + 1]),
        )
    };
    for i in 0..n {
        let colour = if i < na { ATTACKER } else { DEFENDER };
        let path: Vec<(f64, f64)> = (0..=e.len).map(|t| at(&e.positions, t, i, n)).collect();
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
                (path[0].0 + 0.015, path[0].1 + 0.015),
                ("sans-serif", 14),
            )])
            .map_err(err)?;
    }
    let ball: Vec<(f64, f64)> = (0..=e.len).map(|t| at(&e.objects, t, 0, 1)).collect();
    chart
        .draw_series([PathElement::new(ball.clone(), BALL.stroke_width(3))])
        .map_err(err)?;
    chart
        .draw_series([Circle::new(ball[0], 4, BALL.filled())])
        .map_err(err)?;
    // Passes and shots where the labels put them.
    for t in 0..e.len {
        for i in 0..n {
            let a = e.actions[t * n + i];
            let name = match a {
                labels::HIGH_PASS => "high pass",
                labels::SHORT_PASS => "short pass",
                labels::SHOT => "shot",
                _ => continue,
            };
            let p = at(&e.positions, t, i, n);
            let to = if a == labels::SHOT {
                (1.0, 0.0)
            } else {
                at(&e.positions, (t + 8).min(e.len), 1, n)
            };
            chart
                .draw_series([PathElement::new(vec![p, to], RED.stroke_width(2))])
                .map_err(err)?;
            chart
                .draw_series([Text::new(
                    name.to_string(),
                    (p.0 + 0.015, p.1 - 0.03),
                    ("sans-serif", 14).into_font().color(&RED),
                )])
                .map_err(err)?;
        }
    }
    chart
        .draw_series([Text::new(
            "grey: attackers (towards +x), black: defenders, yellow: ball; dots: start; red: the passes and the shot".to_string(),
            (-1.0, -0.455),
            ("sans-serif", 13),
        )])
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}
