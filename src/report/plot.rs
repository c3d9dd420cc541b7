//! Figures of an experiment's results, as SVG and PNG:
//!
//! - `trajectories`: like the paper's Fig. 3, for one held-out initial state, the
//!   demonstration and the greedy episodes of DQfD and DQAAS (first seed, last
//!   checkpoint) side by side, and under each model its learners' Q-values over the
//!   actions at the first step (agents, names and ground come from the task);
//! - `curves`: reward and DTW distance against target steps, mean ± s.e. over seeds, one
//!   line and band per method.
//!
//! Everything is recomputed from the job files, the saved networks and the (cached or
//! regenerated) demonstrations, so `dqaas plot DIR` regenerates the figures.

use crate::env::MultiAgentEnv;
use crate::figure::{equal_aspect, err, register_font, team_colour};
use crate::learn::acting::inputs_by_agent;
use crate::learn::eval::{rollouts, EvalMetrics};
use crate::learn::method::MethodName;
use crate::report::{by_step, groups, Stat};
use crate::runner::job::{note_on_stderr, row_label, JobResult};
use crate::runner::store::Store;
use crate::tasks::{with_task, TaskDef, TaskInfo, Visit};
use anyhow::anyhow;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Colour of agent `i`: a hue family per team (the learners', the others'), the ball
/// black.
fn agent_colour(info: &TaskInfo, i: usize) -> RGBColor {
    let learning = info.learners.contains(&i);
    let rank = (0..i)
        .filter(|j| info.learners.contains(j) == learning)
        .count();
    team_colour(learning, rank)
}

/// Pixels per character of the 15-pixel legend font (DejaVu Sans averages 0.55 em).
const LEGEND_CHAR_PX: i32 = 9;

/// Where each legend entry of `labels` goes in rows of at most `width` pixels from
/// `(20, 20)`, 22 pixels apart: `(x, y)` of its line's start.
fn legend_layout(labels: &[String], width: i32) -> Vec<(i32, i32)> {
    let (mut x, mut y) = (20, 20);
    labels
        .iter()
        .map(|label| {
            let w = 40 + LEGEND_CHAR_PX * label.chars().count() as i32;
            if x > 20 && x + w > width - 20 {
                (x, y) = (20, y + 22);
            }
            let at = (x, y);
            x += w;
            at
        })
        .collect()
}

/// Method colours in the paper's method order, the same in every figure.
const METHOD_COLOURS: [RGBColor; 6] = [
    RGBColor(127, 127, 127),
    RGBColor(140, 86, 75),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
];

/// One panel of the trajectory figure.
struct Panel {
    title: String,
    /// Per state, every agent's position (x, y), then every object's.
    states: Vec<Vec<(f64, f64)>>,
    /// Per learner, Q-values at the first step (none for the demonstration).
    q: Option<Vec<Vec<f32>>>,
    /// Per step, every agent's action (`steps x agents`), to mark the task's
    /// [`TaskInfo::marked_actions`].
    actions: Vec<usize>,
}

/// Where `panel`'s learners take the task's marked actions: `(step, agent, k)`, `k`
/// indexing [`TaskInfo::marked_actions`]. Only the learners': their actions are masked
/// to what they can do (a pass only with the ball), while the fixed agents' policies may
/// pick a marked action that does nothing.
fn action_marks(info: &TaskInfo, panel: &Panel) -> Vec<(usize, usize, usize)> {
    let n = info.agents.len();
    panel
        .actions
        .chunks_exact(n.max(1))
        .enumerate()
        .flat_map(|(t, joint)| {
            joint.iter().enumerate().filter_map(move |(i, a)| {
                if !info.learners.contains(&i) {
                    return None;
                }
                let k = info.marked_actions.iter().position(|(m, _)| m == a)?;
                Some((t, i, k))
            })
        })
        .collect()
}

