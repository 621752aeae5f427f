"""An evaluation's report: one self-contained HTML page (plotly, its script inline, nothing
fetched) with success against each drawn flaw and offset, the error distributions (mm), the
failures by kind, and one row per failed episode linking its scenario, its recording and
the command that runs it again."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from pegbot.evaluation.episodes import EvalSpec, draw_scenario

EXTRA = "pegbot[report]"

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
)


def have_plotly() -> bool:
    try:
        import plotly  # noqa: F401
    except ImportError:
        return False
    return True


def _draws_figure(spec: EvalSpec, episodes: list[dict]):
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    cols = 4
    rows = -(-len(DRAWS) // cols)
    fig = make_subplots(rows=rows, cols=cols, subplot_titles=[d[0] for d in DRAWS], vertical_spacing=0.09)
    scenarios = [draw_scenario(spec, e["episode"]) for e in episodes]
    ok = np.array([bool(e["success"]) for e in episodes])
    rng = np.random.default_rng(0)  # the strips' vertical jitter only
    jitter = rng.uniform(-0.15, 0.15, len(episodes))
    for k, (_, value) in enumerate(DRAWS):
        x = np.array([float(value(s)) for s in scenarios])
        r, c = divmod(k, cols)
        for flag, name, colour in ((True, "succeeded", "#2ca02c"), (False, "failed", "#d62728")):
            sel = ok == flag
            fig.add_trace(
                go.Scatter(
                    x=x[sel],
                    y=(1.0 if flag else 0.0) + jitter[sel],
                    mode="markers",
                    marker={"color": colour, "size": 6, "opacity": 0.7},
                    name=name,
                    legendgroup=name,
                    showlegend=k == 0,
                    text=[f"episode {e['episode']}" for e, s in zip(episodes, sel, strict=True) if s],
                ),
                row=r + 1,
                col=c + 1,
            )
        fig.update_yaxes(
            tickvals=[0, 1], ticktext=["failed", "succeeded"], range=[-0.5, 1.5], row=r + 1, col=c + 1
        )
    fig.update_layout(height=260 * rows, title="Success against what each episode drew", margin={"t": 80})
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
        fig.update_yaxes(title_text="episodes", row=1, col=c + 1)
    fig.update_layout(height=340, title="Error distributions")
    return fig


def _failures_figure(summary: dict):
    import plotly.graph_objects as go

    kinds = sorted(summary["failures"].items(), key=lambda kv: -kv[1])
    fig = go.Figure(
        go.Bar(x=[n for _, n in kinds], y=[k for k, _ in kinds], orientation="h", marker_color="#d62728")
    )
    fig.update_layout(
        height=max(220, 60 + 40 * len(kinds)),
        title="Failures by kind",
        xaxis_title="episodes",
        margin={"l": 420},
    )
    return fig


def _failure_rows(episodes: list[dict]) -> str:
    rows = []
    for e in episodes:
        if e["success"]:
            continue
        files = e.get("files", {})
        links = " ".join(
            f'<a href="{html.escape(path)}">{html.escape(Path(path).name)}</a>' for path in files.values()
        )
        err = e.get("insertion_error_m")
        rows.append(
            f"<tr><td>{e['episode']}</td><td>{html.escape(str(e['reason']))}</td>"
            f"<td>{'' if err is None else f'{1000 * err:.2f}'}</td><td>{links}</td>"
            f"<td><code>{html.escape(e.get('reproduce', ''))}</code></td></tr>"
        )
    if not rows:
        return "<p>No episode failed.</p>"
    return (
        "<table><tr><th>episode</th><th>reason</th><th>lateral error (mm)</th><th>files</th>"
        "<th>run it again</th></tr>" + "".join(rows) + "</table>"
    )


def report_html(spec: EvalSpec, summary: dict) -> str:
    """The report page (self-contained: plotly's script inline, once)."""
    import plotly.io as pio

    episodes = summary["episodes_detail"]
    figures = [_draws_figure(spec, episodes), _errors_figure(summary)]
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
    head = (
        f"<h1>pegbot eval: {summary['successes']}/{summary['episodes']} succeeded "
        f"({100 * summary['success_rate']:.1f}%, 95% CI {100 * lo:.1f}-{100 * hi:.1f}%)</h1>"
        f"<p>{html.escape(options)}; approach {html.escape(spec.approach)}; Python {v['python']}, "
        f"Drake {v['drake']}</p>"
    )
    style = (
        "<style>body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:3px 6px;text-align:left;font-size:13px}</style>"
    )
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>pegbot eval</title>{style}</head><body>"
        + head
        + "".join(parts)
        + "<h2>Failed episodes</h2>"
        + _failure_rows(episodes)
        + "</body></html>"
    )
