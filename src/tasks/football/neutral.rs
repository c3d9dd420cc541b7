//! Reader of provider-neutral match folders (`docs/tracking_format.md`, written from any
//! provider kloppy reads by `tools/kloppy_export`): `meta.json` (teams, players, pitch,
//! frame rate, each period's attack direction) and `frames.csv.gz` (one row per frame:
//! period, time, ball, possession, every player's position).
//!
//! The result is the same [`Match`] the SkillCorner reader gives: 10 Hz frames (other
//! rates are resampled to the nearest source frame of every 0.1 s step, within a period),
//! positions in metres with the origin at the centre spot and y up, the possessing team
//! as the data gives it or, when the data gives none at all, inferred by the holder rule
//! (the team of the nearest player within [`Rules::holder_radius_m`] of the ball). Every
//! error names the file, the row (and its frame) and the column.

use super::sequences::Rules;
use super::tracking::{Detection, Frame, Match, MatchInfo, Object, Player, Side, TrackingError};
use serde::Deserialize;
use std::collections::HashMap;
use std::path::Path;

/// The metadata file of an exported match folder.
pub const META_FILE: &str = "meta.json";
/// Its frames.
pub const FRAMES_FILE: &str = "frames.csv.gz";
/// The format this reader reads.
const FORMAT: (&str, u32) = ("dqaas-tracking", 1);
/// The environment's frame rate.
const FPS: f64 = 10.0;
/// The columns before the players'.
const FIXED: [&str; 9] = [
    "period",
    "time",
    "frame",
    "ball_state",
    "ball_x",
    "ball_y",
    "ball_z",
    "ball_owner_team",
    "ball_owner_player",
];
/// The ball's id (no player has it).
const BALL: u32 = u32::MAX;

#[derive(Deserialize)]
struct Meta {
    format: String,
    version: u32,
    game_id: Option<String>,
    date: Option<String>,
    pitch_length_m: f64,
    pitch_width_m: f64,
    frame_rate_hz: f64,
    teams: Vec<MetaTeam>,
    players: Vec<MetaPlayer>,
    periods: Vec<MetaPeriod>,
}

#[derive(Deserialize)]
struct MetaTeam {
    id: String,
    name: String,
    side: Side,
}

#[derive(Deserialize)]
struct MetaPlayer {
    id: String,
    team_id: String,
    jersey: Option<u32>,
    name: Option<String>,
    position: Option<String>,
    is_goalkeeper: bool,
}

#[derive(Deserialize)]
struct MetaPeriod {
    id: u8,
    home_attacks: Option<String>,
    away_attacks: Option<String>,
}

/// Reads the exported match folder `dir`.
pub fn read_match(dir: &Path) -> Result<Match, TrackingError> {
    let meta_file = dir.join(META_FILE);
    let (info, ids, teams, fps) = read_meta(&meta_file)?;
    let frames_file = dir.join(FRAMES_FILE);
    let (rows, frame_ids) = read_rows(&frames_file, &info, &ids, &teams)?;
    let mut frames = if (fps - FPS).abs() < 1e-9 {
        numbered(rows, &frame_ids)
    } else {
        resample(rows)
    };
    if frames.iter().all(|f| f.team.is_none()) {
        infer_possession(&mut frames, Rules::default().holder_radius_m);
    }
    Ok(Match {
        dir: dir.to_path_buf(),
        info,
        frames,
    })
}

fn meta_error(file: &Path, key: &str, message: String) -> TrackingError {
    TrackingError {
        key: Some(key.into()),
        ..TrackingError::file(file, message)
    }
}

