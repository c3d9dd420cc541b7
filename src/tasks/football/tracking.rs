//! Reader of SkillCorner open-data matches: `match_data.json` (teams, players, the ball's
//! id, the pitch) and `structured_data.json` (one record per 10 Hz frame: period, clock,
//! possession and the detected objects), each plain or zstd-compressed (`.zst`).
//!
//! The frames are parsed as a stream: one raw frame at a time is decoded, checked and
//! resolved into a [`Frame`], so a match's frames are held once. Every error names the
//! file, the frame (and its record index in the array) and the key, and says what was
//! expected; no input makes the reader panic.

use serde::de::{self, DeserializeSeed, IgnoredAny, MapAccess, SeqAccess, Visitor};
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

/// Typed access to the match file's JSON, naming the key path in errors.
struct Json<'a> {
    file: &'a Path,
}

impl Json<'_> {
    fn err(&self, key: &str, message: String) -> TrackingError {
        TrackingError {
            key: Some(key.to_string()),
            ..TrackingError::file(self.file, message)
        }
    }

    fn get<'v>(&self, v: &'v Value, key: &str, path: &str) -> Result<&'v Value, TrackingError> {
        match v.get(key) {
            Some(x) => Ok(x),
            None => Err(self.err(path, "missing".into())),
        }
    }

    fn u64(&self, v: &Value, path: &str) -> Result<u64, TrackingError> {
        v.as_u64().ok_or_else(|| {
            self.err(
                path,
                format!("expected a non-negative integer, found {}", kind(v)),
            )
        })
    }

    fn u32(&self, v: &Value, path: &str) -> Result<u32, TrackingError> {
        let n = self.u64(v, path)?;
        u32::try_from(n).map_err(|_| self.err(path, format!("{n} is too large for an id")))
    }

    fn f64(&self, v: &Value, path: &str) -> Result<f64, TrackingError> {
        match v.as_f64() {
            Some(x) if x > 0.0 => Ok(x),
            _ => Err(self.err(
                path,
                format!("expected a positive number, found {}", kind(v)),
            )),
        }
    }

    fn str(&self, v: &Value, path: &str) -> Result<String, TrackingError> {
        v.as_str()
            .map(str::to_string)
            .ok_or_else(|| self.err(path, format!("expected a string, found {}", kind(v))))
    }

    fn array<'v>(&self, v: &'v Value, path: &str) -> Result<&'v [Value], TrackingError> {
        v.as_array()
            .map(Vec::as_slice)
            .ok_or_else(|| self.err(path, format!("expected an array, found {}", kind(v))))
    }
}