/// The marker of marked action `k` ([`marker_shape`] after the circle, which marks
/// starts) and its name in the key.
fn mark_shape(k: usize) -> (Vec<(i32, i32)>, &'static str) {
    const NAMES: [&str; 5] = [
        "triangle",
        "square",
        "diamond",
        "inverted triangle",
        "hexagon",
    ];
    (marker_shape(k % 5 + 1), NAMES[k % 5])
}

/// Marked actions are drawn in this colour, apart from both teams' hues (blues and
/// greens, reds, oranges, browns and pinks).
const MARK: RGBColor = RGBColor(120, 0, 200);

/// The trajectory figure's panels and the task they show.
struct Figure {
    info: TaskInfo,
    panels: Vec<Panel>,
    /// What the models are and where they are evaluated, printed under the figure.
    caption: String,
}

/// What the trajectory figure shows.
#[derive(Clone, Debug, Default)]
pub struct PlotOptions {
    /// Which held-out initial state.
    pub episode: usize,
    /// The methods whose models are rolled out (default: DQfD and DQAAS when both ran,
    /// else the first two methods in table order).
    pub methods: Vec<String>,
    /// The sweep point, as its `key=value` labels (default: the first in table order).
    pub point: Vec<String>,
}

/// Writes every figure of the results in `dir` to `dir/figures/`; `opts` picks what the
/// trajectory figure shows. Returns the files written.
pub fn plot(dir: &Path, opts: &PlotOptions) -> anyhow::Result<Vec<PathBuf>> {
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
    let figure = trajectory_panels(dir, &results, opts)?;
    let curves = CurveFigure {
        rows: curve_series(&results),
        reward: results[0].config.settings.task.kind.info().reward,
        caption: curve_caption(&results),
    };
    for ext in ["svg", "png"] {
        let traj = out.join(format!("trajectories.{ext}"));
        let curve = out.join(format!("curves.{ext}"));
        let (tw, th, cw, ch) = (1500, 980, 1450, 540);
        if ext == "svg" {
            draw_trajectories(
                SVGBackend::new(&traj, (tw, th)).into_drawing_area(),
                &figure,
            )?;
            draw_curves(
                SVGBackend::new(&curve, (cw, ch)).into_drawing_area(),
                &curves,
            )?;
        } else {
            draw_trajectories(
                BitMapBackend::new(&traj, (tw, th)).into_drawing_area(),
                &figure,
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

/// The sweep point `wanted` (`--point`, labels in any order) among `points`, or the
/// first point when none is wanted.
fn chosen_point(
    dir: &Path,
    points: &[&Vec<String>],
    wanted: &[String],
) -> anyhow::Result<Vec<String>> {
    if wanted.is_empty() {
        return Ok(points[0].clone());
    }
    let mut want = wanted.to_vec();
    want.sort();
    points
        .iter()
        .find(|p| {
            let mut have: Vec<String> = p.to_vec();
            have.sort();
            have == want
        })
        .map(|p| p.to_vec())
        .ok_or_else(|| {
            let mut known: Vec<String> = points.iter().map(|p| p.join(",")).collect();
            known.dedup();
            anyhow!(
                "--point {}: no such sweep point in {}; the points are: {}",
                wanted.join(","),
                dir.display(),
                known.join("; ")
            )
        })
}

/// The demonstration and the chosen methods' panels (see [`PlotOptions`]).
fn trajectory_panels(
    dir: &Path,
    results: &[JobResult],
    opts: &PlotOptions,
) -> anyhow::Result<Figure> {
    let rows = groups(results);
    let points: Vec<&Vec<String>> = rows.iter().map(|((p, _), _)| p).collect();
    let point = chosen_point(dir, &points, &opts.point)?;
    let at_point: Vec<&str> = rows
        .iter()
        .filter(|((p, _), _)| *p == point)
        .map(|((_, m), _)| m.as_str())
        .collect();
    let methods: Vec<&str> = if !opts.methods.is_empty() {
        opts.methods.iter().map(String::as_str).collect()
    } else if at_point.contains(&"DQfD") && at_point.contains(&"DQAAS") {
        vec!["DQfD", "DQAAS"]
    } else {
        at_point.iter().take(2).copied().collect()
    };
    let first = |method: &str| {
        results
            .iter()
            .filter(|r| r.config.method.as_str() == method && r.config.point == point)
            .min_by_key(|r| r.config.seed_index)
            .ok_or_else(|| {
                anyhow!(
                    "--method {method}: no {method} job at the sweep point [{}] in {}; methods there: {}",
                    point.join(", "),
                    dir.display(),
                    at_point.join(", ")
                )
            })
    };
    let jobs = methods
        .iter()
        .map(|m| first(m))
        .collect::<anyhow::Result<Vec<_>>>()?;
    if let Some(j) = jobs
        .iter()
        .find(|j| matches!(j.config.method, MethodName::Cds(_)))
    {
        anyhow::bail!(
            "--method {}: trajectory figures show the DQN family's networks only; expected one of DQN, DQfD, DQfAD, DQAS, DQAAS",
            j.config.method.as_str()
        );
    }
    let cache = dir
        .parent()
        .unwrap_or(Path::new("."))
        .join("cache")
        .join("demos");
    let seeds = seed_count(results.iter().filter(|r| r.config.point == point));
    with_task(
        &jobs[0].config.settings.task,
        Panels {
            dir,
            jobs,
            episode: opts.episode,
            cache: &cache,
            seeds,
        },
    )
}

/// Rolls out the models of `jobs` in their task to draw the trajectory figure.
struct Panels<'a> {
    dir: &'a Path,
    jobs: Vec<&'a JobResult>,
    episode: usize,
    cache: &'a Path,
    /// Seeds at the figure's sweep point, for the caption.
    seeds: usize,
}

impl Visit for Panels<'_> {
    type Out = anyhow::Result<Figure>;

    fn visit<T: TaskDef>(self, task: &T) -> Self::Out {
        let settings = &self.jobs[0].config.settings;
        let (data, demo_file) =
            task.demonstrations(&settings.demos, self.cache, &mut note_on_stderr)?;
        let tests = &data.split.target_test;
        let episode = self.episode;
        let idx = *tests.get(episode).ok_or_else(|| {
            anyhow!(
                "--episode {episode}: there are {} held-out initial states (0..{})",
                tests.len(),
                tests.len()
            )
        })?;
        let demo = &data.episodes[idx];
        let spec = data.meta.spec;
        let row = (spec.n_agents + spec.n_objects) * spec.pos_dim;
        let to_states = |pos: &[f64]| -> Vec<Vec<(f64, f64)>> {
            pos.chunks_exact(row)
                .map(|s| s.chunks_exact(2).map(|p| (p[0], p[1])).collect())
                .collect()
        };
        let demo_pos = demo.trajectory(&spec);
        let mut panels = vec![Panel {
            title: format!("Demonstration (source, {} steps)", demo.len),
            states: to_states(&demo_pos),
            q: None,
            actions: demo.actions.iter().map(|&a| usize::from(a)).collect(),
        }];
        let demo_run = DemoRun {
            data: &data,
            file: &demo_file,
            episode: demo,
            positions: &demo_pos,
        };
        for job in &self.jobs {
            panels.push(self.learned_panel(task, job, &demo_run, &to_states)?);
        }
        let caption = self.caption(episode, tests.len());
        Ok(Figure {
            info: task.info(),
            panels,
            caption,
        })
    }
}

/// A trajectory's positions, a row per state, as each entity's `(x, y)` per state.
type ToStates<'a> = dyn Fn(&[f64]) -> Vec<Vec<(f64, f64)>> + 'a;

/// A demonstration a figure sets learned rollouts against.
struct DemoRun<'a> {
    data: &'a crate::demo::Dataset,
    file: &'a Path,
    episode: &'a crate::demo::Episode,
    /// Its trajectory, the rows of `to_states`' states.
    positions: &'a [f64],
}

impl Panels<'_> {
    /// The panel of `job`'s networks of its last checkpoint, played greedily in the target
    /// environment from the demonstration's initial state, with their Q-values at the first
    /// step and the DTW distance to the demonstration.
    fn learned_panel<T: TaskDef>(
        &self,
        task: &T,
        job: &JobResult,
        run: &DemoRun,
        to_states: &ToStates,
    ) -> anyhow::Result<Panel> {
        let spec = run.data.meta.spec;
        let point = &self.jobs[0].config.point;
        let row = (spec.n_agents + spec.n_objects) * spec.pos_dim;
        let s = &job.config.settings;
        let last = job.checkpoints.last().map_or(0, |c| c.step);
        let file = self
            .dir
            .join("checkpoints")
            .join(&job.config.id)
            .join(format!("step-{last}.bpk"));
        let mut target = task.target(run.data, run.file)?;
        let (k, d) = (target.learners.len(), spec.obs_dim + spec.n_actions);
        let nets = s
            .network
            .load(&file, k, d, spec.n_actions)
            .map_err(|e| anyhow!(e))?;
        let roll = rollouts(
            &nets,
            &mut target,
            std::slice::from_ref(&run.episode.initial),
            None,
        )
        .remove(0);
        let mut env = target.env.clone();
        env.reset(&run.episode.initial);
        let input = inputs_by_agent(&[&env], &[vec![None; spec.n_agents]], &target.learners);
        let q = nets
            .q_values(&input)
            .chunks_exact(spec.n_actions)
            .map(<[f32]>::to_vec)
            .collect();
        let dist = crate::dtw::distance(
            crate::dtw::Series::new(&roll.positions, row),
            crate::dtw::Series::new(run.positions, row),
            crate::dtw::Window::Full,
        );
        Ok(Panel {
            title: format!(
                "{}{} (target, {} steps{}), DTW {dist:.2}",
                job.config.method.as_str(),
                if point.is_empty() {
                    String::new()
                } else {
                    format!(" [{}]", point.join(", "))
                },
                roll.len,
                if roll.success {
                    format!(", {}", task.info().success)
                } else {
                    String::new()
                }
            ),
            states: to_states(&roll.positions),
            q: Some(q),
            actions: roll.actions,
        })
    }

    /// The figure's caption: the held-out state `episode` of `n_tests`, and the seed
    /// indices and checkpoints of the models (each value once: they usually share them).
    fn caption(&self, episode: usize, n_tests: usize) -> String {
        // The models usually share their seed index and checkpoint: say each value once.
        let distinct = |values: Vec<usize>| {
            let set: std::collections::BTreeSet<usize> = values.into_iter().collect();
            set.iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        };
        let seeds = distinct(
            self.jobs
                .iter()
                .map(|j| j.config.seed_index as usize)
                .collect(),
        );
        let steps = distinct(
            self.jobs
                .iter()
                .map(|j| j.checkpoints.last().map_or(0, |c| c.step))
                .collect(),
        );
        format!(
            "Held-out initial state {episode} of {} (--episode). Models: the jobs of seed index {seeds} \
             (of {} seeds), networks of the last checkpoint (target step {steps}), played greedily in \
             the target environment.",
            n_tests,
            self.seeds,
        )
    }
}