fn parse_meta(file: &Path) -> Result<Meta, TrackingError> {
    let text =
        std::fs::read_to_string(file).map_err(|e| TrackingError::file(file, e.to_string()))?;
    let meta: Meta = serde_json::from_str(&text).map_err(|e| {
        TrackingError::file(
            file,
            format!("{e}; expected the metadata of an exported match (docs/tracking_format.md)"),
        )
    })?;
    if (meta.format.as_str(), meta.version) != FORMAT {
        return Err(meta_error(
            file,
            "format",
            format!(
                "{} version {}; this dqaas reads {} version {}",
                meta.format, meta.version, FORMAT.0, FORMAT.1
            ),
        ));
    }
    Ok(meta)
}

/// What `meta.json` gives: the match info, the players' numeric ids by their string ids,
/// the teams' sides by their ids, and the frame rate.
type MetaParts = (MatchInfo, HashMap<String, u32>, HashMap<String, Side>, f64);

/// The players of a meta file, with each one's id in the frames (numeric ids, as
/// SkillCorner's, kept; others numbered in order) by the file's id.
fn meta_players(
    file: &Path,
    players_in: &[MetaPlayer],
    teams: &HashMap<String, Side>,
) -> Result<(Vec<Player>, HashMap<String, u32>), TrackingError> {
    // Numeric ids are kept (SkillCorner's, say); others are numbered in order.
    let numeric = players_in
        .iter()
        .all(|p| p.id.parse::<u32>().is_ok_and(|i| i != BALL));
    let mut ids = HashMap::new();
    let mut players = Vec::new();
    for (i, p) in players_in.iter().enumerate() {
        let id = if numeric {
            p.id.parse().expect("checked")
        } else {
            i as u32 + 1
        };
        let Some(&side) = teams.get(&p.team_id) else {
            return Err(meta_error(
                file,
                &format!("players[{i}].team_id"),
                format!("{:?} is not one of the teams' ids", p.team_id),
            ));
        };
        if ids.insert(p.id.clone(), id).is_some() {
            return Err(meta_error(
                file,
                &format!("players[{i}].id"),
                format!("{:?} is listed twice", p.id),
            ));
        }
        let role = if p.is_goalkeeper {
            "GK".to_string()
        } else {
            p.position.clone().unwrap_or_default()
        };
        players.push(Player {
            id,
            side,
            number: p.jersey,
            role,
            name: p.name.clone().unwrap_or_default(),
        });
    }
    Ok((players, ids))
}

/// Each period's attack direction of the home team into `info.attack`, from the meta
/// file's `home_attacks` or `away_attacks`.
fn stated_attack(
    file: &Path,
    periods: &[MetaPeriod],
    info: &mut MatchInfo,
) -> Result<(), TrackingError> {
    for (i, p) in periods.iter().enumerate() {
        let sign = |s: &Option<String>, key: &str| -> Result<Option<f64>, TrackingError> {
            match s.as_deref() {
                None => Ok(None),
                Some("+x") => Ok(Some(1.0)),
                Some("-x") => Ok(Some(-1.0)),
                Some(other) => Err(meta_error(
                    file,
                    &format!("periods[{i}].{key}"),
                    format!("{other:?}; expected \"+x\" or \"-x\""),
                )),
            }
        };
        match (
            sign(&p.home_attacks, "home_attacks")?,
            sign(&p.away_attacks, "away_attacks")?,
        ) {
            (Some(h), Some(a)) if h == a => {
                return Err(meta_error(
                    file,
                    &format!("periods[{i}]"),
                    "both teams attack the same way; expected opposite directions".into(),
                ))
            }
            (Some(h), _) => {
                info.attack.insert(p.id, h);
            }
            (None, Some(a)) => {
                info.attack.insert(p.id, -a);
            }
            (None, None) => {}
        }
    }
    Ok(())
}

