#!/usr/bin/env python3
"""Reference values from Pinocchio for visforce-model's URDF arms.

Run through bench/peers/pinocchio_reference.sh, which makes a throwaway
virtualenv with pin==4.1.0 and example-robot-data==6.0.0. The URDFs are read
from this repository's committed copies (crates/model/robots/...), never from
the installed example-robot-data package; the package is installed only so
that its version is recorded.

Writes crates/model/tests/reference/{ur5,panda}.json. Output is deterministic:
a fixed seed, a fixed order of keys and Python's repr of every float.

Usage: pinocchio_reference.py [OUT_DIR]   (default: crates/model/tests/reference)
"""

import json
import math
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pinocchio as pin

REPO = Path(__file__).resolve().parents[2]
SEED = 9
N_CASES = 24
QD_MAX = 1.5
QDD_MAX = 3.0

ARMS = [
    {
        "robot": "ur5",
        "urdf": "crates/model/robots/ur5/ur5_robot.urdf",
        "tip_link": "tool0",
        "locked_joints": [],
    },
    {
        "robot": "panda",
        "urdf": "crates/model/robots/panda/panda.urdf",
        "tip_link": "panda_hand_tcp",
        "locked_joints": ["panda_finger_joint1", "panda_finger_joint2"],
    },
]


def fl(x):
    """A plain Python float (json writes it with repr: full precision)."""
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"non-finite value {v}")
    return v


def vec(a):
    return [fl(x) for x in np.asarray(a).reshape(-1)]


def mat(a):
    a = np.asarray(a)
    return [[fl(x) for x in row] for row in a]


def se3(m):
    return mat(m.homogeneous)


def load(arm):
    path = REPO / arm["urdf"]
    full = pin.buildModelFromUrdf(str(path))
    if arm["locked_joints"]:
        ids = [full.getJointId(n) for n in arm["locked_joints"]]
        for n, i in zip(arm["locked_joints"], ids):
            if i >= full.njoints:
                raise SystemExit(f"joint {n} not in {path}")
        q_lock = np.zeros(full.nq)  # fingers (and everything else) at 0
        model = pin.buildReducedModel(full, ids, q_lock)
    else:
        model = full
    if model.nq != model.nv:
        raise SystemExit(f"{arm['robot']}: nq={model.nq} != nv={model.nv}")
    return full, model


def frame_kind(f):
    if f.type == pin.FrameType.JOINT:
        return "joint"
    if f.type == pin.FrameType.FIXED_JOINT:
        return "fixed_joint"
    if f.type == pin.FrameType.BODY:
        return "body"
    if f.type == pin.FrameType.OP_FRAME:
        return "op_frame"
    return str(f.type)


def dyn_case(model, q, qd, qdd, armature, fid):
    model = model.copy()
    model.armature = np.asarray(armature, dtype=float)
    data = model.createData()
    n = model.nv

    tau = pin.rnea(model, data, q, qd, qdd).copy()
    pin.crba(model, data, q)
    M = np.triu(data.M) + np.triu(data.M, 1).T
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    c = pin.rnea(model, data, q, qd, np.zeros(n)).copy() - g
    qdd_aba = pin.aba(model, data, q, qd, tau).copy()

    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    T = data.oMf[fid].copy()
    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED).copy()

    pin.forwardKinematics(model, data, q, qd, 0.0 * qd)
    a = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    jdot_qd = np.concatenate([a.linear, a.angular])

    return {
        "tau": tau,
        "M": M,
        "g": g,
        "c": c,
        "qdd_aba": qdd_aba,
        "T": T,
        "J": J,
        "Jdot_qd": jdot_qd,
    }


def armature_vector(n):
    return np.array([0.1 + 0.01 * i for i in range(n)])


