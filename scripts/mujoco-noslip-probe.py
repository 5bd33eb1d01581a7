"""MuJoCo friction settings for visforce (issue 21): the no-slip probe behind `FRICTION_OPTION`.

A 1 mm sphere on a 1 kg slider (slide joints x, z) pressed with f_n onto a plane, visforce's
contact mapping: solref = (-k*s, -b*s), solimp flat d = 0.01, s = (1-d)*body_invweight0,
condim 3, timestep 5e-4, Euler. Sweeps cone, impratio, noslip_iterations, solreffriction B,
mu, f_n, k, drive speed; plus a stick test (constant tangential push, no servo).

Drive: PI velocity servo (Kp = 200*m N s/m, Ki = 1e4*m N/m: wn = 100 rad/s, zeta = 1)
plus feed-forward mu*f_n, so the steady speed is the asked one and the servo force reads the
friction; the friction itself is read from mj_contactForce (contact frame).
"""

import sys
import time
import itertools
import mujoco
import numpy as np

D, DT, MASS = 0.01, 5e-4, 1.0
# RIG "xz": slide joints x, z (as scripts/mujoco-friction-probe.py); "xyz": plus a free y slide
# (qpos index 2), so the contact's second tangent has a dof.
RIG = "xz"


Y_ARMATURE = 0.0


def yjoint():
    if RIG != "xyz":
        return ""
    return f'<joint type="slide" axis="0 1 0" armature="{Y_ARMATURE}"/>'


SPEEDS = (0.5e-3, 2e-3, 10e-3, 40e-3)
V_EPS = 1e-4  # SPEC's regularisation speed, m/s

XML = """<mujoco><option timestep="{dt}" integrator="Euler" gravity="0 0 0" cone="{cone}"
 impratio="{impratio}" noslip_iterations="{noslip}" noslip_tolerance="{noslip_tol}"/>
<worldbody><geom name="floor" type="plane" size="5 5 0.1" condim="3"/>
<body name="b" pos="0 0 0.001"><joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 0 1"/>{yjoint}
<geom name="s" type="sphere" size="0.001" mass="{mass}" condim="3"/></body></worldbody>
<contact><pair geom1="floor" geom2="s" condim="3" friction="{mu} {mu} 0.005 0.0001 0.0001"
 solref="{k} {b}" solreffriction="{fk} {bf}" solimp="{d} {d} 0.001 0.5 2"/></contact></mujoco>"""

_SCALE = None


def scale():
    global _SCALE
    if _SCALE is None:
        m = mujoco.MjModel.from_xml_string(XML.format(
            dt=DT, cone="elliptic", impratio=1, noslip=0, noslip_tol=1e-6, mass=MASS, mu=0.2,
            k=-1, b=-1, fk=0, bf=0, d=D, yjoint=yjoint()))
        _SCALE = (1.0 - D) * m.body_invweight0[1][0]
        print(f"(body_invweight0 = {m.body_invweight0[1][0]:.6g}, scale = {_SCALE:.6g})")
    return _SCALE


def b_of(k, bmode):
    """Normal damping: 'spec' keeps SPEC's 30 N s/m; 'zeta' = 2*0.7*sqrt(k*m)."""
    return 30.0 if bmode == "spec" else 2 * 0.7 * np.sqrt(k * MASS)


def build(cone, impratio, noslip, mu, k, b, bf, noslip_tol=1e-6):
    s = scale()
    # bf None: solreffriction unset (0 0, MuJoCo uses solref); bf > 0: N s/m, mapped like b
    # (-bf*scale); bf < 0: the raw MJCF solreffriction damping value, unmapped
    fk, fb = (0, 0) if bf is None else (0, -bf * s) if bf > 0 else (0, bf)
    xml = XML.format(dt=DT, cone=cone, impratio=impratio, noslip=noslip, noslip_tol=noslip_tol,
                     mass=MASS, mu=mu, k=-k * s, b=-b * s, fk=fk, bf=fb, d=D, yjoint=yjoint())
    return mujoco.MjModel.from_xml_string(xml), xml