/// `text` broken into lines of at most `width` characters at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match lines.last_mut() {
            Some(line) if line.len() + 1 + word.len() <= width => {
                line.push(' ');
                line.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

/// A legend outside the data: one short line and its label per entry, placed by
/// [`legend_layout`].
fn legend_rows<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, RGBColor)],
    at: &[(i32, i32)],
) -> anyhow::Result<()> {
    for ((label, colour), &(x, y)) in entries.iter().zip(at) {
        area.draw(&PathElement::new(
            vec![(x, y), (x + 22, y)],
            colour.stroke_width(3),
        ))
        .map_err(err)?;
        area.draw(&Text::new(
            label.as_str(),
            (x + 28, y - 8),
            ("sans-serif", 15),
        ))
        .map_err(err)?;
    }
    Ok(())
}

/// The caption under a figure, wrapped to its width.
fn caption<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, text: &str) -> anyhow::Result<()> {
    let width = area.dim_in_pixel().0 as usize / 8;
    for (i, line) in wrap(text, width).iter().enumerate() {
        area.draw(&Text::new(
            line.as_str(),
            (20, 8 + 20 * i as i32),
            ("sans-serif", 15),
        ))
        .map_err(err)?;
    }
    Ok(())
}

fn draw_trajectories<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    figure: &Figure,
) -> anyhow::Result<()> {
    let (info, panels) = (&figure.info, &figure.panels);
    root.fill(&WHITE).map_err(err)?;
    let n_entities = panels
        .first()
        .and_then(|p| p.states.first())
        .map_or(0, Vec::len);
    let entries: Vec<(String, RGBColor)> = (0..n_entities).map(|e| entity(info, e)).collect();
    let rest = trajectory_legend(&root, info, &entries)?;
    let (body, foot) = rest.split_vertically(rest.dim_in_pixel().1 - 50);
    let (top, bottom) = body.split_vertically(body.dim_in_pixel().1 * 62 / 100);
    let columns = top.split_evenly((1, panels.len()));
    let bars = bottom.split_evenly((1, panels.len()));
    for ((area, bar_area), panel) in columns.iter().zip(&bars).zip(panels) {
        draw_paths(area, info, panel, n_entities)?;
        match &panel.q {
            Some(q) => draw_q_bars(bar_area, info, q)?,
            None => draw_q_note(bar_area, info)?,
        }
    }
    caption(&foot, &figure.caption)?;
    root.present().map_err(err)?;
    Ok(())
}