/// Reads `match_data.json` (plain or `.zst`).
pub fn read_match_info(path: &Path) -> Result<MatchInfo, TrackingError> {
    let mut text = String::new();
    open(path)?
        .read_to_string(&mut text)
        .map_err(|e| TrackingError::file(path, e.to_string()))?;
    let root: Value = serde_json::from_str(&text)
        .map_err(|e| TrackingError::file(path, format!("not valid JSON: {e}")))?;
    let j = Json { file: path };
    if !root.is_object() {
        return Err(TrackingError::file(
            path,
            format!("expected a JSON object, found {}", kind(&root)),
        ));
    }
    let team = |side: &str| -> Result<(u64, String), TrackingError> {
        let t = j.get(&root, side, side)?;
        let id = j.u64(
            j.get(t, "id", &format!("{side}.id"))?,
            &format!("{side}.id"),
        )?;
        let name = j.str(
            j.get(t, "name", &format!("{side}.name"))?,
            &format!("{side}.name"),
        )?;
        Ok((id, name))
    };
    let (home_id, home_team) = team("home_team")?;
    let (away_id, away_team) = team("away_team")?;
    let score = match (root.get("home_team_score"), root.get("away_team_score")) {
        (Some(h), Some(a)) if !h.is_null() && !a.is_null() => {
            Some((j.u32(h, "home_team_score")?, j.u32(a, "away_team_score")?))
        }
        _ => None,
    };
    let ball = j.get(&root, "ball", "ball")?;
    let ball = j.u32(
        j.get(ball, "trackable_object", "ball.trackable_object")?,
        "ball.trackable_object",
    )?;
    let mut referees = Vec::new();
    if let Some(refs) = root.get("referees") {
        for (i, r) in j.array(refs, "referees")?.iter().enumerate() {
            let key = format!("referees[{i}].trackable_object");
            referees.push(j.u32(j.get(r, "trackable_object", &key)?, &key)?);
        }
    }
    let mut players = Vec::new();
    let mut index = HashMap::new();
    for (i, p) in j
        .array(j.get(&root, "players", "players")?, "players")?
        .iter()
        .enumerate()
    {
        let key = |k: &str| format!("players[{i}].{k}");
        let id = j.u32(
            j.get(p, "trackable_object", &key("trackable_object"))?,
            &key("trackable_object"),
        )?;
        let team_id = j.u64(j.get(p, "team_id", &key("team_id"))?, &key("team_id"))?;
        let side = if team_id == home_id {
            Side::Home
        } else if team_id == away_id {
            Side::Away
        } else {
            return Err(j.err(
                &key("team_id"),
                format!("team {team_id} is neither the home team ({home_id}) nor the away team ({away_id})"),
            ));
        };
        let number = match p.get("number") {
            None | Some(Value::Null) => None,
            Some(n) => Some(j.u32(n, &key("number"))?),
        };
        let role = match p.get("player_role").and_then(|r| r.get("acronym")) {
            None | Some(Value::Null) => String::new(),
            Some(a) => j.str(a, &key("player_role.acronym"))?,
        };
        let part = |k: &str| p.get(k).and_then(Value::as_str).unwrap_or("");
        let name = format!("{} {}", part("first_name"), part("last_name"))
            .trim()
            .to_string();
        if id == ball || referees.contains(&id) || index.insert(id, players.len()).is_some() {
            return Err(j.err(
                &key("trackable_object"),
                format!("id {id} is used twice (players, referees and the ball need distinct ids)"),
            ));
        }
        players.push(Player {
            id,
            side,
            number,
            role,
            name,
        });
    }
    let pitch_length = j.f64(
        j.get(&root, "pitch_length", "pitch_length")?,
        "pitch_length",
    )?;
    let pitch_width = j.f64(j.get(&root, "pitch_width", "pitch_width")?, "pitch_width")?;
    let date = match root.get("date_time") {
        None | Some(Value::Null) => String::new(),
        Some(d) => j.str(d, "date_time")?,
    };
    Ok(MatchInfo {
        id: j.u64(j.get(&root, "id", "id")?, "id")?,
        date,
        home_team,
        away_team,
        score,
        pitch_length,
        pitch_width,
        ball,
        referees,
        players,
        attack: Default::default(),
        index,
    })
}

/// Parses a SkillCorner clock, `M:SS.ss` (minutes may exceed 59), into seconds.
pub fn parse_clock(s: &str) -> Option<f64> {
    let (m, sec) = s.split_once(':')?;
    let m: u32 = m.parse().ok()?;
    let sec: f64 = sec.parse().ok()?;
    (sec.is_finite() && (0.0..60.0).contains(&sec)).then(|| f64::from(m) * 60.0 + sec)
}

/// The keys the tracking file uses, recognised without allocating.
#[derive(Clone, Copy)]
enum Field {
    Possession,
    Frame,
    Data,
    Period,
    Time,
    TrackableObject,
    Group,
    GroupName,
    X,
    Y,
    Z,
    Other,
}

impl<'de> serde::Deserialize<'de> for Field {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Field;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a key")
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<Field, E> {
                Ok(match s {
                    "possession" => Field::Possession,
                    "frame" => Field::Frame,
                    "data" => Field::Data,
                    "period" => Field::Period,
                    "time" => Field::Time,
                    "trackable_object" => Field::TrackableObject,
                    "group" => Field::Group,
                    "group_name" => Field::GroupName,
                    "x" => Field::X,
                    "y" => Field::Y,
                    "z" => Field::Z,
                    _ => Field::Other,
                })
            }
        }
        d.deserialize_identifier(V)
    }
}

