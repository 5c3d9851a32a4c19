"""Plain SVG plots without a plotting library (the report and benchmark figures)."""

from __future__ import annotations

import html
import math

COLOURS = [
    "#1b9e77",
    "#d95f02",
    "#7570b3",
    "#e7298a",
    "#66a61e",
    "#e6ab02",
    "#a6761d",
    "#666666",
    "#1f78b4",
    "#b2df8a",
]


def _marker(x, y, colour, shape) -> str:
    if shape == 0:
        return f'<circle cx="{x:.1f}" cy="{y:.1f}" r="4.5" fill="{colour}"/>'
    if shape == 1:
        return f'<rect x="{x - 4:.1f}" y="{y - 4:.1f}" width="8" height="8" fill="{colour}"/>'
    return (
        f'<polygon points="{x:.1f},{y - 5:.1f} {x - 5:.1f},{y + 4:.1f} {x + 5:.1f},'
        f'{y + 4:.1f}" fill="{colour}"/>'
    )


def scatter_svg(
    panels,
    path,
    xlabel: str,
    ylabel: str,
    title: str = "",
    log_x: bool = False,
    panel_width: int = 300,
    height: int = 420,
) -> str:
    """Scatter plots side by side with shared axes. ``panels`` is a list of ``(title, points)``,
    ``points`` a list of ``(x, y, series, group)``: the series picks the colour, the group the
    marker (circle, square, triangle); one legend for all panels. Returns the SVG text and
    writes it to ``path`` unless that is None."""
    esc = html.escape
    xlabel, ylabel, title = esc(xlabel), esc(ylabel), esc(title)
    panels = [
        (esc(name), [(x, y, esc(str(s)), esc(str(g))) for x, y, s, g in pts])
        for name, pts in panels
    ]
    points = [p for _, pts in panels for p in pts]
    fx = (lambda x: math.log10(x)) if log_x else (lambda x: x)
    xs, ys = [fx(p[0]) for p in points], [p[1] for p in points]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    pad_x, pad_y = (x1 - x0) * 0.08 or 1.0, (y1 - y0) * 0.08 or 1.0
    x0, x1, y0, y1 = x0 - pad_x, x1 + pad_x, y0 - pad_y, y1 + pad_y
    left, gap, legend, top, bottom = 60, 24, 190, 40, 50
    width = left + len(panels) * (panel_width + gap) + legend
    ph = height - top - bottom
    series = list(dict.fromkeys(p[2] for p in points))
    groups = list(dict.fromkeys(p[3] for p in points))

    def sy(y):
        return top + ph * (1 - (y - y0) / (y1 - y0))

    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'font-family="sans-serif" font-size="11">',
        f'<rect width="{width}" height="{height}" fill="white"/>',
        f'<text x="{left}" y="18" font-size="13">{title}</text>',
        f'<text x="14" y="{top + ph / 2}" transform="rotate(-90 14 {top + ph / 2})" '
        f'text-anchor="middle">{ylabel}</text>',
    ]
    for k in range(5):  # a loop over tick marks
        y = y0 + (y1 - y0) * k / 4
        parts.append(f'<text x="{left - 5}" y="{sy(y) + 4:.1f}" text-anchor="end">{y:.3g}</text>')
    for i, (name, pts) in enumerate(panels):  # a loop over panels
        px = left + i * (panel_width + gap)

        def sx(x, px=px):
            return px + panel_width * (fx(x) - x0) / (x1 - x0)

        parts.append(
            f'<rect x="{px}" y="{top}" width="{panel_width}" height="{ph}" fill="none" '
            f'stroke="#444"/><text x="{px + panel_width / 2}" y="{top - 6}" '
            f'text-anchor="middle">{name}</text>'
        )
        parts.append(
            f'<text x="{px + panel_width / 2}" y="{height - 12}" '
            f'text-anchor="middle">{xlabel}</text>'
        )
        for k in range(4):
            v = x0 + (x1 - x0) * (k + 0.5) / 4
            x = 10**v if log_x else v
            parts.append(
                f'<text x="{sx(x):.1f}" y="{top + ph + 16}" text-anchor="middle">{x:.3g}</text>'
            )
        for x, y, s, g in pts:
            parts.append(
                _marker(sx(x), sy(y), COLOURS[series.index(s) % len(COLOURS)], groups.index(g) % 3)
            )
    lx = width - legend + 10
    for i, s in enumerate(series):
        parts.append(
            f'<rect x="{lx}" y="{top + 16 * i}" width="10" height="10" '
            f'fill="{COLOURS[i % len(COLOURS)]}"/><text x="{lx + 16}" '
            f'y="{top + 16 * i + 9}">{s}</text>'
        )
    y = top + 16 * len(series) + 12
    for i, g in enumerate(groups if len(groups) > 1 else []):  # a single group needs no key
        parts.append(_marker(lx + 5, y + 16 * i + 4, "#444", i % 3))
        parts.append(f'<text x="{lx + 16}" y="{y + 16 * i + 8}">{g}</text>')
    parts.append("</svg>")
    text = "\n".join(parts)
    if path is not None:
        with open(path, "w") as f:
            f.write(text)
    return text
