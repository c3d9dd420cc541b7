"""Cuts the test excerpt out of SkillCorner open-data match 2417 (MIT, see LICENSE):
frames 40450-42009, around Gnabry's goal at 46:07 (a shot seen, the goal found by the restart
two minutes later).

    python3 make_excerpt.py DIR   # DIR: the published match, structured_data.json uncompressed
    zstd -19 --rm structured_data.json
"""
import json, shutil, sys
src = sys.argv[1]
frames = json.load(open(f"{src}/structured_data.json"))
excerpt = [f for f in frames if 40450 <= f["frame"] < 42010]
with open("structured_data.json", "w") as out:
    json.dump(excerpt, out)
shutil.copy(f"{src}/match_data.json", "match_data.json")
shutil.copy(f"{src}/LICENSE", "LICENSE")