/// Where the parser is: the key being read, for error messages.
#[derive(Clone, Copy, Default)]
struct Key {
    top: &'static str,
    elem: Option<usize>,
    inner: &'static str,
}

impl Key {
    fn top(top: &'static str) -> Self {
        Key {
            top,
            ..Key::default()
        }
    }

    fn render(self) -> Option<String> {
        if self.top.is_empty() {
            return None;
        }
        let mut s = self.top.to_string();
        if let Some(i) = self.elem {
            s += &format!("[{i}]");
        }
        if !self.inner.is_empty() {
            s += ".";
            s += self.inner;
        }
        Some(s)
    }
}

/// Parser state shared by the nested visitors.
struct Ctx<'m> {
    info: &'m MatchInfo,
    record: Option<usize>,
    frame: Option<i64>,
    key: Key,
    /// A semantic error (unknown id, order); the serde error that carries it is a marker.
    semantic: Option<(Option<String>, String)>,
    frames: Vec<Frame>,
}

impl Ctx<'_> {
    fn fail<E: de::Error>(&mut self, key: Option<String>, message: String) -> E {
        self.semantic = Some((key, message));
        E::custom("invalid content")
    }
}

/// Reads `structured_data.json` (plain or `.zst`) against the match's ids.
pub fn read_frames(path: &Path, info: &MatchInfo) -> Result<Vec<Frame>, TrackingError> {
    let ctx = RefCell::new(Ctx {
        info,
        record: None,
        frame: None,
        key: Key::default(),
        semantic: None,
        frames: Vec::new(),
    });
    let mut de = serde_json::Deserializer::from_reader(open(path)?);
    let result = FramesSeed(&ctx)
        .deserialize(&mut de)
        .and_then(|()| de.end());
    let ctx = ctx.into_inner();
    match result {
        Ok(()) => Ok(ctx.frames),
        Err(e) => {
            let (key, message) = match ctx.semantic {
                Some((key, message)) => (key, message),
                None => (ctx.key.render(), e.to_string()),
            };
            Err(TrackingError {
                file: path.display().to_string(),
                frame: ctx.frame,
                record: ctx.record,
                previous: ctx.frames.last().map(|f| f.frame),
                key,
                message,
            })
        }
    }
}

struct FramesSeed<'c, 'm>(&'c RefCell<Ctx<'m>>);

impl<'de> DeserializeSeed<'de> for FramesSeed<'_, '_> {
    type Value = ();
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for FramesSeed<'_, '_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an array of frame records")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        for i in 0.. {
            {
                let mut c = self.0.borrow_mut();
                c.record = Some(i);
                c.frame = None;
                c.key = Key::default();
            }
            match seq.next_element_seed(FrameSeed(self.0))? {
                Some(frame) => {
                    let mut c = self.0.borrow_mut();
                    if let Some(last) = c.frames.last().map(|f| f.frame) {
                        if frame.frame <= last {
                            let msg = format!(
                                "frame {} follows frame {last}: frames must be in increasing order",
                                frame.frame
                            );
                            return Err(c.fail(Some("frame".into()), msg));
                        }
                    }
                    c.frames.push(frame);
                }
                None => break,
            }
        }
        Ok(())
    }
}

struct FrameSeed<'c, 'm>(&'c RefCell<Ctx<'m>>);

impl<'de> DeserializeSeed<'de> for FrameSeed<'_, '_> {
    type Value = Frame;
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Frame, D::Error> {
        d.deserialize_map(self)
    }
}

/// Reads one value under `key`, recording the key for error messages.
fn value<'de, A: MapAccess<'de>, T: serde::Deserialize<'de>>(
    ctx: &RefCell<Ctx>,
    map: &mut A,
    key: Key,
) -> Result<T, A::Error> {
    ctx.borrow_mut().key = key;
    map.next_value()
}

