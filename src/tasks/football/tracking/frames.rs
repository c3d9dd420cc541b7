//! `structured_data.json`, streamed: one raw frame at a time is decoded, checked against
//! the [`MatchInfo`] and resolved into a [`Frame`].

use super::*;
use serde::de::{self, DeserializeSeed, IgnoredAny, MapAccess, SeqAccess, Visitor};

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
    /// One arm per key of a frame record, each with its own error; kept in one piece, as
    /// serde's derived visitors are.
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
