"""The run directory's front page, ``index.html``: one file that opens the whole run.

It shows the summary's figures as a table (nested groups flattened to
``group.key``, a list of records such as the pushes as a table of its own),
the recording (``recording.html``, embedded in a frame, with a link that
opens it alone), every plot (``*.png``) and links to the raw files. It
refers to its neighbours by relative paths only and fetches nothing, so it
works from ``file://`` offline and keeps working when the directory is
copied.
"""

import html
import json
import math
from pathlib import Path

INDEX = "index.html"
RECORDING = "recording.html"
RAW_FILES = ("summary.json", "scenario.yaml", "log.npz")

_STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1400px; }
h1 { margin-bottom: 0.2em; }
.verdict { font-size: 1.1em; margin: 0.3em 0 1em 0; }
.verdict .ok { color: #17703a; font-weight: bold; }
.verdict .bad { color: #b0191e; font-weight: bold; }
table { border-collapse: collapse; margin: 0.5em 0 1.2em 0; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
table.records { font-size: 0.9em; }
table.records th { max-width: 9em; overflow-wrap: anywhere; }
td.num { text-align: right; font-family: monospace; }
iframe { width: 100%; height: 65vh; border: 1px solid #aaa; }
figure { display: inline-block; margin: 0 1em 1em 0; }
figure img { max-width: 640px; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
"""


def format_value(value) -> str:
    """A figure as a person reads it: 4 significant digits, booleans as yes/no."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value) or math.isinf(value):
            return str(value)
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if value is None:
        return "-"
    return str(value)


def _is_records(value) -> bool:
    return isinstance(value, list) and len(value) > 0 and all(isinstance(v, dict) for v in value)


def flatten(summary: dict, prefix: str = "") -> tuple[list[tuple[str, object]], list[tuple[str, list[dict]]]]:
    """(rows, record tables) of a summary: each scalar or list of numbers as
    a ``(key, value)`` row (nested dicts as ``group.key``), each list of
    records (e.g. ``pushes``) as ``(key, records)``."""
    rows, tables = [], []
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            sub_rows, sub_tables = flatten(value, f"{name}.")
            rows += sub_rows if sub_rows or sub_tables else [(name, "-")]
            tables += sub_tables
        elif _is_records(value):
            tables.append((name, value))
        else:
            rows.append((name, value))
    return rows, tables


def _cell(value) -> str:
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    return f'<td class="num">{html.escape(format_value(value))}</td>' if number else \
        f"<td>{html.escape(format_value(value))}</td>"


def _records_table(name: str, records: list[dict]) -> str:
    columns = []
    for r in records:
        columns += [k for k in r if k not in columns]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in ["#", *columns])
    body = "".join("<tr>" + _cell(i) + "".join(_cell(r.get(c)) for c in columns) + "</tr>"
                   for i, r in enumerate(records))
    return f'<h3>{html.escape(name)}</h3>\n<table class="records" id="table-{html.escape(name)}">' \
           f"<tr>{head}</tr>{body}</table>"


def _verdict(summary: dict) -> str:
    parts = []
    if "fell" in summary:
        fell = bool(summary["fell"])
        parts.append(f'<span class="{"bad" if fell else "ok"}">{"fell" if fell else "did not fall"}</span>')
    for key in ("duration_s", "realtime_factor"):
        if isinstance(summary.get(key), (int, float)):
            parts.append(f"{key} {format_value(float(summary[key]))}")
    return " &middot; ".join(parts)


def render(summary: dict, plots: list[str], has_recording: bool, raw_files: list[str]) -> str:
    """The page's HTML for ``summary`` (summary.json's content), the plot
    files and the raw files of the directory (names relative to it)."""
    title = f"{summary.get('scenario', 'run')} ({summary.get('controller', '?')})"
    rows, tables = flatten({k: v for k, v in summary.items() if k != "plots"})
    figure_rows = "".join(f"<tr><th>{html.escape(k)}</th>{_cell(v)}</tr>" for k, v in rows)
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>", f'<div class="verdict">{_verdict(summary)}</div>',
        '<nav><a href="#recording">recording</a> &middot; <a href="#figures">figures</a> &middot; '
        '<a href="#plots">plots</a> &middot; <a href="#files">files</a></nav>',
        '<h2 id="recording">Recording</h2>',
    ]
    if has_recording:
        parts += [
            f'<p><a href="{RECORDING}" target="_blank">open the recording on its own</a> '
            "(Meshcat: drag to turn, scroll to zoom; <i>Open Controls</i> &gt; Animations plays and scrubs "
            "it; Scene &gt; markers shows or hides the contact forces, CoM, support polygon, footsteps, "
            "swing path, pushes and mode)</p>",
            # ``data-loaded`` says in the DOM that the page loaded (checked by a headless browser test).
            f'<iframe src="{RECORDING}" title="Meshcat recording" onload="this.dataset.loaded = 1"></iframe>',
        ]
    else:
        parts.append("<p>No recording in this run (outputs.recording: false, or a hardware run).</p>")
    parts += [
        '<h2 id="figures">Figures</h2>',
        f'<table id="figures-table"><tr><th>figure</th><th>value</th></tr>{figure_rows}</table>',
        *[_records_table(name, records) for name, records in tables],
    ]
    parts.append('<h2 id="plots">Plots</h2>')
    if plots:
        parts += [f'<figure><a href="{html.escape(p)}"><img class="plot" src="{html.escape(p)}" alt="{html.escape(p)}" '
                  'onload="this.dataset.loaded = this.naturalWidth"></a>'
                  f"<figcaption>{html.escape(p)}</figcaption></figure>" for p in plots]
    else:
        parts.append("<p>No plots in this run.</p>")
    parts.append('<h2 id="files">Files</h2><ul>')
    parts += [f'<li><a href="{html.escape(f)}">{html.escape(f)}</a></li>' for f in raw_files]
    parts += ["</ul>", "</body></html>", ""]
    return "\n".join(parts)


def write_run_page(out: Path) -> Path:
    """Writes ``out/index.html`` from what the run directory holds:
    summary.json, the plots (the summary's ``plots`` first, then any other
    ``*.png``, e.g. snapshots), recording.html. Returns its path."""
    out = Path(out)
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    listed = [p for p in summary.get("plots", []) if (out / p).exists()]
    plots = listed + sorted(p.name for p in out.glob("*.png") if p.name not in listed)
    raw = [f for f in RAW_FILES if (out / f).exists()]
    page = out / INDEX
    page.write_text(render(summary, plots, (out / RECORDING).exists(), raw))
    return page
