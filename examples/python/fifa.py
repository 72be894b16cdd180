#!/usr/bin/env python3
"""The paper's FIFA study from Python, with numpy and the muster package only.

A coach's line-ups (1 goalkeeper, 4 defenders, 4 midfielders, 2 attackers, each player at
his real position) are the demonstrations: each player is a species of one agent with his
37 traits, so Q is 11 x 37 and X is 4 x 11. muster learns the coach's trait weights from
line-ups of the training nationalities, then places the players of new line-ups from the
held-out nationalities; the score is the share of players put at their real position,
with the learned preferences and without (all traits equal).

    pip install ./python
    python3 examples/python/fifa.py --players ../shared/data/fifa20/players_20.csv
"""
import argparse
import csv
import zlib

import numpy as np

import muster

TRAITS = """age height_cm weight_kg attacking_crossing attacking_finishing
attacking_heading_accuracy attacking_short_passing attacking_volleys skill_dribbling
skill_curve skill_fk_accuracy skill_long_passing skill_ball_control movement_acceleration
movement_sprint_speed movement_agility movement_reactions movement_balance power_shot_power
power_jumping power_stamina power_strength power_long_shots mentality_aggression
mentality_interceptions mentality_positioning mentality_vision mentality_penalties
mentality_composure defending_marking defending_standing_tackle defending_sliding_tackle
goalkeeping_diving goalkeeping_handling goalkeeping_kicking goalkeeping_positioning
goalkeeping_reflexes""".split()
GROUPS = [{"GK"}, {"CB", "LCB", "RCB", "LB", "RB", "LWB", "RWB"},
          {"CDM", "LDM", "RDM", "CM", "LCM", "RCM", "CAM", "LAM", "RAM", "LM", "RM"},
          {"LW", "RW", "LF", "RF", "CF", "ST", "LS", "RS"}]
SIZES = [1, 4, 4, 2]  # players per task: goalkeeper, defence, midfield, attack


def load(path):
    """Players of overall 60..70 with a team position (as the paper), traits min-max scaled."""
    traits, task, nation = [], [], []
    with open(path, newline="", encoding="utf-8-sig") as f:
        for row in csv.DictReader(f):
            pos = row["team_position"].strip()
            if not 60 <= int(row["overall"]) <= 70 or pos in ("", "SUB", "RES"):
                continue
            traits.append([float(row[t]) for t in TRAITS])
            task.append(next(i for i, g in enumerate(GROUPS) if pos in g))
            nation.append(row["nationality"])
    t = np.array(traits)
    span = t.max(axis=0) - t.min(axis=0)
    t = np.where(span > 0, (t - t.min(axis=0)) / np.where(span > 0, span, 1), 0.0)
    return t, np.array(task), np.array(nation)


def lineups(rng, traits, task, pool, n):
    """n line-ups drawn from the players in `pool`: Q (n x 11 x 37) and X (n x 4 x 11)."""
    by_task = [pool[task[pool] == m] for m in range(4)]
    qs, xs = [], []
    for _ in range(n):
        players = np.concatenate([rng.choice(by_task[m], SIZES[m], replace=False) for m in range(4)])
        x = np.zeros((4, 11), dtype=int)
        x[task[players], np.arange(11)] = 1
        qs.append(traits[players])
        xs.append(x)
    return np.array(qs), np.array(xs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--players", default="../shared/data/fifa20/players_20.csv")
    ap.add_argument("--train", type=int, default=1000, help="training line-ups")
    ap.add_argument("--test", type=int, default=100, help="test line-ups")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    traits, task, nation = load(a.players)
    test_nation = np.array([zlib.crc32(n.encode()) % 5 == 0 for n in nation])  # a fifth held out
    train_q, train_x = lineups(rng, traits, task, np.flatnonzero(~test_nation), a.train)
    model = muster.learn((train_q, train_x))
    test_q, test_x = lineups(rng, traits, task, np.flatnonzero(test_nation), a.test)
    scores = {}
    for method in ("preference", "no_preference"):
        placed = [
            (model.allocate(q, [1] * 11, assign_all=True, task_size=[[s, s] for s in SIZES],
                            method=method).x == x).all(axis=0).mean()
            for q, x in zip(test_q, test_x)
        ]
        scores[method] = float(np.mean(placed))
    print(f"{len(task)} players, {a.train} training and {a.test} test line-ups")
    for method, s in scores.items():
        print(f"{method:<14} {s * 11:5.2f} of 11 players at their real position ({s:.1%})")
    top = np.argsort(-model.weights, axis=1)[:, :3]
    for m, name in enumerate(["goalkeeper", "defence", "midfield", "attack"]):
        print(f"{name:<11} weighs most: {', '.join(TRAITS[j] for j in top[m])}")
    return scores


if __name__ == "__main__":
    main()
