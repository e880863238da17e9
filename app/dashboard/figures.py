"""Plotly figures built on the server from plain data; the page embeds each as JSON and plotly.js draws it.

Every function returns a figure dict (`{"data": [...], "layout": {...}}`). Bars carry their counts in
`customdata` ([successes, total]) so the hover text and the browser tests read the same numbers."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime, timedelta

import plotly.graph_objects as go

from app.dashboard.embeddings import PAIRS_MAX, Hierarchy
from app.dashboard.queries import EPOCH, HourTally

METHOD_COLOURS = {"irmkg": "#1f6fb4", "rule": "#e8710a", "explicit": "#7b7b7b"}
PALETTE = ("#1f6fb4", "#e8710a", "#2a9d3a", "#c62828", "#7b3fa0", "#8d5a2b", "#d6409f", "#5f6b7a")
RATE_HOVER = "%{x} · %{fullData.name}<br>success %{y:.1f}% (%{customdata[0]}/%{customdata[1]})<extra></extra>"


def _layout(**extra) -> dict:
    base = {"margin": {"l": 48, "r": 12, "t": 28, "b": 44}, "height": 320, "autosize": True,
            "legend": {"orientation": "h", "x": 0, "y": 1.02, "yanchor": "bottom"}, "paper_bgcolor": "rgba(0,0,0,0)",
            "plot_bgcolor": "rgba(0,0,0,0)", "font": {"family": "system-ui, sans-serif", "size": 12}}
    return {**base, **extra}


def _figure(traces: list, **layout) -> dict:
    return go.Figure(data=traces, layout=_layout(**layout)).to_plotly_json()


def _rate(tally: dict) -> float | None:
    return round(100 * tally["success"] / tally["total"], 1) if tally["total"] else None


def rate_bars(groups: dict[str, dict[str, dict]], categories: Sequence[str], *, x_title: str) -> dict:
    """Grouped bars of success rate (%) per category (x) and method (one trace each).
    `groups[method][category] = {"success": n, "total": n}`."""
    traces = []
    for method, by_category in groups.items():
        xs = [c for c in categories if c in by_category]
        tallies = [by_category[c] for c in xs]
        traces.append(go.Bar(name=method, x=xs, y=[_rate(t) for t in tallies],
                             customdata=[[t["success"], t["total"]] for t in tallies],
                             text=[f"{t['success']}/{t['total']}" for t in tallies], textposition="auto",
                             marker_color=METHOD_COLOURS.get(method), hovertemplate=RATE_HOVER))
    return _figure(traces, barmode="group", yaxis={"title": "success (%)", "range": [0, 105]},
                   xaxis={"title": x_title, "type": "category", "categoryorder": "array", "categoryarray": list(categories)})


def bucket_of(span: timedelta) -> tuple[timedelta, str]:
    """Hourly buckets for up to two days of history, daily ones beyond."""
    return (timedelta(hours=1), "hour") if span <= timedelta(days=2) else (timedelta(days=1), "day")


def over_time(hours: Sequence[HourTally]) -> tuple[dict, str]:
    """Success rate (%) per time bucket and method, from hourly tallies oldest first (`bucket_of` their span
    picks hours or days); returns the figure and the bucket's name."""
    if not hours:
        return _figure([], xaxis={"title": "time (UTC)"}, yaxis={"title": "success (%)", "range": [0, 105]}), "hour"
    size, name = bucket_of(hours[-1].start - hours[0].start)
    tallies: dict[str, dict[datetime, list[int]]] = {}
    for h in hours:
        start = EPOCH + (h.start - EPOCH) // size * size
        t = tallies.setdefault(h.method, {}).setdefault(start, [0, 0])
        t[0] += h.success
        t[1] += h.total
    traces, starts = [], sorted({start for buckets in tallies.values() for start in buckets})
    for method, buckets in sorted(tallies.items()):
        xs = sorted(buckets)
        traces.append(go.Scatter(name=method, x=[x.isoformat() for x in xs],
                                 y=[round(100 * buckets[x][0] / buckets[x][1], 1) for x in xs],
                                 customdata=[buckets[x] for x in xs], mode="lines+markers",
                                 line={"color": METHOD_COLOURS.get(method)}, hovertemplate=RATE_HOVER))
    span = [(starts[0] - size / 2).isoformat(), (starts[-1] + size / 2).isoformat()]  # one bucket still reads as a time
    # The y range starts a little below 0 so that the "0" label clears the first time label beneath it.
    return _figure(traces, xaxis={"title": f"time (UTC), per {name}", "type": "date", "range": span},
                   yaxis={"title": "success (%)", "range": [-6, 105], "tickvals": [0, 20, 40, 60, 80, 100]}), name