def build(arm):
    full, model = load(arm)
    n = model.nv
    fid = model.getFrameId(arm["tip_link"])
    if fid >= model.nframes:
        raise SystemExit(f"frame {arm['tip_link']} not found")
    tip = model.frames[fid]

    joint_names = [model.names[j] for j in range(1, model.njoints)]
    lower = np.array(model.lowerPositionLimit)
    upper = np.array(model.upperPositionLimit)
    q_lo = np.maximum(lower, -np.pi)
    q_hi = np.minimum(upper, np.pi)
    arm_vec = armature_vector(n)

    rng = np.random.default_rng(SEED)
    cases = []
    checks = {"rnea_armature": 0.0, "crba_armature": 0.0, "aba_vs_qdd": 0.0,
              "jdot_fd": 0.0}
    for k in range(N_CASES):
        q = rng.uniform(q_lo, q_hi)
        qd = rng.uniform(-QD_MAX, QD_MAX, n)
        qdd = rng.uniform(-QDD_MAX, QDD_MAX, n)
        armature = arm_vec if k % 2 == 1 else np.zeros(n)
        r = dyn_case(model, q, qd, qdd, armature, fid)

        # Armature checks: compare with the same state, armature off.
        r0 = dyn_case(model, q, qd, qdd, np.zeros(n), fid)
        checks["rnea_armature"] = max(checks["rnea_armature"], float(
            np.max(np.abs(r["tau"] - r0["tau"] - armature * qdd))))
        checks["crba_armature"] = max(checks["crba_armature"], float(
            np.max(np.abs(r["M"] - r0["M"] - np.diag(armature)))))
        checks["aba_vs_qdd"] = max(checks["aba_vs_qdd"], float(
            np.max(np.abs(r["qdd_aba"] - qdd))))
        # J̇·q̇ by central difference of J along q̇ (sanity only).
        h = 1e-6
        dm = model.createData()
        Jp = pin.computeFrameJacobian(model, dm, pin.integrate(model, q, h * qd), fid,
                                      pin.LOCAL_WORLD_ALIGNED).copy()
        Jm = pin.computeFrameJacobian(model, dm, pin.integrate(model, q, -h * qd), fid,
                                      pin.LOCAL_WORLD_ALIGNED).copy()
        jdot_fd = (Jp - Jm) @ qd / (2 * h)
        # The classical linear acceleration of a point is d/dt(v_point), which
        # equals d/dt(J)·q̇ for LOCAL_WORLD_ALIGNED rows: compare both halves.
        checks["jdot_fd"] = max(checks["jdot_fd"], float(
            np.max(np.abs(jdot_fd - r["Jdot_qd"]))))

        cases.append({
            "index": k,
            "q": vec(q),
            "qd": vec(qd),
            "qdd": vec(qdd),
            "armature": vec(armature),
            "tau": vec(r["tau"]),
            "M": mat(r["M"]),
            "g": vec(r["g"]),
            "c": vec(r["c"]),
            "qdd_aba": vec(r["qdd_aba"]),
            "T": se3(r["T"]),
            "J": mat(r["J"]),
            "Jdot_qd": vec(r["Jdot_qd"]),
        })

    for key, tol in (("rnea_armature", 1e-9), ("crba_armature", 1e-12),
                     ("aba_vs_qdd", 1e-8), ("jdot_fd", 1e-5)):
        if checks[key] > tol:
            raise SystemExit(f"{arm['robot']}: check {key} failed: {checks[key]:.3e}")

    # Frame placements at q = 0 of every joint frame (moving and fixed).
    data = model.createData()
    q0 = np.zeros(n)
    pin.forwardKinematics(model, data, q0)
    pin.updateFramePlacements(model, data)
    placements = []
    for i, f in enumerate(model.frames):
        if f.type in (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT):
            placements.append({
                "name": f.name,
                "kind": frame_kind(f),
                "parent_joint": model.names[f.parentJoint],
                "T": se3(data.oMf[i]),
            })

    bodies = []
    for j in range(model.njoints):
        I = model.inertias[j]
        bodies.append({
            "joint": model.names[j],
            "mass": fl(I.mass),
            "com": vec(I.lever),
            "inertia_at_com": mat(I.inertia),
        })

    notes = [
        "Generated by bench/peers/pinocchio_reference.py with Pinocchio "
        f"{pin.__version__}; URDF read from this repository's copy with "
        "pin.buildModelFromUrdf (fixed base, no meshes).",
        "Gravity is Pinocchio's default, (0, 0, -9.81) m/s^2 in the world "
        "(root link) frame.",
        f"States: numpy default_rng({SEED}), fresh per arm; per case draws q, "
        f"then qd, then qdd. q ~ U(max(lower,-pi), min(upper,pi)); "
        f"qd ~ U(-{QD_MAX}, {QD_MAX}); qdd ~ U(-{QDD_MAX}, {QDD_MAX}).",
        "Even case index: armature 0; odd: armature = 0.1 + 0.01*i for joint i "
        "(stored per case).",
        "Armature (model.armature, Pinocchio 3+/4 semantics): a pure diagonal "
        "term added per joint DoF. rnea returns tau_no_armature + armature*qdd "
        f"(max deviation here {checks['rnea_armature']:.1e}); crba returns "
        "M_no_armature + diag(armature) "
        f"(max deviation {checks['crba_armature']:.1e}); aba inverts that "
        "same M + diag(armature), so aba(q, qd, rnea(q, qd, qdd)) = qdd "
        f"(max deviation {checks['aba_vs_qdd']:.1e}). g and c do not depend "
        "on armature (qdd = 0).",
        "M: Pinocchio's crba fills the upper triangle only; the lower triangle "
        "here is copied from the upper one.",
        "T: data.oMf[tip] after forwardKinematics + updateFramePlacements, "
        "4x4 row-major, tip frame in the world (root link) frame.",
        "J: computeFrameJacobian(..., LOCAL_WORLD_ALIGNED), 6 x n, rows "
        "0..2 linear velocity of the tip frame origin in world axes, rows "
        "3..5 angular velocity in world axes.",
        "Jdot_qd: getFrameClassicalAcceleration(..., LOCAL_WORLD_ALIGNED) "
        "after forwardKinematics(q, qd, 0): [linear (classical acceleration "
        "of the tip origin); angular], i.e. dJ/dt * qd in the frame of J "
        f"(checked against a central difference of J along qd: {checks['jdot_fd']:.1e}).",
        "Fixed joints are merged by Pinocchio: a link behind a fixed joint "
        "becomes a frame (type FIXED_JOINT for the joint, BODY for the link) "
        "on the moving joint before it, and its inertia is added to that "
        "joint's body (see body_inertias). Links before the first moving "
        "joint are merged into the universe body (joint 'universe').",
        "total_mass: sum of model.inertias masses including the universe "
        "body; total_mass_moving excludes it (pin.computeTotalMass).",
    ]
    if arm["locked_joints"]:
        notes.append(
            "Reduced model: " + ", ".join(arm["locked_joints"])
            + " locked at 0 with pin.buildReducedModel (q of the full model "
            "all zeros); the fingers' inertias are merged into the last arm "
            "joint's body.")

    header = {
        "robot": arm["robot"],
        "urdf": arm["urdf"],
        "tip_link": arm["tip_link"],
        "pinocchio": pin.__version__,
        "example_robot_data": metadata.version("example-robot-data"),
        "notes": notes,
        "gravity": vec(model.gravity.linear),
        "nq": int(model.nq),
        "joint_names": joint_names,
        "locked_joints": arm["locked_joints"],
        "lower": vec(lower),
        "upper": vec(upper),
        "effort": vec(model.effortLimit),
        "velocity": vec(model.velocityLimit),
        "q_sample_lower": vec(q_lo),
        "q_sample_upper": vec(q_hi),
        "armature_odd_cases": vec(arm_vec),
        "total_mass": fl(sum(I.mass for I in model.inertias)),
        "total_mass_moving": fl(pin.computeTotalMass(model)),
        "tip_frame": {
            "name": tip.name,
            "parent_joint": model.names[tip.parentJoint],
            "placement_in_parent_joint": se3(tip.placement),
        },
        "body_inertias": bodies,
        "joint_placements_q0": placements,
        "seed": SEED,
        "cases": cases,
    }
    return header


