#!/usr/bin/env python3
"""Strouhal number, mean Cd and lift of a `solver --bodies-csv` run (body id 1,
or the id in the environment variable BODY: the stream cylinder of
docs/fig1/re100_w20_open is solid 2).

    [BODY=ID] python3 st.py BODIES.csv T_FROM [T_TO [SMOOTH_S]] [--svg OUT.svg]

St is the peak of the Hann-windowed lift spectrum over [T_FROM, T_TO]: the same
estimator as `sph_solver::shedding::spectral_peak` (Fourier sum scanned from
1/T to Nyquist in steps of 1/(8T), the best bracket refined by golden-section
search), ported to Python to read a CSV. SMOOTH_S > 0 first applies a centred
moving average of that width to the lift (it removes the sample-to-sample
acoustic noise of the force; the peak does not move). Also printed: St from the
mean period between upward and between downward mean crossings of the smoothed
lift, the mean Cd over the window and the smoothed lift's peaks. Standard
library only.
"""
import csv
import math
import os
import sys


def spectral_peak(tail):
    n = len(tail)
    t0, t1 = tail[0][0], tail[-1][0]
    span = t1 - t0
    mean = sum(v for _, v in tail) / n
    tau = 2 * math.pi
    w = [(t - t0, 0.5 * (1 - math.cos(tau * (t - t0) / span)) * (v - mean)) for t, v in tail]

    def power(f):
        c = s = 0.0
        for t, v in w:
            c += v * math.cos(tau * f * t)
            s += v * math.sin(tau * f * t)
        return c * c + s * s

    nyq = 0.5 * (n - 1) / span
    step = 1 / (8 * span)
    f, best, fb = 1 / span, -1.0, None
    while f <= nyq:
        p = power(f)
        if p > best:
            best, fb = p, f
        f += step
    g = 0.5 * (5 ** 0.5 - 1)
    a, b = fb - step, fb + step
    x1, x2 = b - g * (b - a), a + g * (b - a)
    p1, p2 = power(x1), power(x2)
    while b - a > 1e-10 * fb:
        if p1 > p2:
            b, x2, p2 = x2, x1, p1
            x1 = b - g * (b - a)
            p1 = power(x1)
        else:
            a, x1, p1 = x1, x2, p2
            x2 = a + g * (b - a)
            p2 = power(x2)
    return 0.5 * (a + b), span


def smooth(hist, width):
    if width <= 0:
        return hist
    out = []
    for t, _ in hist:
        win = [v for tt, v in hist if abs(tt - t) <= width / 2 + 1e-9]
        out.append((t, sum(win) / len(win)))
    return out


def crossings(hist, mean, sign):
    out = []
    for (t0, c0), (t1, c1) in zip(hist, hist[1:]):
        a, b = sign * (c0 - mean), sign * (c1 - mean)
        if a < 0 <= b:
            out.append(t0 + (t1 - t0) * a / (a - b))
    return out


def svg(path, runs, t_from):
    """Smoothed lift against time of each (label, hist) run, one panel."""
    wd, ht, m = 900, 320, 50
    t_max = max(h[-1][0] for _, h in runs)
    c_max = max(max(abs(c) for _, c in h) for _, h in runs) * 1.1
    x = lambda t: m + (wd - 2 * m) * t / t_max
    y = lambda c: ht / 2 - (ht / 2 - m / 2) * c / c_max
    colors = ["#1f77b4", "#d62728", "#2ca02c"]
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{wd}" height="{ht}" font-family="sans-serif" font-size="12">',
             f'<rect width="{wd}" height="{ht}" fill="white"/>',
             f'<line x1="{m}" y1="{y(0)}" x2="{wd - m}" y2="{y(0)}" stroke="#999"/>',
             f'<line x1="{x(t_from)}" y1="{m / 2}" x2="{x(t_from)}" y2="{ht - m / 2}" stroke="#bbb" stroke-dasharray="4"/>']
    for k in range(0, int(t_max) + 1, 10):
        parts.append(f'<text x="{x(k)}" y="{ht - 8}" text-anchor="middle">{k}</text>')
    parts.append(f'<text x="{wd - m}" y="{ht - 22}" text-anchor="end">t U/D</text>')
    for v in (c_max / 1.1 * s for s in (-1, 1)):
        parts.append(f'<text x="{m - 5}" y="{y(v) + 4}" text-anchor="end">{v:+.2f}</text>')
    parts.append(f'<text x="{m}" y="16">lift coefficient Cl (1 s moving average)</text>')
    for i, (label, h) in enumerate(runs):
        pts = " ".join(f"{x(t):.1f},{y(c):.1f}" for t, c in h)
        parts.append(f'<polyline fill="none" stroke="{colors[i]}" stroke-width="1.5" points="{pts}"/>')
        parts.append(f'<text x="{wd - m}" y="{16 + 16 * i}" text-anchor="end" fill="{colors[i]}">{label}</text>')
    parts.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(parts) + "\n")


def read(path):
    rows = [r for r in csv.DictReader(open(path)) if r["id"] == os.environ.get("BODY", "1")]
    return [(float(r["time"]), float(r["cl"]), float(r["cd"])) for r in rows]


def main(argv):
    args = [a for a in argv if not a.startswith("--")]
    out_svg = argv[argv.index("--svg") + 1] if "--svg" in argv else None
    if out_svg:
        args.remove(out_svg)
    if len(args) < 2:
        sys.exit(__doc__)
    path, t_from = args[0], float(args[1])
    t_to = float(args[2]) if len(args) > 2 else math.inf
    width = float(args[3]) if len(args) > 3 else 0.0
    rows = read(path)
    lift = smooth([(t, c) for t, c, _ in rows], width)
    tail = [(t, c) for t, c in lift if t_from <= t <= t_to]
    if len(tail) < 8:
        sys.exit(f"{path}: fewer than 8 samples in [{t_from}, {t_to}]")
    f, span = spectral_peak(tail)
    cd = [c for t, _, c in rows if t_from <= t <= t_to]
    print(f"{path}, t in [{tail[0][0]:g}, {tail[-1][0]:g}], lift smoothed over {width:g} s:")
    print(f"  St (spectral peak) = {f:.4f} ({100 * (f / 0.164 - 1):+.1f}% against 0.164), {f * span:.1f} periods")
    mean = sum(c for _, c in tail) / len(tail)
    for sign, name in ((1, "upward"), (-1, "downward")):
        cr = [t for t in crossings(tail, mean, sign)]
        if len(cr) > 1:
            st = (len(cr) - 1) / (cr[-1] - cr[0])
            print(f"  St from {len(cr) - 1} periods between {name} crossings = {st:.4f} ({100 * (st / 0.164 - 1):+.1f}%)")
    print(f"  mean Cd = {sum(cd) / len(cd):.3f}; smoothed lift within [{min(c for _, c in tail):+.3f}, {max(c for _, c in tail):+.3f}]")
    if out_svg:
        svg(out_svg, [("this run", lift)], t_from)


if __name__ == "__main__":
    main(sys.argv[1:])