/// The name and colour of entity `i` of a state: an agent, or the ball after them.
fn entity(info: &TaskInfo, i: usize) -> (String, RGBColor) {
    match info.agents.get(i) {
        Some(name) => (name.to_string(), agent_colour(info, i)),
        None => ("ball".to_string(), BLACK),
    }
}

/// One legend for every panel, above them (the agents are the same in each), wrapped to
/// the width, the marker key on lines of its own; returns the area below it.
fn trajectory_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    info: &TaskInfo,
    entries: &[(String, RGBColor)],
) -> anyhow::Result<DrawingArea<DB, Shift>> {
    let labels: Vec<String> = entries.iter().map(|e| e.0.clone()).collect();
    let width = root.dim_in_pixel().0 as i32;
    let layout = legend_layout(&labels, width);
    let mut key = "circle: start, cross: end".to_string();
    for (k, (_, name)) in info.marked_actions.iter().enumerate() {
        key.push_str(&format!(", violet {}: {name}", mark_shape(k).1));
    }
    let key = wrap(&key, ((width - 40) / LEGEND_CHAR_PX).max(20) as usize);
    let key_y = layout.last().map_or(20, |p| p.1) + 22;
    let (head, rest) = root.split_vertically(key_y + 14 + 22 * (key.len() as i32 - 1).max(0));
    legend_rows(&head, entries, &layout)?;
    for (i, line) in key.iter().enumerate() {
        head.draw(&Text::new(
            line.as_str(),
            (20, key_y - 8 + 22 * i as i32),
            ("sans-serif", 15),
        ))
        .map_err(err)?;
    }
    Ok(rest)
}