def is_leaf(x):
    """Lists of numbers (or of lists of numbers) are written on one line."""
    if isinstance(x, list):
        return all(isinstance(e, (int, float)) or is_leaf(e) for e in x)
    return False


def dump(x, indent=0):
    pad = " " * indent
    if isinstance(x, dict):
        items = [f'{pad} {json.dumps(k)}: {dump(v, indent + 1).lstrip()}'
                 for k, v in x.items()]
        return pad + "{\n" + ",\n".join(items) + "\n" + pad + "}"
    long_strings = (isinstance(x, list) and x and all(isinstance(e, str) for e in x)
                    and len(json.dumps(x)) > 100)
    if isinstance(x, list) and x and (long_strings or not (
            is_leaf(x) or all(isinstance(e, str) for e in x))):
        items = [dump(e, indent + 1) for e in x]
        return pad + "[\n" + ",\n".join(items) + "\n" + pad + "]"
    return pad + json.dumps(x, allow_nan=False)


def main():
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "crates/model/tests/reference"
    out.mkdir(parents=True, exist_ok=True)
    for arm in ARMS:
        doc = build(arm)
        text = dump(doc) + "\n"
        json.loads(text)  # round-trip sanity
        path = out / f"{arm['robot']}.json"
        path.write_text(text)
        print(f"wrote {path} ({len(text)} bytes, {len(doc['cases'])} cases, nq={doc['nq']})")


if __name__ == "__main__":
    main()
