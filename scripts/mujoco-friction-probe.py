"""Why MuJoCo's soft friction alone is not SPEC's Coulomb friction (issue 10; issue 21 uses the no-slip solver: scripts/mujoco-noslip-probe.py).

A 1 mm sphere on a 1 kg slider pressed 3 N onto a plane with visforce's contact mapping
(k = 5000 N/m, b = 30 N·s/m, impedance d = 0.01, negative solref scaled by (1 - d)·Â) and
MuJoCo's elliptic friction cone (mu = 0.2, condim 3), driven along the plane at a constant
speed. SPEC §1's friction is Coulomb's, regularised below 0.1 mm/s. MuJoCo's soft friction
damps the slip with `solreffriction`'s B (N·s/m, mapped like b): with a small B it is viscous
(B·v) below mu·f_n/B; with a large one the sliding contact lifts the sphere (the penetration
falls while the normal force reads 3 N, or the normal force grows). Run:

    eval "$(bash scripts/setup-mujoco.sh --env)"; .mujoco/venv/bin/python scripts/mujoco-friction-probe.py
"""

import mujoco
import numpy as np

MU, FN, K, B_N, D, DT = 0.2, 3.0, 5000.0, 30.0, 0.01, 5e-4

XML = """<mujoco><option timestep="{dt}" integrator="Euler" gravity="0 0 0" cone="elliptic"/>
<worldbody><geom name="floor" type="plane" size="5 5 0.1" condim="3"/>
<body name="b" pos="0 0 0.001"><joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 0 1"/>
<geom name="s" type="sphere" size="0.001" mass="1" condim="3"/></body></worldbody>
<contact><pair geom1="floor" geom2="s" condim="3" friction="{mu} {mu} 0.005 0.0001 0.0001"
 solref="{k} {b}" solreffriction="0 {bf}" solimp="{d} {d} 0.001 0.5 2"/></contact></mujoco>"""


def model(scale, bf):
    return mujoco.MjModel.from_xml_string(XML.format(
        dt=DT, mu=MU, k=-K * scale, b=-B_N * scale, bf=-bf * scale, d=D))


def slide(bf, speed, seconds=2.0):
    probe = model(1.0, 1.0)
    scale = (1.0 - D) * probe.body_invweight0[1][0]
    m = model(scale, bf)
    d = mujoco.MjData(m)
    d.qpos[1] = -FN / K
    f6 = np.zeros(6)
    rows = []
    for _ in range(int(seconds / DT)):
        d.qfrc_applied[0] = 200.0 * (speed - d.qvel[0]) + MU * FN
        d.qfrc_applied[1] = -FN
        mujoco.mj_step(m, d)
        if d.ncon:
            mujoco.mj_contactForce(m, d, 0, f6)
        rows.append((d.qvel[0], f6[0], np.hypot(f6[1], f6[2]), -d.qpos[1]))
    return np.array(rows)[-1000:].mean(axis=0)


print("| B N·s/m | speed asked mm/s | speed mm/s | normal N | friction N (SPEC) | penetration mm (SPEC 0.600) |")
print("|---|---|---|---|---|---|")
for bf in (30.0, 300.0, 2000.0):
    for speed in (0.002, 0.02, 0.1):
        v, fn, ft, pen = slide(bf, speed)
        spec = MU * fn * v / np.hypot(v, 1e-4)
        print(f"| {bf:.0f} | {speed * 1e3:.0f} | {v * 1e3:.1f} | {fn:.3f} | {ft:.3f} ({spec:.3f}) | {pen * 1e3:.3f} |")