/// One panel's ground, every entity's path (a circle at its start, a cross at its end)
/// and the learners' marked actions.
fn draw_paths<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    info: &TaskInfo,
    panel: &Panel,
    n_entities: usize,
) -> anyhow::Result<()> {
    let [sx, sy] = info.scale;
    let [xs, ys] = info.bounds;
    let scaled = |p: (f64, f64)| (p.0 * sx, p.1 * sy);
    // The plotting area inside the caption, margins and label areas.
    let (w, h) = area.dim_in_pixel();
    let plot_px = (w.saturating_sub(56 + 24), h.saturating_sub(40 + 30 + 24));
    let (xr, yr) = equal_aspect((xs.0 * sx, xs.1 * sx), (ys.0 * sy, ys.1 * sy), plot_px);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(format!("x ({})", info.length_unit))
        .y_desc(format!("y ({})", info.length_unit))
        .axis_desc_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    let ground = RGBColor(170, 170, 170);
    chart
        .draw_series(
            info.markings
                .iter()
                .map(|line| PathElement::new(line.clone(), ground.stroke_width(1))),
        )
        .map_err(err)?;
    for e in 0..n_entities {
        let colour = entity(info, e).1;
        let path: Vec<(f64, f64)> = panel.states.iter().map(|s| scaled(s[e])).collect();
        chart
            .draw_series(LineSeries::new(path.clone(), colour.stroke_width(2)))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Circle::new(path[0], 5, colour.filled())))
            .map_err(err)?;
        let end = *path.last().expect("a trajectory has a state");
        chart
            .draw_series(std::iter::once(Cross::new(end, 6, colour.stroke_width(2))))
            .map_err(err)?;
    }
    chart
        .draw_series(action_marks(info, panel).into_iter().map(|(t, i, k)| {
            EmptyElement::at(scaled(panel.states[t][i]))
                + Polygon::new(mark_shape(k).0, MARK.filled())
        }))
        .map_err(err)?;
    Ok(())
}