fn missing<E: de::Error>(ctx: &RefCell<Ctx>, key: Key, expected: &str) -> E {
    let mut c = ctx.borrow_mut();
    let k = key.render();
    c.fail(k, format!("missing; expected {expected}"))
}

impl<'de> Visitor<'de> for FrameSeed<'_, '_> {
    type Value = Frame;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a frame record (an object)")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Frame, A::Error> {
        let ctx = self.0;
        let (mut frame, mut period, mut time, mut possession, mut data) =
            (None, None, None, None, None);
        while let Some(k) = map.next_key::<Field>()? {
            match k {
                Field::Frame => {
                    let f: u32 = value(ctx, &mut map, Key::top("frame"))?;
                    ctx.borrow_mut().frame = Some(i64::from(f));
                    frame = Some(f);
                }
                Field::Period => {
                    period = Some(value::<_, Option<u8>>(ctx, &mut map, Key::top("period"))?)
                }
                Field::Time => {
                    time = Some(value::<_, Option<String>>(ctx, &mut map, Key::top("time"))?)
                }
                Field::Possession => {
                    ctx.borrow_mut().key = Key::top("possession");
                    possession = Some(map.next_value_seed(PossessionSeed(ctx))?);
                }
                Field::Data => {
                    ctx.borrow_mut().key = Key::top("data");
                    data = Some(map.next_value_seed(DataSeed(ctx))?);
                }
                _ => {
                    map.next_value::<IgnoredAny>()?;
                }
            }
        }
        let Some(frame) = frame else {
            return Err(missing(ctx, Key::top("frame"), "the frame number"));
        };
        let Some(period) = period else {
            return Err(missing(ctx, Key::top("period"), "a period number or null"));
        };
        let Some(time) = time else {
            return Err(missing(
                ctx,
                Key::top("time"),
                "a clock \"M:SS.ss\" or null",
            ));
        };
        let Some((holder, team)) = possession else {
            return Err(missing(
                ctx,
                Key::top("possession"),
                "an object with `trackable_object` and `group`",
            ));
        };
        let Some(detections) = data else {
            return Err(missing(ctx, Key::top("data"), "an array of detections"));
        };
        // Checked once the whole record is read, so the error can name its frame.
        let key = |inner| Key {
            top: "possession",
            elem: None,
            inner,
        };
        let mut c = ctx.borrow_mut();
        if let Some(h) = holder {
            if c.info.player(h).is_none() {
                let msg = format!("unknown trackable_object {h}: not a player of match_data.json");
                return Err(c.fail(key("trackable_object").render(), msg));
            }
        }
        let team = match team.as_deref() {
            None => None,
            Some(g) => match Side::from_group(g) {
                Some(s) => Some(s),
                None => {
                    let msg = format!("expected \"home team\", \"away team\" or null, found {g:?}");
                    return Err(c.fail(key("group").render(), msg));
                }
            },
        };
        drop(c);
        let time = match time {
            None => None,
            Some(s) => match parse_clock(&s) {
                Some(t) => Some(t),
                None => {
                    let msg = format!("expected a clock \"M:SS.ss\" or null, found {s:?}");
                    return Err(ctx.borrow_mut().fail(Some("time".into()), msg));
                }
            },
        };
        Ok(Frame {
            frame,
            period,
            time,
            holder,
            team,
            detections,
        })
    }
}

struct PossessionSeed<'c, 'm>(&'c RefCell<Ctx<'m>>);