/// Reads `meta.json` ([`MetaParts`]).
fn read_meta(file: &Path) -> Result<MetaParts, TrackingError> {
    let meta = parse_meta(file)?;
    let fps = meta.frame_rate_hz;
    if !(fps.is_finite() && fps >= FPS) {
        return Err(meta_error(
            file,
            "frame_rate_hz",
            format!("{fps}; expected a frame rate of at least {FPS} Hz"),
        ));
    }
    let teams: HashMap<String, Side> = meta.teams.iter().map(|t| (t.id.clone(), t.side)).collect();
    let name = |side| {
        meta.teams
            .iter()
            .find(|t| t.side == side)
            .map(|t| t.name.clone())
    };
    let (Some(home), Some(away)) = (name(Side::Home), name(Side::Away)) else {
        return Err(meta_error(
            file,
            "teams",
            "expected a home and an away team".into(),
        ));
    };
    let (players, ids) = meta_players(file, &meta.players, &teams)?;
    let game = meta
        .game_id
        .as_deref()
        .and_then(|g| g.parse().ok())
        .unwrap_or(0);
    let mut info = MatchInfo::new(
        game,
        meta.date.clone().unwrap_or_default(),
        (home, away),
        (meta.pitch_length_m, meta.pitch_width_m),
        BALL,
        players,
    );
    stated_attack(file, &meta.periods, &mut info)?;
    Ok((info, ids, teams, fps))
}

/// An error at data row `row` (1-based, the header is row 0) of `file`.
fn row_error(
    file: &Path,
    row: usize,
    frame: Option<i64>,
    column: &str,
    message: String,
) -> TrackingError {
    TrackingError {
        frame,
        record: Some(row),
        key: Some(column.into()),
        ..TrackingError::file(file, message)
    }
}

/// Every row of `frames.csv.gz` as a frame at the file's own rate (numbered later), with
/// the provider's frame ids.
fn read_rows(
    file: &Path,
    info: &MatchInfo,
    ids: &HashMap<String, u32>,
    teams: &HashMap<String, Side>,
) -> Result<(Vec<Frame>, Vec<i64>), TrackingError> {
    let open = std::fs::File::open(file).map_err(|e| TrackingError::file(file, e.to_string()))?;
    let mut csv = csv::ReaderBuilder::new().from_reader(flate2::read::GzDecoder::new(open));
    let header = csv
        .headers()
        .map_err(|e| TrackingError::file(file, format!("header: {e}")))?
        .clone();
    let cols = Columns::of(file, &header, info, ids)?;
    let mut frames: Vec<Frame> = Vec::new();
    let mut frame_ids: Vec<i64> = Vec::new();
    for (r, record) in csv.records().enumerate() {
        let row = r + 1;
        let rec = record.map_err(|e| row_error(file, row, None, "-", e.to_string()))?;
        let field = |k: usize| rec.get(cols.fixed[k]).unwrap_or("").trim();
        let frame_no: i64 = field(2).parse().map_err(|_| {
            row_error(
                file,
                row,
                None,
                "frame",
                format!("{:?}; expected a whole number", field(2)),
            )
        })?;
        let at = Row {
            file,
            row,
            frame: frame_no,
        };
        let period: u8 = field(0)
            .parse()
            .map_err(|_| at.err("period", format!("{:?}; expected a period id", field(0))))?;
        let time = at
            .number("time", field(1))?
            .ok_or_else(|| at.err("time", "empty; expected seconds".into()))?;
        let clock = time + period_offset(period);
        if let Some(prev) = frames.last() {
            let same = prev.period == Some(period);
            if (same && clock < prev.time.unwrap_or(0.0)) || prev.period > Some(period) {
                return Err(at.err("time", format!("{time} s in period {period} comes after a later frame; expected rows ordered by period, then time")));
            }
        }
        let detections = cols.detections(&at, &rec, &header)?;
        let (team, holder) = at.owner(field(7), field(8), teams, ids)?;
        let same_period = frames.last().is_some_and(|f| f.period == Some(period));
        if same_period && frame_ids.last().is_some_and(|&prev| prev >= frame_no) {
            return Err(at.err("frame", format!("{frame_no} does not follow the previous row's frame; expected increasing frame ids")));
        }
        frame_ids.push(frame_no);
        frames.push(Frame {
            frame: 0,
            period: Some(period),
            time: Some(clock),
            holder,
            team,
            detections,
        });
    }
    Ok((frames, frame_ids))
}