/// Where a panel has no Q-values (a demonstration): what the bars under the others show.
fn draw_q_note<DB: DrawingBackend>(
    bar_area: &DrawingArea<DB, Shift>,
    info: &TaskInfo,
) -> anyhow::Result<()> {
    let learners: Vec<&str> = info.learners.iter().map(|&i| info.agents[i]).collect();
    let width = (bar_area.dim_in_pixel().0 as usize / 8)
        .saturating_sub(6)
        .max(20);
    let text = format!(
        "Bars: each learner's Q-values at the first step ({}, left to right at each \
         action). {}",
        learners.join(", "),
        info.actions
    );
    let note = wrap(&text, width);
    for (i, line) in note.iter().enumerate() {
        bar_area
            .draw(&Text::new(
                line.as_str(),
                (30, 90 + 22 * i as i32),
                ("sans-serif", 15),
            ))
            .map_err(err)?;
    }
    Ok(())
}

/// Each learner's Q-values `q` at a panel's first step, as bars side by side per action.
fn draw_q_bars<DB: DrawingBackend>(
    bar_area: &DrawingArea<DB, Shift>,
    info: &TaskInfo,
    q: &[Vec<f32>],
) -> anyhow::Result<()> {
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
    let n_actions = q.first().map_or(1, Vec::len);
    let mut chart = ChartBuilder::on(bar_area)
        .caption("Q-values at the first step", ("sans-serif", 15))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5..(n_actions as f64 - 0.5), (lo - pad)..(hi + pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n_actions)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .x_desc("action")
        .y_desc("Q-value")
        .axis_desc_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    let width = 0.8 / q.len() as f64;
    for (k, values) in q.iter().enumerate() {
        let colour = agent_colour(info, info.learners[k]);
        chart
            .draw_series(values.iter().enumerate().map(|(a, &v)| {
                let x0 = a as f64 - 0.4 + width * k as f64;
                Rectangle::new(
                    [(x0, 0.0), (x0 + width * 0.95, f64::from(v))],
                    colour.filled(),
                )
            }))
            .map_err(err)?;
    }
    Ok(())
}

/// The marker of the `i`-th curve, as pixel offsets of a filled polygon: circle,
/// triangle, square, diamond, inverted triangle, hexagon, in turn.
fn marker_shape(i: usize) -> Vec<(i32, i32)> {
    let polygon = |n: usize, r: f64, turn: f64| -> Vec<(i32, i32)> {
        (0..n)
            .map(|k| {
                let a = turn + k as f64 / n as f64 * std::f64::consts::TAU;
                ((r * a.sin()).round() as i32, (-r * a.cos()).round() as i32)
            })
            .collect()
    };
    match i % 6 {
        0 => polygon(12, 4.5, 0.0),
        1 => polygon(3, 6.0, 0.0),
        2 => polygon(4, 6.0, std::f64::consts::FRAC_PI_4),
        3 => polygon(4, 6.0, 0.0),
        4 => polygon(3, 6.0, std::f64::consts::PI),
        _ => polygon(6, 5.5, 0.0),
    }
}

