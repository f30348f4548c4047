#!/usr/bin/env python3
"""Find groups of pedestrians that walk together in an ETH/UCY track file and write one as a scenario.

Input format: tab-separated `frame ped_id x y` (metres), frames step by 10, one step = 0.4 s.
Usage:
  scripts/pedestrian_groups.py FILE                      list candidate groups of 3 (longest first)
  scripts/pedestrian_groups.py FILE --write A,B,C OUT    write a scenario whose targets follow A, B, C
"""
import itertools, json, math, sys
from collections import defaultdict

DATA_STEP_S = 0.4   # seconds between frames in the data
LOOP_DT_S = 0.1     # the scenario's dt

def load(path):
    tracks = defaultdict(dict)
    for line in open(path):
        parts = line.split()
        if len(parts) != 4:
            continue
        f, p, x, y = int(float(parts[0])), int(float(parts[1])), float(parts[2]), float(parts[3])
        tracks[p][f] = (x, y)
    return tracks

def groups(tracks, size=3, max_spread=2.5, min_frames=40, min_path=4.0):
    ids = [p for p, t in tracks.items() if len(t) >= min_frames]
    out = []
    for combo in itertools.combinations(ids, size):
        common = sorted(set.intersection(*(set(tracks[p]) for p in combo)))
        if len(common) < min_frames:
            continue
        ok = all(max(math.dist(tracks[a][f], tracks[b][f]) for a, b in itertools.combinations(combo, 2)) <= max_spread
                 for f in common)
        if not ok:
            continue
        c0 = [sum(tracks[p][common[0]][i] for p in combo) / size for i in (0, 1)]
        c1 = [sum(tracks[p][common[-1]][i] for p in combo) / size for i in (0, 1)]
        path = math.dist(c0, c1)
        if path >= min_path:
            out.append((len(common), path, combo, common))
    return sorted(out, reverse=True)

def write(tracks, combo, out_path, source):
    common = sorted(set.intersection(*(set(tracks[p]) for p in combo)))
    f0 = common[0]
    steps_per_frame = round(DATA_STEP_S / LOOP_DT_S) / 10  # frame ids step by 10
    targets = []
    for p in combo:
        pts = [[round((f - f0) * steps_per_frame, 6), tracks[p][f][0], tracks[p][f][1], 0.5] for f in common]
        targets.append({"name": f"pedestrian {p}", "motion": {"type": "track", "points": pts}})
    c = [sum(tracks[p][f0][i] for p in combo) / len(combo) for i in (0, 1)]
    steps = int(round((common[-1] - f0) * steps_per_frame))
    scenario = {
        "name": out_path.rsplit("/", 1)[-1].removesuffix(".json"),
        "description": f"Three pedestrians walking together in the UCY data ({source}, ids {', '.join(map(str, combo))}, "
                       "frames %d-%d at 0.4 s, resampled to dt = 0.1 s). Source and licence: scenarios/data/SOURCES.md." % (f0, common[-1]),
        "steps": steps,
        "dt": LOOP_DT_S,
        "agents": [[c[0], c[1] - 3, 0.5], [c[0], c[1] - 6, 0.5]],
        "center_estimate": [c[0] - 1, c[1] - 1, 0.5],
        "targets": targets,
        "gains": {"beta": -0.85, "rho": 0.041666667, "b": 0.8, "forgetting": 0.1, "information": 0.95, "alpha": 0.01},
    }
    text = json.dumps(scenario, indent=1)
    open(out_path, "w").write(text + "\n")

if __name__ == "__main__":
    tracks = load(sys.argv[1])
    if len(sys.argv) >= 5 and sys.argv[2] == "--write":
        write(tracks, tuple(int(x) for x in sys.argv[3].split(",")), sys.argv[4], sys.argv[1].split("/")[-1])
    else:
        for n, path, combo, common in groups(tracks)[:15]:
            print(f"{','.join(map(str, combo))}: {n} frames ({n * DATA_STEP_S:.0f} s), centre moves {path:.1f} m, frames {common[0]}-{common[-1]}")