/// A row of a frames file, for its errors.
struct Row<'a> {
    file: &'a Path,
    row: usize,
    frame: i64,
}

impl Row<'_> {
    fn err(&self, column: &str, message: String) -> TrackingError {
        row_error(self.file, self.row, Some(self.frame), column, message)
    }

    /// The ball owner's team and player from the row's `ball_owner_team` and
    /// `ball_owner_player` cells (each empty when nobody holds the ball).
    fn owner(
        &self,
        team: &str,
        player: &str,
        teams: &HashMap<String, Side>,
        ids: &HashMap<String, u32>,
    ) -> Result<(Option<Side>, Option<u32>), TrackingError> {
        let team = match team {
            "" => None,
            t => Some(*teams.get(t).ok_or_else(|| {
                self.err(
                    "ball_owner_team",
                    format!("{t:?} is not one of the teams' ids"),
                )
            })?),
        };
        let holder = match player {
            "" => None,
            p => Some(*ids.get(p).ok_or_else(|| {
                self.err(
                    "ball_owner_player",
                    format!("{p:?} is not in {META_FILE}'s players"),
                )
            })?),
        };
        Ok((team, holder))
    }

    /// A finite number, or `None` for an empty field.
    fn number(&self, column: &str, text: &str) -> Result<Option<f64>, TrackingError> {
        if text.is_empty() {
            return Ok(None);
        }
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            _ => Err(self.err(
                column,
                format!("{text:?}; expected a finite number or an empty field"),
            )),
        }
    }
}

/// Where a frames file's columns are: the fixed ones ([`FIXED`]) and each player's
/// `<id>_x`, `<id>_y`, with the player's id and side.
struct Columns {
    fixed: [usize; FIXED.len()],
    players: Vec<(usize, usize, u32, Side)>,
}

impl Columns {
    fn of(
        file: &Path,
        header: &csv::StringRecord,
        info: &MatchInfo,
        ids: &HashMap<String, u32>,
    ) -> Result<Self, TrackingError> {
        let col = |name: &str| header.iter().position(|h| h == name);
        let mut fixed = [0usize; FIXED.len()];
        for (k, name) in FIXED.iter().enumerate() {
            fixed[k] =
                col(name).ok_or_else(|| row_error(file, 0, None, name, "missing column".into()))?;
        }
        let mut players = Vec::new();
        for h in header.iter().skip(FIXED.len()) {
            let Some(id) = h.strip_suffix("_x") else {
                continue;
            };
            let Some(&pid) = ids.get(id) else {
                return Err(row_error(
                    file,
                    0,
                    None,
                    h,
                    format!("player {id:?} is not in {META_FILE}'s players"),
                ));
            };
            let y = col(&format!("{id}_y")).ok_or_else(|| {
                row_error(file, 0, None, &format!("{id}_y"), "missing column".into())
            })?;
            let side = info.player(pid).expect("every id is a player").side;
            players.push((col(h).expect("found"), y, pid, side));
        }
        Ok(Self { fixed, players })
    }

    /// The ball (when both its coordinates are given) and every player with coordinates
    /// in the record `rec`.
    fn detections(
        &self,
        at: &Row,
        rec: &csv::StringRecord,
        header: &csv::StringRecord,
    ) -> Result<Vec<Detection>, TrackingError> {
        let field = |k: usize| rec.get(self.fixed[k]).unwrap_or("").trim();
        let mut detections = Vec::with_capacity(self.players.len() + 1);
        if let (Some(x), Some(y)) = (
            at.number("ball_x", field(4))?,
            at.number("ball_y", field(5))?,
        ) {
            detections.push(Detection {
                object: Object::Ball,
                x,
                y,
                z: at.number("ball_z", field(6))?,
            });
        }
        for &(cx, cy, id, side) in &self.players {
            let (hx, hy) = (&header[cx], &header[cy]);
            let x = at.number(hx, rec.get(cx).unwrap_or("").trim())?;
            let y = at.number(hy, rec.get(cy).unwrap_or("").trim())?;
            match (x, y) {
                (Some(x), Some(y)) => detections.push(Detection {
                    object: Object::Player { id, side },
                    x,
                    y,
                    z: None,
                }),
                (None, None) => {}
                _ => {
                    return Err(at.err(
                        hx,
                        "one coordinate without the other; expected both or neither".into(),
                    ))
                }
            }
        }
        Ok(detections)
    }
}

