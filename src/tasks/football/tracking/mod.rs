//! Reader of SkillCorner open-data matches: `match_data.json` (teams, players, the ball's
//! id, the pitch) and `structured_data.json` (one record per 10 Hz frame: period, clock,
//! possession and the detected objects), each plain or zstd-compressed (`.zst`).
//!
//! The frames are parsed as a stream: one raw frame at a time is decoded, checked and
//! resolved into a [`Frame`], so a match's frames are held once. Every error names the
//! file, the frame (and its record index in the array) and the key, and says what was
//! expected; no input makes the reader panic.

mod frames;
mod info;

pub use frames::read_frames;
pub use info::{parse_clock, read_match_info};

use serde_json::Value;
use std::cell::RefCell;
use std::collections::HashMap;
use std::fmt;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

/// The match file's name (or with `.zst`).
pub const MATCH_FILE: &str = "match_data.json";
/// The tracking file's name (or with `.zst`).
pub const TRACKING_FILE: &str = "structured_data.json";

/// Home or away team.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The home team.
    Home,
    /// The away team.
    Away,
}

impl Side {
    /// The other team.
    pub fn other(self) -> Side {
        match self {
            Side::Home => Side::Away,
            Side::Away => Side::Home,
        }
    }

    /// `home` or `away`.
    pub fn name(self) -> &'static str {
        match self {
            Side::Home => "home",
            Side::Away => "away",
        }
    }

    /// The file's spelling, `home team` / `away team`.
    fn from_group(s: &str) -> Option<Side> {
        match s {
            "home team" => Some(Side::Home),
            "away team" => Some(Side::Away),
            _ => None,
        }
    }
}

/// A player of the match file.
#[derive(Clone, Debug, PartialEq)]
pub struct Player {
    /// `trackable_object`: the id the tracking file uses.
    pub id: u32,
    /// The player's team.
    pub side: Side,
    /// Jersey number, when the file gives one.
    pub number: Option<u32>,
    /// Role acronym (`GK`, `LCB`, `SUB`, ...), empty when absent.
    pub role: String,
    /// `first_name last_name`.
    pub name: String,
}

/// What `match_data.json` says about a match.
#[derive(Clone, Debug, PartialEq)]
pub struct MatchInfo {
    /// SkillCorner match id.
    pub id: u64,
    /// Kick-off date and time as in the file.
    pub date: String,
    /// Home team name.
    pub home_team: String,
    /// Away team name.
    pub away_team: String,
    /// Final score (home, away), when the file gives it.
    pub score: Option<(u32, u32)>,
    /// Pitch length in metres (x spans +- half of it).
    pub pitch_length: f64,
    /// Pitch width in metres (y spans +- half of it).
    pub pitch_width: f64,
    /// The ball's `trackable_object`.
    pub ball: u32,
    /// The referees' `trackable_object`s.
    pub referees: Vec<u32>,
    /// Every player of both squads.
    pub players: Vec<Player>,
    /// Per period, `+1` when home attacks towards +x, as the data states it (empty for
    /// SkillCorner's files, whose directions come from the goalkeepers).
    pub attack: std::collections::BTreeMap<u8, f64>,
    index: HashMap<u32, usize>,
}

impl MatchInfo {
    /// A match of `players` (their index built here); no score, no referees, no stated
    /// directions.
    pub fn new(
        id: u64,
        date: String,
        teams: (String, String),
        pitch: (f64, f64),
        ball: u32,
        players: Vec<Player>,
    ) -> Self {
        let index = players.iter().enumerate().map(|(i, p)| (p.id, i)).collect();
        Self {
            id,
            date,
            home_team: teams.0,
            away_team: teams.1,
            score: None,
            pitch_length: pitch.0,
            pitch_width: pitch.1,
            ball,
            referees: Vec::new(),
            players,
            attack: Default::default(),
            index,
        }
    }

    /// The player with this `trackable_object`.
    pub fn player(&self, id: u32) -> Option<&Player> {
        self.index.get(&id).map(|&i| &self.players[i])
    }

    /// The name of a team.
    pub fn team(&self, side: Side) -> &str {
        match side {
            Side::Home => &self.home_team,
            Side::Away => &self.away_team,
        }
    }
}

/// What a detection is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Object {
    /// The ball.
    Ball,
    /// An identified player.
    Player {
        /// `trackable_object`.
        id: u32,
        /// The player's team.
        side: Side,
    },
    /// A player whose record carries only `group_name` (no id).
    Unidentified(Side),
    /// A referee (no player).
    Referee,
}

