//! `match_data.json`: teams, players, the ball's id and the pitch, read into a
//! [`MatchInfo`] with errors that name the key.

use super::*;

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

    /// The players (each on the home or away side by `teams`' ids, with an id apart
    /// from the ball's and the referees') and their index by id.
    fn players(
        &self,
        root: &Value,
        [home_id, away_id]: [u64; 2],
        ball: u32,
        referees: &[u32],
    ) -> Result<(Vec<Player>, HashMap<u32, usize>), TrackingError> {
        let j = self;
        let mut players = Vec::new();
        let mut index = HashMap::new();
        for (i, p) in j
            .array(j.get(root, "players", "players")?, "players")?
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
                    format!(
                        "id {id} is used twice (players, referees and the ball need distinct ids)"
                    ),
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
        Ok((players, index))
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
    let (players, index) = j.players(&root, [home_id, away_id], ball, &referees)?;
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
