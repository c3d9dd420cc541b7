#!/usr/bin/env python3
"""Export one match of any tracking provider kloppy reads to the dqaas-tracking format.

    python tools/kloppy_export/export.py --provider skillcorner \
        --meta-data match_data.json --raw-data structured_data.json.zst --out DIR

writes DIR/meta.json and DIR/frames.csv.gz (spec: docs/tracking_format.md). Errors
(a missing file, an unknown provider, no tracking frames, a file kloppy cannot read)
name the file and exit with status 2.
"""
from __future__ import annotations

import argparse
import csv
import gzip
import importlib
import json
import math
import os
import sys
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any, Optional

FORMAT, VERSION = "dqaas-tracking", 1
FIXED_COLUMNS = ["period", "time", "frame", "ball_state", "ball_x", "ball_y", "ball_z",
                 "ball_owner_team", "ball_owner_player"]


class ExportError(Exception):
    """A user-facing error: printed without a traceback, exit status 2."""


@dataclass(frozen=True)
class Loader:
    """A kloppy tracking loader: `function` in `kloppy.<module>`, its file parameters
    (kloppy's own names; the CLI flag is the name with dashes) and other options."""
    module: str
    function: str
    files: tuple[str, ...]
    optional_files: tuple[str, ...] = ()
    options: tuple[str, ...] = ()
    fixed: dict[str, Any] = field(default_factory=dict)
    rename: dict[str, str] = field(default_factory=dict)  # CLI name -> kloppy's name


PROVIDERS: dict[str, Loader] = {
    # include_empty_frames: keep frames without any detection (the camera looking away).
    "skillcorner": Loader("skillcorner", "load", ("meta_data", "raw_data"),
                          options=("data_version",), fixed={"include_empty_frames": True}),
    "metrica": Loader("metrica", "load_tracking_csv", ("home_data", "away_data")),
    "metrica-epts": Loader("metrica", "load_tracking_epts", ("meta_data", "raw_data")),
    "tracab": Loader("tracab", "load", ("meta_data", "raw_data"), options=("file_format",)),
    "secondspectrum": Loader("secondspectrum", "load", ("meta_data", "raw_data"),
                             optional_files=("additional_meta_data",)),
    "sportec": Loader("sportec", "load_tracking", ("meta_data", "raw_data")),
    "statsperform": Loader("statsperform", "load_tracking", ("meta_data", "raw_data"),
                           options=("tracking_system", "pitch_length", "pitch_width"),
                           rename={"meta_data": "ma1_data", "raw_data": "ma25_data"}),
    "pff": Loader("pff", "load_tracking", ("meta_data", "roster_meta_data", "raw_data")),
    "hawkeye": Loader("hawkeye", "load", ("ball_feeds", "player_centroid_feeds"),
                      optional_files=("meta_data",), options=("pitch_length", "pitch_width")),
    "signality": Loader("signality", "load", ("meta_data", "raw_data_feeds", "venue_information")),
}
MULTI_FILES = {"ball_feeds", "player_centroid_feeds", "raw_data_feeds"}
FILE_PARAMS = sorted({p for ld in PROVIDERS.values() for p in ld.files + ld.optional_files})


def read_source(path: str) -> Any:
    """A path kloppy opens itself (plain, .gz, .bz2, .xz), or the bytes of a .zst file."""
    if not os.path.isfile(path):
        raise ExportError(f"{path}: no such file")
    if not path.endswith(".zst"):
        return path
    try:
        import zstandard
    except ImportError:
        raise ExportError(f"{path}: reading .zst needs `pip install zstandard`") from None
    try:
        with open(path, "rb") as f:
            return zstandard.ZstdDecompressor().stream_reader(f).read()
    except zstandard.ZstdError as e:
        raise ExportError(f"{path}: not a valid zstd file ({e})") from None


def as_bytes(src: Any) -> bytes:
    """The decompressed content of a source (kloppy opens .gz, .bz2 and .xz)."""
    if isinstance(src, bytes):
        return src
    from kloppy.io import open_as_file
    with open_as_file(src) as f:
        return f.read()


