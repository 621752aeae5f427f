"""An evaluation's report: one self-contained HTML page (plotly, its script inline, nothing
fetched) that answers the sweep's question: what it ran on (pegbot version, commit, machine,
Python, Drake), success per bin of each quantity the sweep varied with its 95% interval, the
error distributions (mm), the failures by kind, and a sortable table of every episode
(outcome, reason, errors, draws) linking each failure's scenario, recording and the command
that runs it again."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from pegbot.evaluation.episodes import EvalSpec, draw_scenario
from pegbot.evaluation.summary import wilson_interval

EXTRA = "pegbot[report]"
BINS = 5  # bins of each varied quantity, by its quantiles (fewer where its values are few)
VARIED_REL = 1e-9  # a quantity whose drawn values span less than this (relative) was not varied
COLUMNS = 3  # plots a row

# what each episode drew, as plotted: (label with its unit, value of the scenario)
DRAWS = (
    ("target ahead (m)", lambda s: s.target.x),
    ("board beside the path (m)", lambda s: s.target.lateral),
    ("hole height (m)", lambda s: s.target.height),
    ("board turned (deg)", lambda s: np.degrees(s.target.yaw)),
    ("light intensity", lambda s: s.light_intensity),
    ("pixel noise (grey levels)", lambda s: s.pixel_noise),
    ("depth noise (mm)", lambda s: 1000 * s.depth_noise_m),
    ("servo play (deg)", lambda s: np.degrees(s.flaws.servo_backlash_rad)),
    ("PCA9685 oscillator scale", lambda s: s.flaws.oscillator_scale),
    ("track slip", lambda s: s.flaws.track_slip),
    ("heading drift (deg/m)", lambda s: np.degrees(s.flaws.heading_drift_rad_per_m)),
    ("largest joint offset (deg)", lambda s: np.degrees(np.max(np.abs(s.joint_offsets)))),
    ("largest camera offset (mm)", lambda s: 1000 * np.max(np.abs(s.camera_offset))),
    ("largest camera rotation (deg)", lambda s: np.degrees(np.max(np.abs(s.camera_rotation)))),
    ("room lights", lambda s: len(s.room.lights)),
    ("light on the board's face", lambda s: face_light(s)),
    ("coldest light (K)", lambda s: max(light.kelvin or 6500.0 for light in s.room.lights)),
    ("print gloss", lambda s: s.room.gloss),
    ("clutter on the board", lambda s: sum(i.surface == "board" for i in s.clutter.items)),
    ("clutter on the wall", lambda s: sum(i.surface == "wall" for i in s.clutter.items)),
    ("wall behind the board (m)", lambda s: s.clutter.wall_gap_m),
    ("print scale", lambda s: s.printed.scale),
    ("print curl (deg)", lambda s: np.degrees(s.printed.curl_rad)),
)


def face_light(s) -> float:
    """The light falling on the board's face: each light's intensity times the cosine of
    its incidence on the face (a lamp's from its position to the hole), times the drawn
    brightness (Drake's units: 1 = a unit light along the normal)."""
    n = -np.asarray(s.axis_W())
    total = 0.0
    for light in s.room.lights:
        if light.kind == "camera":  # along the view, which faces the board
            total += light.intensity
            continue
        if light.kind == "window":
            d = np.asarray(light.direction, float)
            to_light = -d / np.linalg.norm(d)
        else:
            to_light = np.asarray(light.position_m) - s.p_WH()
            to_light /= np.linalg.norm(to_light)
        total += light.intensity * max(0.0, float(n @ to_light))
    return total * s.light_intensity


def have_plotly() -> bool:
    try:
        import plotly  # noqa: F401
    except ImportError:
        return False
    return True


def drawn(spec: EvalSpec, episodes: list[dict]) -> dict[str, np.ndarray]:
    """Each quantity the sweep varied (DRAWS' labels) and its value in each episode; those it
    held fixed left out."""
    scenarios = [draw_scenario(spec, e["episode"]) for e in episodes]
    out = {}
    for label, value in DRAWS:
        x = np.array([float(value(sc)) for sc in scenarios])
        if len(x) > 1 and np.ptp(x) > VARIED_REL * max(1.0, float(np.max(np.abs(x)))):
            out[label] = x
    return out


def bins_of(x: np.ndarray, ok: np.ndarray) -> list[dict]:
    """Success in BINS bins of x by its quantiles: each bin's range, its episodes, successes
    and the rate's 95% Wilson interval."""
    edges = np.unique(np.quantile(x, np.linspace(0.0, 1.0, BINS + 1)))
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, max(len(edges) - 2, 0))
    out = []
    for b in range(max(len(edges) - 1, 1)):
        sel = which == b
        n, k = int(sel.sum()), int(ok[sel].sum())
        if n == 0:
            continue
        lo, hi = wilson_interval(k, n)
        out.append({"lo": float(x[sel].min()), "hi": float(x[sel].max()), "n": n, "k": k, "ci": (lo, hi)})
    return out


def _bins_figure(varied: dict[str, np.ndarray], ok: np.ndarray):
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    rows = -(-len(varied) // COLUMNS)
    fig = make_subplots(
        rows=rows,
        cols=COLUMNS,
        subplot_titles=list(varied),
        vertical_spacing=0.32 / rows + 0.06,
        horizontal_spacing=0.08,
    )
    for k, x in enumerate(varied.values()):
        r, c = divmod(k, COLUMNS)
        bins = bins_of(x, ok)
        rate = [100 * b["k"] / b["n"] for b in bins]
        fig.add_trace(
            go.Bar(
                x=[f"{b['lo']:.3g}" if b["lo"] == b["hi"] else f"{b['lo']:.3g}–{b['hi']:.3g}" for b in bins],
                y=rate,
                error_y={
                    "type": "data",
                    "symmetric": False,
                    "array": [100 * b["ci"][1] - v for b, v in zip(bins, rate, strict=True)],
                    "arrayminus": [v - 100 * b["ci"][0] for b, v in zip(bins, rate, strict=True)],
                },
                marker_color=["#2ca02c" if b["k"] == b["n"] else "#d62728" for b in bins],
                text=[f"{b['k']}/{b['n']}" for b in bins],
                textposition="outside",
                cliponaxis=False,
                showlegend=False,
                hovertemplate="%{x}: %{text} succeeded<extra></extra>",
            ),
            row=r + 1,
            col=c + 1,
        )
        fig.update_yaxes(range=[0, 118], tickvals=[0, 50, 100], ticksuffix="%", row=r + 1, col=c + 1)
        fig.update_xaxes(tickangle=0, tickfont={"size": 10}, row=r + 1, col=c + 1)
    fig.update_annotations(font_size=12)
    fig.update_layout(
        height=230 * rows + 90,
        title="Success per bin of each quantity the sweep varied (95% interval; bins by quantile)",
        margin={"t": 90, "b": 40},
    )
    return fig


def _errors_figure(summary: dict):
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(
        rows=1, cols=2, subplot_titles=["hole estimate error (mm)", "lateral error at depth (mm)"]
    )
    for c, key in enumerate(("hole_estimate", "insertion")):
        data = 1000 * np.array(summary["errors_m"][key], dtype=float)
        fig.add_trace(
            go.Histogram(x=data, nbinsx=30, marker_color="#1f77b4", showlegend=False), row=1, col=c + 1
        )
        fig.update_yaxes(title_text="episodes", tickformat="d", rangemode="tozero", row=1, col=c + 1)
        if data.size:  # a margin either side, so that no tick label sits in the axes' corner
            pad = 0.06 * max(float(np.ptp(data)), 1e-3)
            fig.update_xaxes(range=[float(data.min()) - pad, float(data.max()) + pad], row=1, col=c + 1)
    fig.update_yaxes(dtick=max(1, -(-len(summary["errors_m"]["insertion"]) // 40)))
    fig.update_layout(height=340, title="Error distributions")
    return fig


def _failures_figure(summary: dict):
    import plotly.graph_objects as go

    kinds = sorted(summary["failures"].items(), key=lambda kv: -kv[1])
    fig = go.Figure(
        go.Bar(x=[n for _, n in kinds], y=[k for k, _ in kinds], orientation="h", marker_color="#d62728")
    )
    fig.update_xaxes(tickformat="d", dtick=max(1, -(-max(n for _, n in kinds) // 10)))
    fig.update_yaxes(automargin=True)
    fig.update_layout(height=max(220, 60 + 40 * len(kinds)), title="Failures by kind", xaxis_title="episodes")
    return fig


def _cell(value, sort=None) -> str:
    key = "" if sort is None else f' data-sort="{html.escape(str(sort))}"'
    return f"<td{key}>{value}</td>"


def _episode_table(episodes: list[dict], varied: dict[str, np.ndarray]) -> str:
    """Every episode, one row: outcome, reason, the errors (mm), each varied draw, its files
    and the command that runs it again; a click on a column's head sorts by it."""
    heads = ["episode", "outcome", "reason", "hole estimate error (mm)", "lateral error (mm)", *varied]
    heads += ["files", "run it again"]
    rows = []
    for i, e in enumerate(episodes):
        files = e.get("files", {})
        links = " ".join(
            f'<a href="{html.escape(path)}">{html.escape(Path(path).name)}</a>' for path in files.values()
        )
        cells = [
            _cell(e["episode"], e["episode"]),
            _cell("succeeded" if e["success"] else "<b>failed</b>", int(e["success"])),
        ]
        cells.append(_cell(html.escape(str(e["reason"] or ""))))
        for key in ("hole_estimate_error_m", "insertion_error_m"):
            v = e.get(key)
            cells.append(_cell("" if v is None else f"{1000 * v:.2f}", "" if v is None else v))
        cells += [_cell(f"{x[i]:.4g}", x[i]) for x in varied.values()]
        cells += [_cell(links), _cell(f"<code>{html.escape(e.get('reproduce', ''))}</code>")]
        rows.append(f"<tr class='{'ok' if e['success'] else 'failed'}'>" + "".join(cells) + "</tr>")
    head = "".join(f"<th onclick='sortBy(this)'>{html.escape(h)}</th>" for h in heads)
    return f"<table id='episodes'><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


SORT_SCRIPT = """<script>
function sortBy(th) {
  const table = th.closest('table'), body = table.tBodies[0];
  const col = Array.from(th.parentNode.children).indexOf(th);
  const up = th.dataset.up !== '1'; th.dataset.up = up ? '1' : '0';
  const key = (row) => { const c = row.children[col]; const v = c.dataset.sort ?? c.textContent;
    const f = parseFloat(v); return isNaN(f) ? v : f; };
  Array.from(body.rows).sort((a, b) => { const x = key(a), y = key(b);
    return (x < y ? -1 : x > y ? 1 : 0) * (up ? 1 : -1); }).forEach((r) => body.appendChild(r));
}
</script>"""


def report_html(spec: EvalSpec, summary: dict) -> str:
    """The report page (self-contained: plotly's script inline, once)."""
    import plotly.io as pio

    episodes = summary["episodes_detail"]
    varied = drawn(spec, episodes)
    ok = np.array([bool(e["success"]) for e in episodes])
    figures = ([_bins_figure(varied, ok)] if varied else []) + [_errors_figure(summary)]
    if summary["failures"]:
        figures.append(_failures_figure(summary))
    parts = [
        pio.to_html(f, full_html=False, include_plotlyjs=(i == 0), default_width="100%")
        for i, f in enumerate(figures)
    ]
    lo, hi = summary["ci95"]
    v = summary["versions"]
    options = (
        f"seed {spec.seed}, joint offsets up to {spec.joint_offset_max_rad} rad, camera offsets up to "
        f"{spec.camera_offset_max_m} m, rotations up to {spec.camera_rotation_max_rad} rad"
        + (", calibrated first" if spec.calibrate else "")
        + (", through the firmware" if spec.firmware else "")
        + (f", serial line noise up to {spec.fault_rate:g} per byte" if spec.fault_rate > 0 else "")
    )
    made = ", ".join(f"{k} {v[k]}" for k in ("pegbot", "commit", "python", "drake", "machine") if k in v)
    head = (
        f"<h1>pegbot eval: {summary['successes']}/{summary['episodes']} succeeded "
        f"({100 * summary['success_rate']:.1f}%, 95% CI {100 * lo:.1f}-{100 * hi:.1f}%)</h1>"
        f"<p>{html.escape(options)}; approach {html.escape(spec.approach)}</p>"
        f"<p class='made'>{html.escape(made)}</p>"
    )
    if not varied:
        head += "<p>The sweep varied no drawn quantity: no success per bin to show.</p>"
    style = (
        "<style>body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:3px 6px;text-align:left;font-size:13px}"
        "th{cursor:pointer;background:#f3f3f3}tr.failed td{background:#fdecec}"
        ".made{color:#555;font-size:13px}</style>"
    )
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>pegbot eval</title>{style}</head><body>"
        + head
        + "".join(parts)
        + f"<h2>Episodes ({summary['episodes']}; a click on a column sorts it)</h2>"
        + _episode_table(episodes, varied)
        + SORT_SCRIPT
        + "</body></html>"
    )