def stop(m, fn, k, v0=0.01, seconds=0.3):
    """Slider sliding at v0 (qvel set, at the static penetration), no tangential push.
    Returns (time to |v| < 1 um/s, distance travelled, Coulomb's time m v0/(mu f_n),
    Coulomb's distance m v0^2/(2 mu f_n), final |v|)."""
    d = mujoco.MjData(m)
    d.qpos[1] = -fn / k
    d.qvel[0] = v0
    mu = m.pair_friction[0][0]
    t_stop = None
    for i in range(int(round(seconds / DT))):
        d.qfrc_applied[1] = -fn
        mujoco.mj_step(m, d)
        if t_stop is None and abs(d.qvel[0]) < 1e-6:
            t_stop, x_stop = d.time, d.qpos[0]
    if t_stop is None:
        t_stop, x_stop = float("nan"), d.qpos[0]
    return dict(t=t_stop, x=x_stop, t_c=MASS * v0 / (mu * fn), x_c=MASS * v0 ** 2 / (2 * mu * fn),
                vend=abs(d.qvel[0]))


def run(m, fn, k, mode, target, seconds, window):
    """mode 'slide': PI servo to speed `target`; mode 'push': constant force `target`.
    Returns means over the last `window` seconds of (v, f_normal, f_tangent, pen, contact frac)
    and x at the window start / end."""
    d = mujoco.MjData(m)
    d.qpos[1] = -fn / k
    mu = m.pair_friction[0][0]
    f6 = np.zeros(6)
    n = int(round(seconds / DT))
    nw = int(round(window / DT))
    acc = np.zeros(5)
    integ = 0.0
    x0 = None
    maxv = 0.0
    for i in range(n):
        if mode == "slide":
            e = target - d.qvel[0]
            integ += e * DT
            d.qfrc_applied[0] = MASS * (200.0 * e + 1e4 * integ) + mu * fn
        else:
            d.qfrc_applied[0] = target
        d.qfrc_applied[1] = -fn
        mujoco.mj_step(m, d)
        if i >= n - nw:
            if x0 is None:
                x0 = d.qpos[0]
            if d.ncon:
                mujoco.mj_contactForce(m, d, 0, f6)
                acc += (d.qvel[0], f6[0], np.hypot(f6[1], f6[2]), -d.qpos[1], 1.0)
            else:
                acc += (d.qvel[0], 0.0, 0.0, -d.qpos[1], 0.0)
            maxv = max(maxv, abs(d.qvel[0]))
    if not np.all(np.isfinite(d.qpos)):
        return None
    r = acc / nw
    return dict(v=r[0], fn=r[1], ft=r[2], pen=r[3], cfrac=r[4], dx=d.qpos[0] - x0, maxv=maxv)


def measure(cfg, mu, fn, k, bmode="spec", seconds=2.0):
    cone, impratio, noslip, bf = cfg[:4]
    tol = cfg[4] if len(cfg) > 4 else 1e-6
    b = b_of(k, bmode)
    m, _ = build(cone, impratio, noslip, mu, k, b, bf, tol)
    out = dict(slides=[], sticks=[])
    for v in SPEEDS:
        out["slides"].append((v, run(m, fn, k, "slide", v, seconds, 0.5)))
    for frac in (0.5, 0.9):
        out["sticks"].append((frac, run(m, fn, k, "push", frac * mu * fn, 1.5, 0.5)))
    out["stop"] = stop(m, fn, k)
    return out


def fmt_cfg(cfg):
    cone, imp, ns, bf = cfg[:4]
    tol = cfg[4] if len(cfg) > 4 else 1e-6
    return f"{cone[:3]} imp={imp:g} ns={ns} tol={tol:g} B={'def' if bf is None else f'{bf:g}'}"