/// One detected object in one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// What was detected.
    pub object: Object,
    /// Metres, origin at the centre spot, as in the file.
    pub x: f64,
    /// Metres, y up, as in the file.
    pub y: f64,
    /// Height in metres (the ball only, and not always).
    pub z: Option<f64>,
}

/// One 10 Hz frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Frame number.
    pub frame: u32,
    /// Period (1, 2, ...), `None` outside play.
    pub period: Option<u8>,
    /// Match clock in seconds (`None` outside play).
    pub time: Option<f64>,
    /// The ball holder's `trackable_object`, when the file names one.
    pub holder: Option<u32>,
    /// The team in possession, when the file names one.
    pub team: Option<Side>,
    /// The detected objects.
    pub detections: Vec<Detection>,
}

impl Frame {
    /// The ball's detection, if the ball is in view.
    pub fn ball(&self) -> Option<&Detection> {
        self.detections.iter().find(|d| d.object == Object::Ball)
    }

    /// The detection of the identified player `id`.
    pub fn player(&self, id: u32) -> Option<&Detection> {
        self.detections
            .iter()
            .find(|d| matches!(d.object, Object::Player { id: i, .. } if i == id))
    }
}

/// A whole match.
#[derive(Clone, Debug, PartialEq)]
pub struct Match {
    /// The directory it was read from.
    pub dir: PathBuf,
    /// Teams, players, pitch.
    pub info: MatchInfo,
    /// Frames in increasing frame order.
    pub frames: Vec<Frame>,
}

/// A reading error: the file, where in it, and what was wrong.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct TrackingError {
    /// The file.
    pub file: String,
    /// The frame number, when it was read before the error.
    pub frame: Option<i64>,
    /// The record index in the frame array.
    pub record: Option<usize>,
    /// The last frame number read before the failing record.
    pub previous: Option<u32>,
    /// The key (path inside the record, e.g. `data[3].x`).
    pub key: Option<String>,
    /// What is wrong and what was expected.
    pub message: String,
}

impl fmt::Display for TrackingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        match (self.frame, self.record) {
            (Some(fr), Some(r)) => write!(f, ": frame {fr} (record {r})")?,
            (None, Some(r)) => match self.previous {
                Some(p) => write!(f, ": record {r} (after frame {p})")?,
                None => write!(f, ": record {r}")?,
            },
            (Some(fr), None) => write!(f, ": frame {fr}")?,
            (None, None) => {}
        }
        if let Some(k) = &self.key {
            write!(f, ", key `{k}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl TrackingError {
    /// An error about `file` as a whole.
    pub fn file(file: &Path, message: String) -> Self {
        TrackingError {
            file: file.display().to_string(),
            frame: None,
            record: None,
            previous: None,
            key: None,
            message,
        }
    }
}

/// Finds `dir/name` or `dir/name.zst`.
pub fn locate(dir: &Path, name: &str) -> Result<PathBuf, TrackingError> {
    let plain = dir.join(name);
    if plain.is_file() {
        return Ok(plain);
    }
    let zst = dir.join(format!("{name}.zst"));
    if zst.is_file() {
        return Ok(zst);
    }
    Err(TrackingError::file(
        &plain,
        format!("not found (nor {name}.zst); expected a SkillCorner open-data match directory"),
    ))
}

/// Opens a file for buffered reading, decompressing it when its name ends in `.zst`.
fn open(path: &Path) -> Result<Box<dyn Read>, TrackingError> {
    let file = std::fs::File::open(path).map_err(|e| TrackingError::file(path, e.to_string()))?;
    if path.extension().is_some_and(|e| e == "zst") {
        let dec = zstd::Decoder::new(file)
            .map_err(|e| TrackingError::file(path, format!("zstd: {e}")))?;
        Ok(Box::new(BufReader::with_capacity(1 << 16, dec)))
    } else {
        Ok(Box::new(BufReader::with_capacity(1 << 16, file)))
    }
}

/// Reads one SkillCorner open-data match directory.
pub fn read_match(dir: &Path) -> Result<Match, TrackingError> {
    let info = read_match_info(&locate(dir, MATCH_FILE)?)?;
    let frames = read_frames(&locate(dir, TRACKING_FILE)?, &info)?;
    Ok(Match {
        dir: dir.to_path_buf(),
        info,
        frames,
    })
}

/// Describes a JSON value's type for error messages.
fn kind(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::Bool(b) => format!("boolean {b}"),
        Value::Number(n) => format!("number {n}"),
        Value::String(s) => format!("string {s:?}"),
        Value::Array(_) => "an array".into(),
        Value::Object(_) => "an object".into(),
    }
}
