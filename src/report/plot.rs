//! Figures of an experiment's results, as SVG and PNG:
//!
//! - `trajectories`: like the paper's Fig. 3, for one held-out initial state, the
//!   demonstration and the greedy episodes of DQfD and DQAAS (first seed, last
//!   checkpoint) side by side, and under each model its predators' Q-values over the 13
//!   actions at the first step;
//! - `curves`: reward and DTW distance against target steps, mean ± s.e. over seeds, one
//!   line and band per method.
//!
//! Everything is recomputed from the job files, the saved networks and the (cached or
//! regenerated) demonstrations, so `dqaas plot DIR` regenerates the figures.

use crate::env::MultiAgentEnv;
use crate::learn::eval::rollouts;
use crate::learn::eval::EvalMetrics;
use crate::learn::qnet::QNet;
use crate::learn::train::input_of;
use crate::report::{by_step, groups, row_label, Stat};
use crate::runner::job::{demonstrations, target_task, JobResult};
use crate::runner::store::Store;
use anyhow::{anyhow, Context};
use plotters::coord::Shift;
use plotters::prelude::*;
use rand::SeedableRng;
use std::path::{Path, PathBuf};

/// The font every figure uses, embedded so figures look the same on every machine.
const FONT: &[u8] = include_bytes!("../../data/fonts/DejaVuSans.ttf");

pub(crate) fn register_font() {
    static ONCE: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .unwrap_or_else(|_| panic!("the embedded DejaVu Sans font is valid"));
    });
}

/// Agent colours: predator 0, predator 1, prey.
const COLOURS: [RGBColor; 3] = [
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(31, 119, 180),
];
/// Method colours in table order.
const METHOD_COLOURS: [RGBColor; 5] = [
    RGBColor(127, 127, 127),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
];

pub(crate) fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e:?}")
}

/// One panel of the trajectory figure.
struct Panel {
    title: String,
    /// Per state, every agent's position (x, y).
    states: Vec<Vec<(f64, f64)>>,
    /// Per predator, Q-values at the first step (none for the demonstration).
    q: Option<Vec<Vec<f32>>>,
}

/// Writes every figure of the results in `dir` to `dir/figures/`; `episode` picks the
/// held-out initial state of the trajectory figure. Returns the files written.
pub fn plot(dir: &Path, episode: usize) -> anyhow::Result<Vec<PathBuf>> {
    register_font();
    let store = Store {
        dir: dir.to_path_buf(),
    };
    let results: Vec<JobResult> = store
        .all()?
        .into_iter()
        .filter(|r| r.status == "ok")
        .collect();
    if results.is_empty() {
        anyhow::bail!("{}: no successful job results to plot", dir.display());
    }
    let out = dir.join("figures");
    std::fs::create_dir_all(&out)?;
    let mut files = Vec::new();
    let panels = trajectory_panels(dir, &results, episode)?;
    let curves = curve_series(&results);
    for ext in ["svg", "png"] {
        let traj = out.join(format!("trajectories.{ext}"));
        let curve = out.join(format!("curves.{ext}"));
        let (tw, th, cw, ch) = (1500, 900, 1200, 500);
        if ext == "svg" {
            draw_trajectories(
                SVGBackend::new(&traj, (tw, th)).into_drawing_area(),
                &panels,
            )?;
            draw_curves(
                SVGBackend::new(&curve, (cw, ch)).into_drawing_area(),
                &curves,
            )?;
        } else {
            draw_trajectories(
                BitMapBackend::new(&traj, (tw, th)).into_drawing_area(),
                &panels,
            )?;
            draw_curves(
                BitMapBackend::new(&curve, (cw, ch)).into_drawing_area(),
                &curves,
            )?;
        }
        files.push(traj);
        files.push(curve);
    }
    Ok(files)
}