/// A target-step tick: in thousands when the axis is long enough that they are whole.
fn step_label(x: f64, max_step: f64) -> String {
    if max_step >= 20_000.0 {
        format!("{:.0}k", x / 1e3)
    } else {
        format!("{x:.0}")
    }
}

/// How many distinct seed indices the results have.
fn seed_count<'a>(results: impl Iterator<Item = &'a JobResult>) -> usize {
    results
        .map(|r| r.config.seed_index)
        .collect::<std::collections::BTreeSet<_>>()
        .len()
}

/// What the learning curves average, printed under them.
fn curve_caption(results: &[JobResult]) -> String {
    let episodes: std::collections::BTreeSet<usize> = results
        .iter()
        .flat_map(|r| r.curve.iter().map(|c| c.episodes))
        .collect();
    let episodes: Vec<String> = episodes.iter().map(usize::to_string).collect();
    let last = results
        .iter()
        .filter_map(|r| r.checkpoints.last().map(|c| c.step))
        .max()
        .unwrap_or(0);
    format!(
        "Mean ± standard error over {} seeds of greedy evaluations on {} held-out initial states \
         (step 0: after pre-training); the table's checkpoint is at target step {last}.",
        seed_count(results.iter()),
        episodes.join(" or ")
    )
}

/// Per table row (method and sweep point, in table order): its label, its method, and per
/// evaluation step reward and DTW over seeds.
type Curves = Vec<(String, MethodName, Vec<(usize, Stat, Option<Stat>)>)>;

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
            (row_label(method.as_str(), &point), method, series)
        })
        .collect()
}

/// The learning-curve figure: its rows, what the reward counts, and its caption.
struct CurveFigure {
    rows: Curves,
    reward: &'static str,
    caption: String,
}