impl<'de> DeserializeSeed<'de> for PossessionSeed<'_, '_> {
    type Value = (Option<u32>, Option<String>);
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for PossessionSeed<'_, '_> {
    type Value = (Option<u32>, Option<String>);
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an object with `trackable_object` and `group`")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let ctx = self.0;
        let key = |inner| Key {
            top: "possession",
            elem: None,
            inner,
        };
        let (mut holder, mut group) = (None, None);
        while let Some(k) = map.next_key::<Field>()? {
            match k {
                Field::TrackableObject => {
                    holder = Some(value::<_, Option<u32>>(
                        ctx,
                        &mut map,
                        key("trackable_object"),
                    )?)
                }
                Field::Group => {
                    group = Some(value::<_, Option<String>>(ctx, &mut map, key("group"))?)
                }
                _ => {
                    map.next_value::<IgnoredAny>()?;
                }
            }
        }
        let Some(holder) = holder else {
            return Err(missing(ctx, key("trackable_object"), "a player id or null"));
        };
        let Some(group) = group else {
            return Err(missing(
                ctx,
                key("group"),
                "\"home team\", \"away team\" or null",
            ));
        };
        Ok((holder, group))
    }
}

struct DataSeed<'c, 'm>(&'c RefCell<Ctx<'m>>);

impl<'de> DeserializeSeed<'de> for DataSeed<'_, '_> {
    type Value = Vec<Detection>;
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for DataSeed<'_, '_> {
    type Value = Vec<Detection>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an array of detections")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(16));
        for i in 0.. {
            self.0.borrow_mut().key = Key {
                top: "data",
                elem: Some(i),
                inner: "",
            };
            match seq.next_element_seed(DetectionSeed(self.0, i))? {
                Some(d) => out.push(d),
                None => break,
            }
        }
        Ok(out)
    }
}

struct DetectionSeed<'c, 'm>(&'c RefCell<Ctx<'m>>, usize);

impl<'de> DeserializeSeed<'de> for DetectionSeed<'_, '_> {
    type Value = Detection;
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Detection, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for DetectionSeed<'_, '_> {
    type Value = Detection;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a detection (an object with `x`, `y` and `trackable_object` or `group_name`)")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Detection, A::Error> {
        let ctx = self.0;
        let key = |inner| Key {
            top: "data",
            elem: Some(self.1),
            inner,
        };
        let (mut x, mut y, mut z, mut id, mut group) = (None, None, None, None, None);
        while let Some(k) = map.next_key::<Field>()? {
            match k {
                Field::X => x = Some(value::<_, f64>(ctx, &mut map, key("x"))?),
                Field::Y => y = Some(value::<_, f64>(ctx, &mut map, key("y"))?),
                Field::Z => z = value::<_, Option<f64>>(ctx, &mut map, key("z"))?,
                Field::TrackableObject => {
                    id = value::<_, Option<u32>>(ctx, &mut map, key("trackable_object"))?
                }
                Field::GroupName => {
                    group = value::<_, Option<String>>(ctx, &mut map, key("group_name"))?
                }
                _ => {
                    map.next_value::<IgnoredAny>()?;
                }
            }
        }
        let Some(x) = x else {
            return Err(missing(ctx, key("x"), "a number (metres)"));
        };
        let Some(y) = y else {
            return Err(missing(ctx, key("y"), "a number (metres)"));
        };
        let mut c = ctx.borrow_mut();
        let object = match (id, group.as_deref()) {
            (Some(id), _) => {
                if id == c.info.ball {
                    Object::Ball
                } else if let Some(p) = c.info.player(id) {
                    Object::Player { id, side: p.side }
                } else if c.info.referees.contains(&id) {
                    Object::Referee
                } else {
                    let msg = format!(
                        "unknown trackable_object {id}: not a player, a referee or the ball of match_data.json"
                    );
                    return Err(c.fail(key("trackable_object").render(), msg));
                }
            }
            (None, Some(g)) => match Side::from_group(g) {
                Some(s) => Object::Unidentified(s),
                None if g == "referee" => Object::Referee,
                None => {
                    let msg = format!(
                        "expected \"home team\", \"away team\" or \"referee\", found {g:?}"
                    );
                    return Err(c.fail(key("group_name").render(), msg));
                }
            },
            (None, None) => {
                let msg =
                    "missing; expected `trackable_object` (an id) or `group_name`".to_string();
                return Err(c.fail(key("trackable_object").render(), msg));
            }
        };
        Ok(Detection { object, x, y, z })
    }
}