/// The demonstration, DQfD and DQAAS panels for held-out state number `episode`.
fn trajectory_panels(
    dir: &Path,
    results: &[JobResult],
    episode: usize,
) -> anyhow::Result<Vec<Panel>> {
    let first = |method: &str| {
        results
            .iter()
            .filter(|r| r.config.method.as_str() == method && r.config.point.is_empty())
            .min_by_key(|r| r.config.seed_index)
            .ok_or_else(|| {
                anyhow!(
                    "{}: no {method} job without a sweep point to plot",
                    dir.display()
                )
            })
    };
    let dqfd = first("DQfD")?;
    let settings = &dqfd.config.settings;
    let cache = dir
        .parent()
        .unwrap_or(Path::new("."))
        .join("cache")
        .join("demos");
    let (data, demo_file) = demonstrations(settings, &cache)?;
    let tests = &data.split.target_test;
    let idx = *tests.get(episode).ok_or_else(|| {
        anyhow!(
            "--episode {episode}: there are {} held-out initial states (0..{})",
            tests.len(),
            tests.len()
        )
    })?;
    let demo = &data.episodes[idx];
    let spec = data.meta.spec;
    let row = spec.n_agents * spec.pos_dim;
    let to_states = |pos: &[f64]| -> Vec<Vec<(f64, f64)>> {
        pos.chunks_exact(row)
            .map(|s| s.chunks_exact(2).map(|p| (p[0], p[1])).collect())
            .collect()
    };
    let demo_pos: Vec<f64> = demo.positions.iter().map(|&v| f64::from(v)).collect();
    let mut panels = vec![Panel {
        title: format!("Demonstration (source, {} steps)", demo.len),
        states: to_states(&demo_pos),
        q: None,
    }];
    for job in [dqfd, first("DQAAS")?] {
        let s = &job.config.settings;
        let last = job.checkpoints.last().map_or(0, |c| c.step);
        let ckpt = dir.join("checkpoints").join(&job.config.id);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let device = burn::tensor::Device::flex();
        let d = spec.obs_dim + spec.n_actions;
        let file = ckpt.join(format!("step-{last}.bpk"));
        let template = QNet::new(&s.network, 2, d, spec.n_actions, &mut rng, &device);
        let nets = burn::module::Module::try_load_file(template, &file)
            .map_err(|e| anyhow!("{e:?}"))
            .with_context(|| format!("loading {}", file.display()))?;
        let mut task = target_task(s, &data, &demo_file)?;
        let roll = rollouts(&nets, &mut task, std::slice::from_ref(&demo.initial)).remove(0);
        let mut env = task.env.clone();
        env.reset(&demo.initial);
        let mut obs = vec![0.0f32; spec.obs_dim];
        let mut input = Vec::new();
        for k in 0..2 {
            input_of(&env, k, None, spec.n_actions, &mut obs, &mut input);
        }
        let q = nets
            .q_values(&input)
            .chunks_exact(spec.n_actions)
            .map(<[f32]>::to_vec)
            .collect();
        let dist = crate::dtw::distance(
            crate::dtw::Series::new(&roll.positions, row),
            crate::dtw::Series::new(&demo_pos, row),
            crate::dtw::Window::Full,
        );
        panels.push(Panel {
            title: format!(
                "{} (target, {} steps{}), DTW {dist:.2}",
                job.config.method.as_str(),
                roll.len,
                if roll.success { ", capture" } else { "" }
            ),
            states: to_states(&roll.positions),
            q: Some(q),
        });
    }
    Ok(panels)
}

