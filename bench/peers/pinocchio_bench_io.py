"""The plain-text hand-over between visforce and pinocchio_bench.cpp (bench/peers/pinocchio_bench.sh).

  arm EXPORT.json                      the arm in pinocchio_bench's flat text form
  states EXPORT.json STATES.txt        16 seeded states: STATES.txt for Pinocchio, JSON lines
                                       for `visforce model eval` on stdout
  taus EVAL.jsonl                      visforce's torques, one state a line
  compare ARM EVAL.jsonl PIN.txt STATES.txt
                                       the largest differences; exits 1 beyond 1e-9 (relative)
  table DIR ARM...                     the side-by-side table from the timing rounds
"""

import json
import math
import random
import sys


def flat(values):
    return " ".join(repr(float(v)) for v in values)


def placement(p):
    return flat([x for row in p["rotation"] for x in row] + p["translation"])


def arm(path):
    m = json.load(open(path))
    lines = [str(len(m["joints"])), flat(m["gravity"])]
    for j in m["joints"]:
        b = j["body"]
        lines.append(" ".join([
            placement(j["placement"]), flat(j["axis"]), repr(j["armature"]), repr(b["mass"]),
            flat(b["com"]), flat([x for row in b["inertia"] for x in row]),
        ]))
    lines.append(placement(m["tip"]))
    print("\n".join(lines))


def states(path, out):
    n = len(json.load(open(path))["joints"])
    rng = random.Random(11)
    with open(out, "w") as f:
        for _ in range(16):
            q = [rng.uniform(-math.pi, math.pi) for _ in range(n)]
            qd = [rng.uniform(-1.0, 1.0) for _ in range(n)]
            qdd = [rng.uniform(-2.0, 2.0) for _ in range(n)]
            f.write(flat(q + qd + qdd) + "\n")
            print(json.dumps({"q": q, "qd": qd, "qdd": qdd}))


def taus(path):
    for line in open(path):
        print(flat(json.loads(line)["tau"]))


def compare(name, vf_path, pin_path, states_path):
    vf = [json.loads(line) for line in open(vf_path)]
    pin = {}
    rows = [line.split() for line in open(pin_path) if not line.startswith("#")]
    for key in ("tau", "M", "J", "aba"):
        pin[key] = [list(map(float, r[1:])) for r in rows if r[0] == key]
    n = len(vf[0]["tau"])
    st = [list(map(float, line.split())) for line in open(states_path)]
    worst = {}

    def diff(key, a, b):
        scale = max(1.0, max(abs(x) for x in a))
        worst[key] = max(worst.get(key, 0.0), max(abs(x - y) for x, y in zip(a, b)) / scale)

    for k, v in enumerate(vf):
        diff("rnea", v["tau"], pin["tau"][k])
        diff("crba", [x for row in v["M"] for x in row], pin["M"][k])
        diff("jacobian", [x for row in v["J"] for x in row], pin["J"][k])
        diff("aba", st[k][2 * n:3 * n], pin["aba"][k])
    print(f"{name}: {len(vf)} states, largest relative difference: "
          + ", ".join(f"{k} {w:.1e}" for k, w in worst.items()))
    if max(worst.values()) > 1e-9:
        sys.exit(f"{name}: visforce and Pinocchio disagree")


def table(directory, *names):
    keys = [("fk_ns", "forward kinematics"), ("jacobian_ns", "tip Jacobian"),
            ("jdot_qd_ns", "tip J̇q̇"), ("rnea_ns", "RNEA"), ("crba_ns", "CRBA"),
            ("aba_ns", "ABA")]

    def median(xs):
        xs = sorted(xs)
        return xs[len(xs) // 2]

    print("| algorithm | " + " | ".join(f"{n} visforce | {n} Pinocchio | ratio" for n in names) + " |")
    print("|---|" + "---|---|---|" * len(names))
    tick = {}
    for key, label in keys:
        cells = []
        for n in names:
            vf = [json.loads(l) for l in open(f"{directory}/{n}.visforce_times")]
            pn = [json.loads(l) for l in open(f"{directory}/{n}.pinocchio_times")]
            a, b = median([r[key] for r in vf]), median([r[key] for r in pn])
            cells.append(f"{a:.0f} ns | {b:.0f} ns | {a / b:.2f}")
            tick.setdefault(n, {})[key] = b
            tick[n]["tick"] = median([r["control_tick_ns"] for r in vf])
        print(f"| {label} | " + " | ".join(cells) + " |")
    cells = []
    for n in names:
        peer = tick[n]["rnea_ns"] + tick[n]["crba_ns"] + tick[n]["jacobian_ns"]
        cells.append(f"{tick[n]['tick']:.0f} ns | {peer:.0f} ns (rnea + crba + Jacobian) | {tick[n]['tick'] / peer:.2f}")
    print("| controller tick | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    command, *args = sys.argv[1:]
    {"arm": arm, "states": states, "taus": taus, "compare": compare, "table": table}[command](*args)
