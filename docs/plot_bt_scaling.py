"""docs/bt_scaling.svg from target/bt_scaling.json (`make bench-bt-scaling`).

Standard library only: python3 docs/plot_bt_scaling.py IN.json OUT.svg
Two log-log panels, load and tick time against nodes, one line per shape (and
events on/off for the tick), the measured points marked.
"""
import json
import math
import sys

W, H = 900, 420
PANEL_W, PANEL_H = 340, 290
MARGIN_L, MARGIN_T = 80, 50
GAP = 110
COLORS = {"flat": "#1f77b4", "nested": "#d62728", "deep": "#2ca02c"}
LABELS = {"flat": "flat Sequence", "nested": "nested, 10 per level, 100 leaves at the bottom",
          "deep": "a spine 1,000 Sequences deep"}


def ticks(lo, hi):
    a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    return a, b


def fmt(v, unit):
    if unit == "us":
        if v >= 1e6:
            return f"{v / 1e6:g} s"
        if v >= 1e3:
            return f"{v / 1e3:g} ms"
        return f"{v:g} µs"
    return f"{v:,.0f}"


def panel(out, x0, title, series, xs_all, ys_all):
    xa, xb = ticks(min(xs_all), max(xs_all))
    ya, yb = ticks(min(ys_all), max(ys_all))
    def px(x):
        return x0 + (math.log10(x) - xa) / (xb - xa) * PANEL_W
    def py(y):
        return MARGIN_T + PANEL_H - (math.log10(y) - ya) / (yb - ya) * PANEL_H
    out.append(f'<text x="{x0 + PANEL_W / 2}" y="{MARGIN_T - 14}" text-anchor="middle" '
               f'font-weight="bold">{title}</text>')
    out.append(f'<rect x="{x0}" y="{MARGIN_T}" width="{PANEL_W}" height="{PANEL_H}" '
               'fill="none" stroke="#444"/>')
    for e in range(xa, xb + 1):
        x = px(10 ** e)
        out.append(f'<line x1="{x}" y1="{MARGIN_T}" x2="{x}" y2="{MARGIN_T + PANEL_H}" stroke="#ddd"/>')
        out.append(f'<text x="{x}" y="{MARGIN_T + PANEL_H + 16}" text-anchor="middle">'
                   f'{fmt(10 ** e, "n")}</text>')
    for e in range(ya, yb + 1):
        y = py(10 ** e)
        out.append(f'<line x1="{x0}" y1="{y}" x2="{x0 + PANEL_W}" y2="{y}" stroke="#ddd"/>')
        out.append(f'<text x="{x0 - 6}" y="{y + 4}" text-anchor="end">{fmt(10 ** e, "us")}</text>')
    out.append(f'<text x="{x0 + PANEL_W / 2}" y="{MARGIN_T + PANEL_H + 34}" '
               'text-anchor="middle">nodes</text>')
    for color, dash, pts in series:
        path = " ".join(f"{'M' if i == 0 else 'L'}{px(x):.1f},{py(y):.1f}" for i, (x, y) in enumerate(pts))
        out.append(f'<path d="{path}" fill="none" stroke="{color}" stroke-width="2" '
                   f'stroke-dasharray="{dash}"/>')
        for x, y in pts:
            out.append(f'<circle cx="{px(x):.1f}" cy="{py(y):.1f}" r="3" fill="{color}"/>')


def main():
    rows = json.load(open(sys.argv[1]))
    shapes = [s for s in COLORS if any(r["shape"] == s for r in rows)]
    by = {s: sorted((r for r in rows if r["shape"] == s), key=lambda r: r["nodes"]) for s in shapes}
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" '
           'font-family="sans-serif" font-size="11">',
           f'<rect width="{W}" height="{H}" fill="white"/>']
    xs = [r["nodes"] for r in rows]
    load = [(COLORS[s], "", [(r["nodes"], r["load_us"]) for r in by[s]]) for s in shapes]
    panel(out, MARGIN_L, "load + validate + build + drop (CPU time)", load, xs,
          [r["load_us"] for r in rows])
    tick = []
    for s in shapes:
        tick.append((COLORS[s], "", [(r["nodes"], r["tick_on_us"]) for r in by[s]]))
        tick.append((COLORS[s], "5,4", [(r["nodes"], r["tick_off_us"]) for r in by[s]]))
    panel(out, MARGIN_L + PANEL_W + GAP, "one tick (solid: events on, dashed: off)", tick, xs,
          [r["tick_on_us"] for r in rows] + [r["tick_off_us"] for r in rows])
    y = H - 28
    x = MARGIN_L
    for s in shapes:
        out.append(f'<line x1="{x}" y1="{y}" x2="{x + 24}" y2="{y}" stroke="{COLORS[s]}" stroke-width="2"/>')
        out.append(f'<text x="{x + 30}" y="{y + 4}">{LABELS[s]}</text>')
        x += 40 + 6.2 * len(LABELS[s])
    out.append("</svg>")
    with open(sys.argv[2], "w") as f:
        f.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