fn draw_trajectories<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[Panel],
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let (top, bottom) = root.split_vertically(560);
    let columns = top.split_evenly((1, panels.len()));
    let bars = bottom.split_evenly((1, panels.len()));
    for ((area, bar_area), panel) in columns.iter().zip(&bars).zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 17))
            .margin(12)
            .x_label_area_size(28)
            .y_label_area_size(36)
            .build_cartesian_2d(-1.0..1.0, -1.0..1.0)
            .map_err(err)?;
        chart.configure_mesh().disable_mesh().draw().map_err(err)?;
        for (agent, colour) in COLOURS.iter().enumerate() {
            let path: Vec<(f64, f64)> = panel.states.iter().map(|s| s[agent]).collect();
            let name = ["predator 1", "predator 2", "prey"][agent];
            chart
                .draw_series(LineSeries::new(path.clone(), colour.stroke_width(2)))
                .map_err(err)?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(std::iter::once(Circle::new(path[0], 5, colour.filled())))
                .map_err(err)?;
            let end = *path.last().expect("a trajectory has a state");
            chart
                .draw_series(std::iter::once(Cross::new(end, 6, colour.stroke_width(2))))
                .map_err(err)?;
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .position(SeriesLabelPosition::LowerRight)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(err)?;
        let Some(q) = &panel.q else {
            let note = [
                "Circles: start; crosses: end.",
                "Bars: each predator's Q-values at the first step",
                "(predator 1 left, predator 2 right of each action).",
                "Action 0 accelerates towards the prey, actions 1-11",
                "turn clockwise in 30-degree steps, 12 is no acceleration.",
            ];
            for (i, line) in note.iter().enumerate() {
                bar_area
                    .draw(&Text::new(
                        *line,
                        (30, 90 + 22 * i as i32),
                        ("sans-serif", 15),
                    ))
                    .map_err(err)?;
            }
            continue;
        };
        let lo = q
            .iter()
            .flatten()
            .fold(f32::INFINITY, |a, &b| a.min(b))
            .min(0.0) as f64;
        let hi = q
            .iter()
            .flatten()
            .fold(f32::NEG_INFINITY, |a, &b| a.max(b))
            .max(0.0) as f64;
        let pad = (hi - lo).max(1e-3) * 0.1;
        let mut chart = ChartBuilder::on(bar_area)
            .caption("Q-values at the first step", ("sans-serif", 15))
            .margin(12)
            .x_label_area_size(28)
            .y_label_area_size(44)
            .build_cartesian_2d(-0.5..12.5, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(13)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .x_desc("action")
            .draw()
            .map_err(err)?;
        for (k, values) in q.iter().enumerate() {
            let colour = COLOURS[k];
            chart
                .draw_series(values.iter().enumerate().map(|(a, &v)| {
                    let x0 = a as f64 - 0.4 + 0.4 * k as f64;
                    Rectangle::new([(x0, 0.0), (x0 + 0.38, f64::from(v))], colour.filled())
                }))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Per method (in table order), per evaluation step: reward and DTW over seeds.
type Curves = Vec<(String, Vec<(usize, Stat, Option<Stat>)>)>;

fn curve_series(results: &[JobResult]) -> Curves {
    groups(results)
        .into_iter()
        .map(|((point, method), rs)| {
            let curves: Vec<&[EvalMetrics]> = rs.iter().map(|r| r.curve.as_slice()).collect();
            let series = by_step(&curves)
                .into_iter()
                .filter_map(|(step, at)| {
                    let reward = Stat::of(&at.iter().map(|c| c.reward).collect::<Vec<_>>())?;
                    let dtw = Stat::of(&at.iter().filter_map(|c| c.dtw).collect::<Vec<_>>());
                    Some((step, reward, dtw))
                })
                .collect();
            (row_label(method.as_str(), &point), series)
        })
        .collect()
}

fn draw_curves<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    curves: &Curves,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let halves = root.split_evenly((1, 2));
    let max_step = curves
        .iter()
        .flat_map(|(_, s)| s.iter().map(|p| p.0))
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    for (half, dtw) in halves.iter().zip([false, true]) {
        let value = |p: &(usize, Stat, Option<Stat>)| if dtw { p.2 } else { Some(p.1) };
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (_, s) in curves {
            for st in s.iter().filter_map(value) {
                let e = st.se.unwrap_or(0.0);
                lo = lo.min(st.mean - e);
                hi = hi.max(st.mean + e);
            }
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        let pad = (hi - lo).max(1e-3) * 0.08;
        let title = if dtw {
            "DTW distance to the demonstrations"
        } else {
            "Reward (capture rate)"
        };
        let mut chart = ChartBuilder::on(half)
            .caption(title, ("sans-serif", 18))
            .margin(14)
            .x_label_area_size(34)
            .y_label_area_size(48)
            .build_cartesian_2d(0.0..max_step, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("target steps")
            .x_label_formatter(&|x| format!("{:.0}k", x / 1e3))
            .draw()
            .map_err(err)?;
        for (i, (label, series)) in curves.iter().enumerate() {
            let colour = METHOD_COLOURS[i % METHOD_COLOURS.len()];
            let pts: Vec<(f64, Stat)> = series
                .iter()
                .filter_map(|p| value(p).map(|v| (p.0 as f64, v)))
                .collect();
            let mut band: Vec<(f64, f64)> = pts
                .iter()
                .map(|(x, s)| (*x, s.mean + s.se.unwrap_or(0.0)))
                .collect();
            band.extend(
                pts.iter()
                    .rev()
                    .map(|(x, s)| (*x, s.mean - s.se.unwrap_or(0.0))),
            );
            chart
                .draw_series(std::iter::once(Polygon::new(band, colour.mix(0.15))))
                .map_err(err)?;
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|(x, s)| (*x, s.mean)),
                    colour.stroke_width(2),
                ))
                .map_err(err)?
                .label(label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}