def load(provider: str, args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """Load the dataset with kloppy; returns it and the sources it was read from."""
    loader = PROVIDERS[provider]
    missing = [p for p in loader.files if getattr(args, p) is None]
    if missing:
        flags = ", ".join("--" + p.replace("_", "-") for p in missing)
        raise ExportError(f"provider {provider} needs {flags}")
    sources: dict[str, Any] = {}
    for p in loader.files + loader.optional_files:
        value = getattr(args, p)
        if value is not None:
            sources[p] = [read_source(v) for v in value] if p in MULTI_FILES else read_source(value)
    if provider == "skillcorner":
        sources = {k: as_bytes(v) for k, v in sources.items()}
        if args.data_version is None:  # kloppy defaults to V3; the 2019/20 open data are V2
            args.data_version = "V3" if b'"player_data"' in sources["raw_data"][:200_000] else "V2"
    kwargs = {loader.rename.get(k, k): v for k, v in sources.items()} | loader.fixed
    kwargs.update({o: getattr(args, o) for o in loader.options if getattr(args, o) is not None})
    if args.limit:
        kwargs["limit"] = args.limit
    names = ", ".join(str(getattr(args, p)) for p in sources)
    fn = getattr(importlib.import_module(f"kloppy.{loader.module}"), loader.function)
    try:
        dataset = fn(**kwargs)
    except Exception as e:  # kloppy raises many kinds (KeyError, DeserializationError, ...)
        raise ExportError(f"kloppy.{loader.module}.{loader.function} could not read "
                          f"{names}: {type(e).__name__}: {e}") from None
    if not getattr(dataset, "frames", None):
        raise ExportError(f"{names}: no tracking frames in this dataset")
    return dataset, sources


def skillcorner_owner_players(sources: dict[str, Any]) -> dict[int, str]:
    """Frame id -> ball owner's player id from SkillCorner's `possession` (kloppy reads
    only the team). V2 names the `trackable_object`, mapped to kloppy's id (`players[].id`)."""
    meta = json.loads(sources["meta_data"])
    by_object = {p["trackable_object"]: str(p["id"]) for p in meta.get("players", [])}
    text = sources["raw_data"].lstrip()
    frames = json.loads(text) if text[:1] == b"[" else [json.loads(x) for x in text.splitlines() if x.strip()]
    owners: dict[int, str] = {}
    for fr in frames:
        poss = fr.get("possession") or {}
        if poss.get("trackable_object") in by_object:
            owners[fr["frame"]] = by_object[poss["trackable_object"]]
        elif poss.get("player_id") is not None:
            owners[fr["frame"]] = str(poss["player_id"])
    return owners


def to_metric_centre(dataset: Any, length: Optional[float], width: Optional[float]) -> tuple[Any, float, float]:
    """kloppy's transform to metres, origin at the centre spot, y pointing up."""
    from kloppy.domain import (CustomCoordinateSystem, Dimension, MetricPitchDimensions,
                               Origin, VerticalOrientation)
    dims = dataset.metadata.pitch_dimensions
    length = length or dims.pitch_length
    width = width or dims.pitch_width
    if not length or not width:
        raise ExportError("the pitch size is unknown: pass --pitch-length and --pitch-width")
    target = CustomCoordinateSystem(
        origin=Origin.CENTER, vertical_orientation=VerticalOrientation.BOTTOM_TO_TOP,
        pitch_dimensions=MetricPitchDimensions(
            x_dim=Dimension(-length / 2, length / 2), y_dim=Dimension(-width / 2, width / 2),
            pitch_length=length, pitch_width=width, standardized=False))
    return dataset.transform(to_coordinate_system=target), float(length), float(width)


def num(v: Optional[float], digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    s = f"{v:.{digits}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def write_frames(dataset: Any, ids: list[str], owners: dict[int, str], path: str) -> tuple[list[int], int]:
    """frames.csv.gz; returns the frames each player is seen in and the detections of
    unidentified tracks (no player id in the metadata), which are dropped."""
    index = {pid: i for i, pid in enumerate(ids)}
    seen, dropped, n = [0] * len(ids), 0, len(FIXED_COLUMNS)
    with gzip.open(path + ".tmp", "wt", newline="", compresslevel=6) as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(FIXED_COLUMNS + [f"{pid}_{a}" for pid in ids for a in ("x", "y")])
        for fr in dataset.frames:
            ball, team = fr.ball_coordinates, fr.ball_owning_team
            row = [fr.period.id, num(fr.timestamp.total_seconds()), fr.frame_id,
                   fr.ball_state.value if fr.ball_state else "",
                   num(ball and ball.x), num(ball and ball.y), num(getattr(ball, "z", None)),
                   str(team.team_id) if team else "", owners.get(fr.frame_id, "")]
            row += [""] * (2 * len(ids))
            for player, data in fr.players_data.items():
                i, c = index.get(str(player.player_id)), data.coordinates
                if i is None:
                    dropped += 1
                elif c is not None and not (math.isnan(c.x) or math.isnan(c.y)):
                    row[n + 2 * i: n + 2 * i + 2] = [num(c.x), num(c.y)]
                    seen[i] += 1
            w.writerow(row)
    os.replace(path + ".tmp", path)
    return seen, dropped


def periods_meta(md: Any) -> list[dict[str, Any]]:
    """Bounds on the provider's feed clock (seconds since the first period's start when
    kloppy gives wall-clock datetimes) and each team's direction, when kloppy knows it."""
    from kloppy.domain import AttackingDirection
    first = md.periods[0].start_timestamp

    def secs(t: Any) -> Optional[float]:
        if t is None:
            return None
        return round((t - first).total_seconds() if isinstance(t, datetime) else t.total_seconds(), 3)
    out = []
    for p in md.periods:
        entry: dict[str, Any] = {"id": p.id, "start_s": secs(p.start_timestamp), "end_s": secs(p.end_timestamp)}
        try:
            home = {AttackingDirection.LTR: "+x", AttackingDirection.RTL: "-x"}.get(
                AttackingDirection.from_orientation(md.orientation, period=p))
        except Exception:  # NOT_SET, BALL_OWNING_TEAM, shoot-outs: no fixed direction
            home = None
        if home:
            entry.update(home_attacks=home, away_attacks="-x" if home == "+x" else "+x")
        out.append(entry)
    return out


def export(provider: str, args: argparse.Namespace) -> dict[str, Any]:
    import kloppy
    dataset, sources = load(provider, args)
    dataset, length, width = to_metric_centre(dataset, args.pitch_length, args.pitch_width)
    md = dataset.metadata
    teams = sorted(md.teams, key=lambda t: t.ground.value != "home")
    by_id: dict[str, Any] = {}
    for p in (p for t in teams for p in t.players):
        by_id.setdefault(str(p.player_id), p)  # some loaders list a player twice
    owners = skillcorner_owner_players(sources) if provider == "skillcorner" else {}
    os.makedirs(args.out, exist_ok=True)
    seen, dropped = write_frames(dataset, list(by_id), owners, os.path.join(args.out, "frames.csv.gz"))
    meta = {
        "format": FORMAT, "version": VERSION, "provider": provider,
        "kloppy_version": kloppy.__version__,
        "game_id": None if md.game_id is None else str(md.game_id),
        "date": md.date.isoformat() if isinstance(md.date, datetime) else None,
        "pitch_length_m": length, "pitch_width_m": width, "frame_rate_hz": float(md.frame_rate),
        "coordinates": {"unit": "m", "origin": "pitch centre",
                        "x": f"along the length, [-{length / 2:g}, {length / 2:g}]",
                        "y": f"across, [-{width / 2:g}, {width / 2:g}], pointing up: "
                             "+y is on the left of a team attacking +x",
                        "z": "ball height in metres, empty when unknown"},
        "kloppy_orientation": md.orientation.value,
        "teams": [{"id": str(t.team_id), "name": str(t.name), "side": t.ground.value} for t in teams],
        "players": [{"id": pid, "team_id": str(p.team.team_id), "jersey": opt_int(p.jersey_no),
                     "name": str(p.full_name), "position": position_code(p.starting_position),
                     "is_goalkeeper": is_goalkeeper(p), "starting": bool(p.starting),
                     "frames_seen": seen[i]} for i, (pid, p) in enumerate(by_id.items())],
        "periods": periods_meta(md),
        "frames": {"file": "frames.csv.gz", "count": len(dataset.frames),
                   "fixed_columns": FIXED_COLUMNS, "unidentified_detections_dropped": dropped},
    }
    with open(os.path.join(args.out, "meta.json"), "w") as f:
        f.write(json.dumps(meta, indent=2, ensure_ascii=False) + "\n")
    return meta


def position_code(p: Any) -> Optional[str]:
    """kloppy's PositionType code ("GK", "RCB", "UNK"); some loaders give a plain string."""
    return None if p is None else str(getattr(p, "code", p))


def is_goalkeeper(player: Any) -> bool:
    positions = [player.starting_position] + list(player.positions.items.values())
    return any(position_code(p) in ("GK", "Goalkeeper") for p in positions)


def opt_int(v: Any) -> Optional[int]:
    try:
        return int(v)
    except (TypeError, ValueError):
        return None


def parse_args(argv: Optional[list[str]]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--provider", required=True, choices=sorted(PROVIDERS))
    ap.add_argument("--out", required=True, help="match folder to write")
    for p in FILE_PARAMS:
        users = ", ".join(n for n, ld in PROVIDERS.items() if p in ld.files + ld.optional_files)
        ap.add_argument("--" + p.replace("_", "-"), dest=p, nargs="+" if p in MULTI_FILES else None,
                        metavar="FILE", help=f"kloppy's {p} ({users})")
    ap.add_argument("--data-version", help="skillcorner: V2 (open data 2019/20) or V3")
    ap.add_argument("--file-format", help="tracab: dat, xml or json (default: guessed)")
    ap.add_argument("--tracking-system", help="statsperform: the system whose coordinates the file uses (kloppy provider name, default sportvu)")
    ap.add_argument("--pitch-length", type=float, help="metres, when the provider has none")
    ap.add_argument("--pitch-width", type=float, help="metres, when the provider has none")
    ap.add_argument("--limit", type=int, help="read only the first N frames (smoke tests)")
    return ap.parse_args(argv)


def main(argv: Optional[list[str]] = None) -> int:
    args = parse_args(argv)
    try:
        meta = export(args.provider, args)
    except (ExportError, OSError) as e:
        print(f"export: error: {e}", file=sys.stderr)
        return 2
    print(f"{args.out}: {meta['frames']['count']} frames, {len(meta['players'])} players, "
          f"{meta['frame_rate_hz']:g} Hz, periods "
          + ", ".join(f"{p['id']} (home {p.get('home_attacks', '?')})" for p in meta["periods"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