def failure_reasons(groups: dict[str, dict[str, int]]) -> dict:
    """Horizontal bars stacked by method: how many failures each reason caused.
    `groups[method][reason] = count`."""
    reasons = sorted({r for by_reason in groups.values() for r in by_reason},
                     key=lambda r: -sum(g.get(r, 0) for g in groups.values()))
    traces = [go.Bar(name=method, y=[r for r in reasons if r in by_reason], x=[by_reason[r] for r in reasons if r in by_reason],
                     orientation="h", marker_color=METHOD_COLOURS.get(method),
                     hovertemplate="%{y} · %{fullData.name}: %{x} failure(s)<extra></extra>")
              for method, by_reason in groups.items()]
    return _figure(traces, barmode="stack", xaxis={"title": "failures"},
                   yaxis={"type": "category", "automargin": True, "autorange": "reversed"},
                   height=max(220, 60 + 28 * len(reasons)))


def loss_curves(curves: Sequence[tuple[str, Sequence[Sequence[float]]]]) -> dict:
    """One line per training run: (name, [[step, loss], ...])."""
    traces = [go.Scatter(name=name, x=[p[0] for p in curve], y=[p[1] for p in curve], mode="lines",
                         line={"color": PALETTE[i % len(PALETTE)]},
                         hovertemplate="%{fullData.name}<br>step %{x}: loss %{y:.4f}<extra></extra>")
              for i, (name, curve) in enumerate(curves)]
    # the legend names the run even when there is one (plotly hides a single trace's legend)
    return _figure(traces, xaxis={"title": "training step"}, yaxis={"title": "loss (Eq. 7–8)"}, showlegend=True)


def counts(values: dict[str, int], *, x_title: str, colour: str = "#1f6fb4", added: dict[str, int] | None = None) -> dict:
    """Bars of counts per name (Tables 1–2), in the given order; `added`: a second series (a time window's)."""
    names = list(values)
    traces = [go.Bar(name="in the graph", x=names, y=[values[n] for n in names], marker_color=colour,
                     hovertemplate="%{x}: %{y}<extra></extra>")]
    if added is not None:
        traces.append(go.Bar(name="added in the time range", x=names, y=[added.get(n, 0) for n in names],
                             marker_color="#e8710a", hovertemplate="%{x}: %{y} added<extra></extra>"))
    return _figure(traces, barmode="group", xaxis={"title": x_title, "type": "category", "tickangle": -35,
                                                  "automargin": True}, yaxis={"title": "count"},
                   showlegend=added is not None)


VIEWS = ("entities", "dimensions")


def _circle(name: str, radius: float, colour: str) -> go.Scatterpolar:
    return go.Scatterpolar(name=name, r=[radius] * 73, theta=list(range(0, 361, 5)), mode="lines", hoverinfo="skip",
                           line={"color": colour, "dash": "dash", "width": 1.5})


def embeddings(h: Hierarchy, view: str = "entities") -> dict:
    """Fig. 3 as concentric circles. `entities`: the parent and each child as one point (radius = RMS
    modulus, angle = mean phase) with dashed circles at the parent's and the children's mean level.
    `dimensions` (the paper's): every embedding dimension of the parent and of the first children as a
    point at angle = phase_i, radius = |modulus_i|."""
    p = h.parent
    if view == "dimensions":
        traces = [go.Scatterpolar(
            name=f"{e.name} (rms |m| {e.rms_modulus:.3f})", r=e.radius, theta=e.theta_deg, mode="markers",
            marker={"size": 7 if i == 0 else 5, "color": "#111111" if i == 0 else PALETTE[(i - 1) % len(PALETTE)],
                    "symbol": "diamond" if i == 0 else "circle", "opacity": 0.85},
            hovertemplate=f"{e.name}<br>phase %{{theta:.1f}}°, |modulus| %{{r:.4f}}<extra></extra>")
            for i, e in enumerate([p, *h.children[:PAIRS_MAX]])]
    else:
        kids = h.children
        traces = [go.Scatterpolar(name=f"{p.name} (rms |m| {p.rms_modulus:.3f})", r=[p.rms_modulus],
                                  theta=[p.mean_theta_deg], text=[p.name], mode="markers",
                                  marker={"size": 12, "color": "#111111", "symbol": "diamond"},
                                  hovertemplate="%{text}<br>rms |modulus| %{r:.4f}, mean phase %{theta:.1f}°<extra></extra>")]
        if kids:
            traces.append(go.Scatterpolar(
                name=f"{len(kids)} {'child' if len(kids) == 1 else 'children'} (mean rms |m| {h.children_rms:.3f})",
                r=[c.rms_modulus for c in kids], theta=[c.mean_theta_deg for c in kids], text=[c.name for c in kids],
                mode="markers", marker={"size": 8, "color": PALETTE[0], "opacity": 0.8},
                hovertemplate="%{text}<br>rms |modulus| %{r:.4f}, mean phase %{theta:.1f}°<extra></extra>"))
            traces.append(_circle("children's level", h.children_rms, PALETTE[0]))
        traces.append(_circle(f"{p.name}'s level", p.rms_modulus, "#111111"))
    return _figure(traces, height=420, margin={"l": 24, "r": 24, "t": 24, "b": 24},
                   polar={"radialaxis": {"angle": 90, "tickangle": 90, "tickfont": {"size": 10}, "rangemode": "tozero"},
                          "angularaxis": {"direction": "counterclockwise", "rotation": 0}},
                   legend={"orientation": "h", "x": 0, "y": -0.08, "yanchor": "top", "font": {"size": 11}})
