"""Plain SVG plots without a plotting library (the report and benchmark figures)."""

from __future__ import annotations

COLOURS = ["#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d",
           "#666666", "#1f78b4", "#b2df8a"]


def scatter_svg(points, path, xlabel: str, ylabel: str, title: str = "", width: int = 720,
                height: int = 440) -> None:
    """A scatter plot: ``points`` is a list of ``(x, y, series, group)``; the series picks the
    colour, the group the marker (circle, square, triangle, ...)."""
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    x0, x1 = min(xs), max(xs)
    y0, y1 = min(ys), max(ys)
    pad_x, pad_y = (x1 - x0) * 0.08 or 1.0, (y1 - y0) * 0.08 or 1.0
    x0, x1, y0, y1 = x0 - pad_x, x1 + pad_x, y0 - pad_y, y1 + pad_y
    left, right, top, bottom = 70, 230, 36, 50
    pw, ph = width - left - right, height - top - bottom
    series = list(dict.fromkeys(p[2] for p in points))
    groups = list(dict.fromkeys(p[3] for p in points))

    def sx(x):
        return left + pw * (x - x0) / (x1 - x0)

    def sy(y):
        return top + ph * (1 - (y - y0) / (y1 - y0))

    def marker(x, y, colour, shape):
        if shape == 0:
            return f'<circle cx="{x:.1f}" cy="{y:.1f}" r="5" fill="{colour}"/>'
        if shape == 1:
            return f'<rect x="{x - 5:.1f}" y="{y - 5:.1f}" width="10" height="10" fill="{colour}"/>'
        return (f'<polygon points="{x:.1f},{y - 6:.1f} {x - 6:.1f},{y + 5:.1f} {x + 6:.1f},'
                f'{y + 5:.1f}" fill="{colour}"/>')

    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'font-family="sans-serif" font-size="11">',
             f'<text x="{left}" y="20" font-size="13">{title}</text>',
             f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#444"/>',
             f'<text x="{left + pw / 2}" y="{height - 12}" text-anchor="middle">{xlabel}</text>',
             f'<text x="16" y="{top + ph / 2}" transform="rotate(-90 16 {top + ph / 2})" '
             f'text-anchor="middle">{ylabel}</text>']
    for k in range(5):  # a loop over tick marks
        x, y = x0 + (x1 - x0) * k / 4, y0 + (y1 - y0) * k / 4
        parts.append(f'<text x="{sx(x):.1f}" y="{top + ph + 16}" text-anchor="middle">{x:.3g}</text>')
        parts.append(f'<text x="{left - 6}" y="{sy(y) + 4:.1f}" text-anchor="end">{y:.3g}</text>')
    for x, y, s, g in points:
        parts.append(marker(sx(x), sy(y), COLOURS[series.index(s) % len(COLOURS)],
                            groups.index(g) % 3))
    for i, s in enumerate(series):
        parts.append(f'<rect x="{width - right + 14}" y="{top + 16 * i}" width="10" height="10" '
                     f'fill="{COLOURS[i % len(COLOURS)]}"/><text x="{width - right + 30}" '
                     f'y="{top + 16 * i + 9}">{s}</text>')
    y = top + 16 * len(series) + 10
    for i, g in enumerate(groups):
        parts.append(marker(width - right + 19, y + 16 * i + 4, "#444", i % 3))
        parts.append(f'<text x="{width - right + 30}" y="{y + 16 * i + 8}">{g}</text>')
    parts.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(parts))
