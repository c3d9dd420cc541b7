//! `dqaas football frames`: the tracking file as one tidy CSV row per detected object
//! per frame, so the reader can be checked against other tools.

use super::tracking::{Match, Object};
use std::io::{self, Write};

/// The CSV header.
pub const HEADER: &str = "period,frame,time,object,team,player_id,number,x,y,z";

/// Writes `m`'s detections as CSV (see [`HEADER`]): `period` and `time` (seconds, two
/// decimals) are empty outside play; `object` is `player`, `ball` or `referee`; `team`
/// is `home`/`away` for players; `player_id` (`trackable_object`) and `number` are empty
/// when the record has no id; `x`, `y` (metres) are printed exactly as parsed; `z` only
/// for the ball, when present. Returns the number of rows.
pub fn write_csv<W: Write>(m: &Match, out: W) -> io::Result<u64> {
    let mut out = io::BufWriter::with_capacity(1 << 16, out);
    writeln!(out, "{HEADER}")?;
    let mut rows = 0;
    for f in &m.frames {
        for d in &f.detections {
            match f.period {
                Some(p) => write!(out, "{p},")?,
                None => write!(out, ",")?,
            }
            write!(out, "{},", f.frame)?;
            if let Some(t) = f.time {
                write!(out, "{t:.2}")?;
            }
            match d.object {
                Object::Ball => write!(out, ",ball,,,")?,
                Object::Referee => write!(out, ",referee,,,")?,
                Object::Unidentified(side) => write!(out, ",player,{},,", side.name())?,
                Object::Player { id, side } => {
                    write!(out, ",player,{},{id},", side.name())?;
                    if let Some(n) = m.info.player(id).and_then(|p| p.number) {
                        write!(out, "{n}")?;
                    }
                }
            }
            write!(out, ",{},{},", d.x, d.y)?;
            if let Some(z) = d.z.filter(|_| d.object == Object::Ball) {
                write!(out, "{z}")?;
            }
            writeln!(out)?;
            rows += 1;
        }
    }
    out.flush()?;
    Ok(rows)
}