fn draw_curves<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    figure: &CurveFigure,
) -> anyhow::Result<()> {
    let curves = &figure.rows;
    root.fill(&WHITE).map_err(err)?;
    let (body, foot) = root.split_vertically(root.dim_in_pixel().1 - 50);
    let (plots, side) = body.split_horizontally(body.dim_in_pixel().0 - 250);
    let halves = plots.split_evenly((1, 2));
    let colours = curve_colours(curves);
    for (half, dtw) in halves.iter().zip([false, true]) {
        draw_curve_panel(half, figure, &colours, dtw)?;
    }
    // One legend for both panels, beside them, so that it covers no data.
    for (i, ((label, _, _), &colour)) in curves.iter().zip(&colours).enumerate() {
        let y = 60 + 24 * i as i32;
        side.draw(&PathElement::new(
            vec![(8, y), (30, y)],
            colour.stroke_width(3),
        ))
        .map_err(err)?;
        side.draw(&(EmptyElement::at((19, y)) + Polygon::new(marker_shape(i), colour.filled())))
            .map_err(err)?;
        side.draw(&Text::new(label.as_str(), (36, y - 8), ("sans-serif", 14)))
            .map_err(err)?;
    }
    caption(&foot, &figure.caption)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Each curve's colour: its method's (a method's place in its family: CDS+AAS is coloured
/// as DQAAS), the sweep points of one method in lighter shades of it.
fn curve_colours(curves: &Curves) -> Vec<RGBColor> {
    let mut seen = std::collections::BTreeMap::<MethodName, usize>::new();
    curves
        .iter()
        .map(|(_, method, _)| {
            let shade = seen.entry(*method).or_insert(0);
            let base = METHOD_COLOURS[MethodName::ALL
                .iter()
                .position(|m| m == method)
                .unwrap_or(0)
                % METHOD_COLOURS.len()];
            let f = 0.55 * (1.0 - 0.6f64.powi(*shade as i32));
            *shade += 1;
            let lighten = |c: u8| (f64::from(c) + (255.0 - f64::from(c)) * f).round() as u8;
            RGBColor(lighten(base.0), lighten(base.1), lighten(base.2))
        })
        .collect()
}

/// Curve `i` (its marker the `i`-th, every other one dashed): the mean at each
/// checkpoint `pts` with a band of one spread either side.
fn draw_curve<DB: DrawingBackend>(
    chart: &mut ChartContext<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    i: usize,
    pts: &[(f64, Stat)],
    colour: RGBColor,
) -> anyhow::Result<()> {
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
    let line: Vec<(f64, f64)> = pts.iter().map(|(x, s)| (*x, s.mean)).collect();
    // Every other method dashed and each with its own marker, so that methods
    // with the same numbers (DQfD and DQfAD after pre-training) stay visible.
    if i % 2 == 1 {
        chart
            .draw_series(DashedLineSeries::new(
                line.clone(),
                8,
                5,
                colour.stroke_width(2),
            ))
            .map_err(err)?;
    } else {
        chart
            .draw_series(LineSeries::new(line.clone(), colour.stroke_width(2)))
            .map_err(err)?;
    }
    chart
        .draw_series(
            line.iter()
                .map(|&p| EmptyElement::at(p) + Polygon::new(marker_shape(i), colour.filled())),
        )
        .map_err(err)?;
    Ok(())
}

/// One panel of the curves: reward, or with `dtw` the DTW distance, against target
/// steps, each curve with a band of its spread.
fn draw_curve_panel<DB: DrawingBackend>(
    half: &DrawingArea<DB, Shift>,
    figure: &CurveFigure,
    colours: &[RGBColor],
    dtw: bool,
) -> anyhow::Result<()> {
    let curves = &figure.rows;
    let max_step = curves
        .iter()
        .flat_map(|(_, _, s)| s.iter().map(|p| p.0))
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let value = |p: &(usize, Stat, Option<Stat>)| if dtw { p.2 } else { Some(p.1) };
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, _, s) in curves {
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
    let (title, y_desc) = if dtw {
        (
            "DTW distance to the demonstrations".to_string(),
            "DTW distance".to_string(),
        )
    } else {
        (
            format!("Reward ({})", figure.reward),
            format!("reward ({})", figure.reward),
        )
    };
    let mut chart = ChartBuilder::on(half)
        .caption(&title, ("sans-serif", 18))
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..max_step, (lo - pad)..(hi + pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("target steps")
        .y_desc(y_desc)
        .axis_desc_style(("sans-serif", 14))
        .x_label_formatter(&|x| step_label(*x, max_step))
        .draw()
        .map_err(err)?;
    for (i, ((_, _, series), &colour)) in curves.iter().zip(colours).enumerate() {
        let pts: Vec<(f64, Stat)> = series
            .iter()
            .filter_map(|p| value(p).map(|v| (p.0 as f64, v)))
            .collect();
        draw_curve(&mut chart, i, &pts, colour)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_and_shots_are_marked_where_they_are_taken() {
        let info = crate::tasks::football::task::info(2, 1);
        // Two steps of three agents: the passer passes short, then the receiver shoots;
        // the defender's "high pass" does nothing and is not marked.
        let panel = Panel {
            title: String::new(),
            states: vec![vec![(0.0, 0.0); 4]; 3],
            q: None,
            actions: vec![10, 3, 9, 8, 11, 8],
        };
        let marks = action_marks(&info, &panel);
        let named: Vec<(usize, usize, &str)> = marks
            .iter()
            .map(|&(t, i, k)| (t, i, info.marked_actions[k].1))
            .collect();
        assert_eq!(named, [(0, 0, "short pass"), (1, 1, "shot")]);
        assert!(action_marks(&crate::tasks::chase::info(), &panel).is_empty());
    }
}