def row(cfg, mu, fn, k, bmode, res):
    cells = [fmt_cfg(cfg), f"{mu:g}", f"{fn:g}", f"{k:g}", bmode]
    worst_pen, worst_fn = 0.0, 0.0
    for v, r in res["slides"]:
        if r is None:
            cells.append("NaN")
            continue
        ratio = r["ft"] / (mu * fn)
        cells.append(f"{ratio:.3f} @{r['v'] * 1e3:.2f}")
        worst_pen = max(worst_pen, abs(r["pen"] / (fn / k) - 1))
        worst_fn = max(worst_fn, abs(r["fn"] / fn - 1))
    for frac, r in res["sticks"]:
        cells.append("NaN" if r is None else f"{r['v'] * 1e3:.3g}")
    cells.append(f"{worst_pen * 100:.1f}%")
    cells.append(f"{worst_fn * 100:.1f}%")
    st = res["stop"]
    cells.append(f"{st['t'] * 1e3:.1f}/{st['t_c'] * 1e3:.1f}")
    return "| " + " | ".join(cells) + " |"


HEADER = ("| setting | mu | f_n N | k N/m | b | ratio@0.5 (v mm/s) | ratio@2 | ratio@10 | ratio@40 "
          "| creep 0.5mu mm/s | creep 0.9mu mm/s | max pen err | max f_n err | stop from 10 mm/s ms (Coulomb) |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def detail(cfg, mu, fn, k, bmode, res):
    lines = []
    for v, r in res["slides"]:
        if r is None:
            lines.append(f"    slide {v * 1e3:g} mm/s: NaN/diverged")
            continue
        spec = mu * fn * r["v"] / np.hypot(r["v"], V_EPS)
        lines.append(
            f"    slide {v * 1e3:g} mm/s: v={r['v'] * 1e3:.4f} mm/s fn={r['fn']:.4f} N ft={r['ft']:.4f} N "
            f"(SPEC {spec:.4f}) pen={r['pen'] * 1e3:.5f} mm (f_n/k {fn / k * 1e3:.5f}) contact={r['cfrac']:.2f}")
    for frac, r in res["sticks"]:
        if r is None:
            lines.append(f"    stick {frac}: NaN/diverged")
            continue
        lines.append(
            f"    stick {frac}*mu*fn: mean v(1.0-1.5 s)={r['v'] * 1e3:.4g} mm/s dx={r['dx'] * 1e3:.4g} mm "
            f"max|v|={r['maxv'] * 1e3:.4g} mm/s ft={r['ft']:.4f} fn={r['fn']:.4f} pen={r['pen'] * 1e3:.5f} mm")
    st = res["stop"]
    lines.append(f"    stop from 10 mm/s, no push: t={st['t'] * 1e3:.2f} ms (Coulomb {st['t_c'] * 1e3:.2f}) "
                 f"x={st['x'] * 1e3:.4f} mm (Coulomb {st['x_c'] * 1e3:.4f}) |v| at 0.3 s={st['vend'] * 1e3:.3g} mm/s")
    return "\n".join(lines)


CONES = ("elliptic", "pyramidal")


def stage_a(imps=(1, 10, 100), bfs=(None, 0.1, 1.0, 30.0, 300.0, 3000.0), nss=(0, 10, 50)):
    print(f"## Stage A: screening at mu=0.2, f_n=3 N, k=5000 N/m, b=30 N s/m (rig {RIG})\n")
    print(HEADER)
    details = []
    results = {}
    for cone, imp, ns, bf in itertools.product(
            CONES, imps, nss, bfs):
        cfg = (cone, imp, ns, bf)
        res = measure(cfg, 0.2, 3.0, 5000.0)
        results[cfg] = res
        print(row(cfg, 0.2, 3.0, 5000.0, "spec", res), flush=True)
        details.append(f"- {fmt_cfg(cfg)}\n" + detail(cfg, 0.2, 3.0, 5000.0, "spec", res))
    print("\n### Stage A details\n")
    print("\n".join(details))
    return results


def stage_b(cfgs, bmodes=("spec",)):
    print("\n## Stage B: full grid for the chosen settings\n")
    print(HEADER)
    details = []
    summary = []
    for cfg in cfgs:
        for bmode in bmodes:
            agg = dict(rmin=[9.0] * 4, rmax=[0.0] * 4, verr=0.0, creep=[0.0, 0.0], pen=0.0, fn=0.0,
                       stop=0.0, nan=0)
            for mu, fn, k in itertools.product((0.2, 0.6), (1.0, 3.0, 20.0), (1000.0, 5000.0, 100000.0)):
                res = measure(cfg, mu, fn, k, bmode)
                print(row(cfg, mu, fn, k, bmode, res), flush=True)
                for j, (v, r) in enumerate(res["slides"]):
                    if r is None:
                        agg["nan"] += 1
                        continue
                    ratio = r["ft"] / (mu * fn)
                    agg["rmin"][j] = min(agg["rmin"][j], ratio)
                    agg["rmax"][j] = max(agg["rmax"][j], ratio)
                    agg["verr"] = max(agg["verr"], abs(r["v"] / v - 1))
                    agg["pen"] = max(agg["pen"], abs(r["pen"] / (fn / k) - 1))
                    agg["fn"] = max(agg["fn"], abs(r["fn"] / fn - 1))
                for j, (frac, r) in enumerate(res["sticks"]):
                    if r is None:
                        agg["nan"] += 1
                        continue
                    agg["creep"][j] = max(agg["creep"][j], abs(r["v"]))
                st = res["stop"]
                agg["stop"] = max(agg["stop"], st["t"] / st["t_c"]) if np.isfinite(st["t"]) else float("inf")
                if not np.isfinite(st["t"]):
                    agg["nan"] += 1
                details.append(f"- {fmt_cfg(cfg)} mu={mu} fn={fn} k={k} b={bmode}\n"
                               + detail(cfg, mu, fn, k, bmode, res))
            summary.append((cfg, bmode, agg))
    print("\n### Stage B summary over mu {0.2, 0.6} x f_n {1, 3, 20} x k {1e3, 5e3, 1e5}\n")
    print("| setting | b | friction/(mu f_n) min..max @0.5, 2, 10, 40 mm/s | max speed err | max creep 0.5mu, 0.9mu mm/s "
          "| max pen err | max f_n err | worst stop time / Coulomb's | runs never stopping or NaN |")
    print("|---|---|---|---|---|---|---|---|---|")
    for cfg, bmode, a in summary:
        ratios = "; ".join(f"{lo:.4f}..{hi:.4f}" for lo, hi in zip(a["rmin"], a["rmax"]))
        print(f"| {fmt_cfg(cfg)} | {bmode} | {ratios} | {a['verr'] * 100:.2f}% | {a['creep'][0] * 1e3:.3g}, "
              f"{a['creep'][1] * 1e3:.3g} | {a['pen'] * 100:.2f}% | {a['fn'] * 100:.2f}% | {a['stop']:.3f} | {a['nan']} |")
    print("\n### Stage B details\n")
    print("\n".join(details))


def parse_cfg(s):
    cone, imp, ns, bf, *tol = s.split(",")
    cfg = (cone, float(imp), int(ns), None if bf == "def" else float(bf))
    return cfg + ((float(tol[0]),) if tol else ())


if __name__ == "__main__":
    t0 = time.process_time()
    if sys.argv[1] == "--xyz":
        RIG = "xyz"
        sys.argv.pop(1)
    print(f"rig: slide joints {RIG}\n")
    if sys.argv[1] == "a":
        stage_a()
    elif sys.argv[1] == "a3":
        CONES = ("elliptic",)
        stage_a(imps=(0.01, 0.1, 1), bfs=(None, 1.0, 5.0, 20.0 / ((1 - D) * 1.0), 50.0), nss=(10,))
    elif sys.argv[1] == "a2":
        stage_a(imps=(0.1, 1000, 10000), bfs=(None, 1.0, 30.0), nss=(0, 10))
    elif sys.argv[1] == "b":
        bmodes = tuple(sys.argv[2].split("+"))
        stage_b([parse_cfg(s) for s in sys.argv[3:]], bmodes)
    elif sys.argv[1] == "c":
        # extra checks; argv[2:] = configs
        cfgs = [parse_cfg(x) for x in sys.argv[2:]]
        print("## Stage C1: higher speeds (lift-off margin), k=5000, b=30\n")
        SPEEDS = (40e-3, 100e-3, 200e-3, 500e-3)
        print(HEADER.replace("ratio@0.5 (v mm/s) | ratio@2 | ratio@10 | ratio@40", "ratio@40 (v mm/s) | ratio@100 | ratio@200 | ratio@500"))
        for cfg in cfgs:
            for mu, fn in ((0.2, 1.0), (0.6, 1.0), (0.6, 20.0)):
                print(row(cfg, mu, fn, 5000.0, "spec", measure(cfg, mu, fn, 5000.0)), flush=True)
        SPEEDS = (0.5e-3, 2e-3, 10e-3, 40e-3)
        print("\n## Stage C2: y-joint armature (kg) makes the second tangent's A_tt small, mu=0.2 f_n=3 k=5000\n")
        print("| armature | " + HEADER[2:].split("\n")[0] + "\n|---" + HEADER.split("\n")[1])
        for cfg in cfgs:
            for arm in (1e2, 1e4, 1e6, 1e8):
                Y_ARMATURE = arm
                print(f"| {arm:g} " + row(cfg, 0.2, 3.0, 5000.0, "spec", measure(cfg, 0.2, 3.0, 5000.0)), flush=True)
        Y_ARMATURE = 0.0
        print("\n## Stage C3: slider mass (kg), scale recomputed from body_invweight0, mu=0.2 f_n=3 k=5000\n")
        print("| mass | " + HEADER[2:].split("\n")[0] + "\n|---" + HEADER.split("\n")[1])
        for cfg in cfgs:
            for mass in (0.05, 0.2, 5.0):
                MASS, _SCALE = mass, None
                print(f"| {mass:g} " + row(cfg, 0.2, 3.0, 5000.0, "spec", measure(cfg, 0.2, 3.0, 5000.0)), flush=True)
        MASS, _SCALE = 1.0, None
        print("\n## Stage C4: x-z rig (no y dof), mu=0.2 f_n=3 k=5000\n")
        print(HEADER)
        RIG, _SCALE = "xz", None
        for cfg in cfgs:
            print(row(cfg, 0.2, 3.0, 5000.0, "spec", measure(cfg, 0.2, 3.0, 5000.0)), flush=True)
        RIG, _SCALE = "xyz", None
        print("\n## Stage C5: mj_step wall time, 20000 steps sliding at 10 mm/s, mu=0.2 f_n=3 k=5000\n")
        for cfg in cfgs + [("elliptic", 1, 0, None)]:
            m, _ = build(cfg[0], cfg[1], cfg[2], 0.2, 5000.0, 30.0, cfg[3])
            d = mujoco.MjData(m)
            d.qpos[1] = -3.0 / 5000.0
            d.qvel[0] = 0.01
            t = time.perf_counter()
            for _ in range(20000):
                d.qfrc_applied[0] = 0.6
                d.qfrc_applied[1] = -3.0
                mujoco.mj_step(m, d)
            print(f"- {fmt_cfg(cfg)}: {(time.perf_counter() - t) / 20000 * 1e6:.2f} us/step (incl. Python loop)")
    elif sys.argv[1] == "one":
        cfg = parse_cfg(sys.argv[2])
        mu, fn, k = map(float, sys.argv[3:6])
        res = measure(cfg, mu, fn, k)
        print(HEADER)
        print(row(cfg, mu, fn, k, "spec", res))
        print(detail(cfg, mu, fn, k, "spec", res))
    print(f"\n(CPU {time.process_time() - t0:.1f} s)")
