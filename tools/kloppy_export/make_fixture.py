#!/usr/bin/env python3
"""Write a small synthetic match folder in the dqaas-tracking format (docs/tracking_format.md).

    python tools/kloppy_export/make_fixture.py --out DIR [--rate 25] [--seconds 20]

Full-pitch tracking (all 22 players in every frame), 2 periods, simple deterministic
motion; no kloppy needed. Period 1: the home team attacks +x, home 9 holds the ball,
passes to home 10 (a 2 s lofted pass, ball owner player empty in flight), who then holds
it. Period 2 (directions switched): the away team has the ball, away 10 dribbles and
passes to away 9. Frame ids run on across the half-time gap (period 2 starts at 1000 *
rate / 25 frames after period 1's start), so a reader must not assume contiguous ids.
"""
from __future__ import annotations

import argparse
import csv
import gzip
import json
import math
import os
from typing import Optional

from export import FIXED_COLUMNS, FORMAT, VERSION, num  # same folder

LENGTH, WIDTH = 105.0, 68.0
# 4-4-2 for a team attacking +x: (jersey, x, y, position)
FORMATION = [(1, -50.0, 0.0, "GK"), (2, -35.0, -25.0, "RB"), (4, -38.0, -8.0, "RCB"),
             (5, -38.0, 8.0, "LCB"), (3, -35.0, 25.0, "LB"), (7, -15.0, -25.0, "RM"),
             (6, -18.0, -8.0, "CM"), (8, -18.0, 8.0, "CM"), (11, -15.0, 25.0, "LM"),
             (9, -3.0, -6.0, "ST"), (10, -5.0, 6.0, "ST")]
TEAMS = [("1", "Home FC", "home"), ("2", "Away FC", "away")]


def player_id(team: str, jersey: int) -> str:
    return f"{'h' if team == '1' else 'a'}{jersey}"


def position(team: str, k: int, t: float, home_dir: int) -> tuple[float, float]:
    """Player k of a team at time t; home_dir = +1 when the home team attacks +x."""
    sign = home_dir if team == "1" else -home_dir
    _, bx, by, _ = FORMATION[k]
    phase = k + (0 if team == "1" else 0.5)
    x = bx + 4.0 * math.sin(0.3 * t + phase) + 0.4 * t  # a slow push forward
    y = by + 2.0 * math.cos(0.25 * t + phase)
    return sign * x, sign * y


def ball(team: str, holder: int, receiver: int, t: float, t_pass: float, flight: float,
         home_dir: int) -> tuple[tuple[float, float, float], Optional[str]]:
    """Ball position and owner player: held by `holder` until t_pass, in the air for
    `flight` seconds, then held by `receiver` (0.5 m ahead of the player)."""
    sign = home_dir if team == "1" else -home_dir
    jersey = {k: FORMATION[k][0] for k in (holder, receiver)}
    if t < t_pass or t >= t_pass + flight:
        k = holder if t < t_pass else receiver
        x, y = position(team, k, t, home_dir)
        return (x + 0.5 * sign, y, 0.11), player_id(team, jersey[k])
    s = (t - t_pass) / flight
    x0, y0 = position(team, holder, t_pass, home_dir)
    x1, y1 = position(team, receiver, t_pass + flight, home_dir)
    return (x0 + s * (x1 - x0), y0 + s * (y1 - y0), 0.11 + 6.0 * s * (1 - s)), None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--rate", type=float, default=25.0, help="frames per second")
    ap.add_argument("--seconds", type=float, default=20.0, help="length of each period")
    args = ap.parse_args()
    n = int(round(args.seconds * args.rate))
    ids = [player_id(team, f[0]) for team, _, _ in TEAMS for f in FORMATION]
    os.makedirs(args.out, exist_ok=True)
    with gzip.open(os.path.join(args.out, "frames.csv.gz"), "wt", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(FIXED_COLUMNS + [f"{pid}_{a}" for pid in ids for a in ("x", "y")])
        for period, home_dir, team, holder, receiver in ((1, +1, "1", 9, 10), (2, -1, "2", 10, 9)):
            first_frame = 0 if period == 1 else int(1000 * args.rate / 25)
            for i in range(n):
                t = i / args.rate
                (bx, by, bz), owner = ball(team, holder, receiver, t, 8.0, 2.0, home_dir)
                row: list[object] = [period, num(t), first_frame + i, "alive", num(bx), num(by),
                                     num(bz), team, owner or ""]
                for tm, _, _ in TEAMS:
                    for k in range(len(FORMATION)):
                        row += [num(v) for v in position(tm, k, t, home_dir)]
                w.writerow(row)
    duration = round((n - 1) / args.rate, 4)
    meta = {
        "format": FORMAT, "version": VERSION, "provider": "synthetic", "kloppy_version": None,
        "game_id": "fixture", "date": None, "pitch_length_m": LENGTH, "pitch_width_m": WIDTH,
        "frame_rate_hz": args.rate,
        "coordinates": {"unit": "m", "origin": "pitch centre",
                        "x": f"along the length, [-{LENGTH / 2:g}, {LENGTH / 2:g}]",
                        "y": f"across, [-{WIDTH / 2:g}, {WIDTH / 2:g}], pointing up: "
                             "+y is on the left of a team attacking +x",
                        "z": "ball height in metres, empty when unknown"},
        "kloppy_orientation": "home-away",
        "teams": [{"id": i, "name": name, "side": side} for i, name, side in TEAMS],
        "players": [{"id": player_id(team, j), "team_id": team, "jersey": j,
                     "name": f"{name} {j}", "position": pos, "is_goalkeeper": pos == "GK",
                     "starting": True, "frames_seen": 2 * n}
                    for team, name, _ in TEAMS for j, _, _, pos in FORMATION],
        "periods": [{"id": 1, "start_s": 0.0, "end_s": duration, "home_attacks": "+x", "away_attacks": "-x"},
                    {"id": 2, "start_s": 40.0, "end_s": 40.0 + duration, "home_attacks": "-x",
                     "away_attacks": "+x"}],
        "frames": {"file": "frames.csv.gz", "count": 2 * n, "fixed_columns": FIXED_COLUMNS,
                   "unidentified_detections_dropped": 0},
    }
    with open(os.path.join(args.out, "meta.json"), "w") as f:
        f.write(json.dumps(meta, indent=2) + "\n")
    print(f"{args.out}: {2 * n} frames, 22 players, {args.rate:g} Hz")


if __name__ == "__main__":
    main()