/// 10 Hz `frames` numbered by the provider's `ids` when these count tenths of a second
/// (SkillCorner's do: consecutive frames are consecutive numbers), else by time: the
/// sequences read two frames as consecutive when their numbers are.
fn numbered(mut frames: Vec<Frame>, ids: &[i64]) -> Vec<Frame> {
    let tenths = |f: &Frame| (f.time.unwrap_or(0.0) * FPS).round() as i64;
    let counts_tenths = ids.iter().all(|&i| u32::try_from(i).is_ok())
        && frames.windows(2).zip(ids.windows(2)).all(|(f, i)| {
            f[0].period != f[1].period || i[1] - i[0] == tenths(&f[1]) - tenths(&f[0])
        });
    for (f, &id) in frames.iter_mut().zip(ids) {
        f.frame = if counts_tenths {
            id as u32
        } else {
            let p = f.period.unwrap_or(0);
            let own = (f.time.unwrap_or(0.0) - period_offset(p)) * FPS;
            u32::from(p) * 1_000_000 + own.round() as u32
        };
    }
    frames
}

/// Seconds of the match clock before period `p` starts (45-minute halves, 15-minute
/// extra-time periods), so that times read as SkillCorner's match clock.
fn period_offset(p: u8) -> f64 {
    60.0 * match p {
        0 | 1 => 0.0,
        2 => 45.0,
        3 => 90.0,
        4 => 105.0,
        _ => 120.0,
    }
}

/// `frames` at 10 Hz: per period, for every 0.1 s step from the period's first frame,
/// the nearest source frame (at most half a source interval away); the new frames are
/// numbered consecutively within a period and apart between periods.
fn resample(frames: Vec<Frame>) -> Vec<Frame> {
    let mut out = Vec::new();
    let mut start = 0;
    while start < frames.len() {
        let period = frames[start].period;
        let end = frames[start..]
            .iter()
            .position(|f| f.period != period)
            .map_or(frames.len(), |n| start + n);
        let t0 = frames[start].time.unwrap_or(0.0);
        let last = frames[end - 1].time.unwrap_or(0.0);
        let steps = ((last - t0) * FPS + 1e-9).floor() as usize;
        let mut j = start;
        for k in 0..=steps {
            let t = t0 + k as f64 / FPS;
            while j + 1 < end
                && (frames[j + 1].time.unwrap_or(0.0) - t).abs()
                    <= (frames[j].time.unwrap_or(0.0) - t).abs()
            {
                j += 1;
            }
            let mut f = frames[j].clone();
            f.frame = u32::from(period.unwrap_or(0)) * 1_000_000 + k as u32;
            f.time = Some(t);
            out.push(f);
        }
        start = end;
    }
    out
}

/// The team of the nearest player within `radius` metres of the ball, frame by frame.
fn infer_possession(frames: &mut [Frame], radius: f64) {
    for f in frames {
        let Some(ball) = f.ball().copied() else {
            continue;
        };
        f.team = f
            .detections
            .iter()
            .filter_map(|d| match d.object {
                Object::Player { side, .. } => Some(((d.x - ball.x).hypot(d.y - ball.y), side)),
                _ => None,
            })
            .filter(|&(dist, _)| dist <= radius)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, side)| side);
    }
}
