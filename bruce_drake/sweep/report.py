"""What a sweep leaves in DIR: the table, the studies' figures and plots, ``index.html``.

``results.parquet`` / ``results.csv``  one row per sample: inputs, status, error, times, every figure
``max_push.csv``                       per point, direction and push time: the largest impulse recovered,
                                       its CoM speed and the LIPM capture bound
``monte_carlo.csv``                    per random axis and bin of its values: samples and success rate
``*.png``                              the polar push map; success rate per axis; histograms
``index.html``                         all of it on one page (relative links only: works offline)
"""

import csv
import html
import math
from pathlib import Path

import numpy as np

from bruce_drake.plotting import pyplot, save_figure
from bruce_drake.run_page import format_value

RESULTS = "results"
MC_BINS = 5

_STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1400px; }
table { border-collapse: collapse; margin: 0.5em 0 1.2em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
td.num { text-align: right; font-family: monospace; }
.ok { color: #17703a; font-weight: bold; } .bad { color: #b0191e; font-weight: bold; }
figure { display: inline-block; margin: 0 1em 1em 0; }
figure img { max-width: 640px; border: 1px solid #ddd; }
"""


def rows_of(records: list[dict]) -> tuple[list[str], list[dict]]:
    """The table's columns (inputs and bookkeeping first, then the figures
    in order of first appearance) and one flat row per record."""
    rows, columns = [], []
    for r in records:
        row = {k: v for k, v in r.items() if k != "figures"}
        row.update(r.get("figures") or {})
        rows.append(row)
        columns += [k for k in row if k not in columns]
    for row in rows:
        for k, v in row.items():  # one type per column: every number a float
            if isinstance(v, int) and not isinstance(v, bool):
                row[k] = float(v)
    return columns, rows


def write_table(out: Path, columns: list[str], rows: list[dict], name: str = RESULTS) -> list[str]:
    """``name.parquet`` and ``name.csv``; a column mixing kinds (a figure
    a string in one row, a number in another) becomes strings."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    arrays = {}
    for c in columns:
        values = [row.get(c) for row in rows]
        try:
            arrays[c] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[c] = pa.array([None if v is None else str(v) for v in values], type=pa.string())
    arrow = pa.table(arrays) if arrays else pa.table({"key": pa.array([], pa.string())})
    pq.write_table(arrow, out / f"{name}.parquet")
    pacsv.write_csv(arrow, out / f"{name}.csv")
    return [f"{name}.parquet", f"{name}.csv"]


def read_table(path: Path) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def _write_csv(path: Path, rows: list[dict]) -> None:
    columns = []
    for r in rows:
        columns += [k for k in r if k not in columns]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, columns)
        w.writeheader()
        w.writerows(rows)


def push_map_plot(out: Path, results: list[dict], title: str, point_labels: dict | None = None) -> str:
    """Polar plots of the recoverable impulse and its CoM speed per
    direction, with the LIPM capture bound; one line per point (labelled
    by ``point_labels``: index -> text) and push time."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, subplot_kw={"projection": "polar"}, figsize=(12, 6.5))
    groups = {}
    for r in results:
        groups.setdefault((r["point"], r["push_time_s"]), []).append(r)
    bounds_drawn = set()
    for (point, t), items in sorted(groups.items()):
        items = sorted(items, key=lambda r: r["direction_deg"])
        theta = np.radians([r["direction_deg"] for r in items] + [items[0]["direction_deg"]])
        close = items + items[:1]
        where = (point_labels or {}).get(point, "")
        label = f"push at {t:g} s" + (f", {where}" if where else "")
        axes[0].plot(theta, [r["max_recovered_impulse_ns"] for r in close], "o-", label=label)
        axes[1].plot(theta, [r["com_speed_m_s"] for r in close], "o-", label="_" + label)
        bound = tuple(round(r["lipm_bound_impulse_ns"], 6) for r in items)
        if bound not in bounds_drawn:
            bounds_drawn.add(bound)
            tag = "LIPM capture bound" + (f" ({where})" if where and len(bounds_drawn) > 1 else "")
            axes[0].plot(theta, [r["lipm_bound_impulse_ns"] for r in close], "k--", label=tag)
            axes[1].plot(theta, [r["lipm_bound_speed_m_s"] for r in close], "k--", label="_" + tag)
    axes[0].set_title("largest impulse recovered [N s]")
    axes[1].set_title("its CoM speed, impulse / mass [m/s]")
    fig.legend(loc="lower center", ncol=3, fontsize=8)
    fig.subplots_adjust(bottom=0.2)
    save_figure(fig, out / "push_map.png", title)
    return "push_map.png"


def success_by_axis(rows: list[dict], columns: list[str]) -> list[dict]:
    """Per random axis, ``MC_BINS`` bins of equal width over the values drawn
    (or one per value of a choice): samples and the share that passed."""
    out = []
    for c in columns:
        values = [(r.get(c), bool(r.get("passed"))) for r in rows if r.get(c) is not None]
        if not values:
            continue
        numeric = all(isinstance(v, float) for v, _ in values)
        if numeric:
            lo, hi = min(v for v, _ in values), max(v for v, _ in values)
            edges = np.linspace(lo, hi, MC_BINS + 1) if hi > lo else np.array([lo, lo])
            for b in range(len(edges) - 1):
                last = b == len(edges) - 2
                inside = [p for v, p in values if edges[b] <= v and (v <= edges[b + 1] if last else v < edges[b + 1])]
                out.append({"axis": c, "from": float(edges[b]), "to": float(edges[b + 1]), "samples": len(inside),
                            "success_rate": (sum(inside) / len(inside)) if inside else None})
        else:
            for value in sorted({str(v) for v, _ in values}):
                inside = [p for v, p in values if str(v) == value]
                out.append({"axis": c, "from": value, "to": value, "samples": len(inside),
                            "success_rate": sum(inside) / len(inside)})
    return out


def success_plot(out: Path, bins: list[dict], title: str) -> str | None:
    axes_names = list(dict.fromkeys(b["axis"] for b in bins))
    if not axes_names:
        return None
    plt = pyplot()
    fig, axes = plt.subplots(1, len(axes_names), figsize=(4 * len(axes_names), 3.5), squeeze=False)
    for ax, name in zip(axes[0], axes_names):
        items = [b for b in bins if b["axis"] == name]
        labels = [f"{format_value(b['from'])}-{format_value(b['to'])}" if b["from"] != b["to"] else str(b["from"])
                  for b in items]
        rates = [100 * b["success_rate"] if b["success_rate"] is not None else 0 for b in items]
        ax.bar(range(len(items)), rates)
        for i, b in enumerate(items):
            ax.text(i, 2, f"n={b['samples']}", ha="center", fontsize=7)
        ax.set_xticks(range(len(items)), labels, rotation=30, fontsize=7)
        ax.set_ylim(0, 105)
        ax.set_xlabel(name)
        ax.set_ylabel("passed [%]")
        ax.grid(True, axis="y")
    save_figure(fig, out / "success_by_axis.png", title)
    return "success_by_axis.png"


def histogram_plots(out: Path, rows: list[dict], figures: list[str], title: str) -> list[str]:
    written = []
    plt = pyplot()
    for name in figures:
        data = [(r.get(name), bool(r.get("passed"))) for r in rows]
        data = [(v, p) for v, p in data if isinstance(v, float) and math.isfinite(v)]
        if not data:
            continue
        fig, ax = plt.subplots(figsize=(6, 3.5))
        bins = np.histogram_bin_edges([v for v, _ in data], bins=min(30, max(5, len(data) // 4)))
        ax.hist([[v for v, p in data if p], [v for v, p in data if not p]], bins=bins, stacked=True,
                label=["passed", "did not pass"], color=["#2a8a4a", "#c0392b"])
        ax.set_xlabel(name)
        ax.set_ylabel("samples")
        ax.legend()
        file = f"hist_{name.replace('.', '_')}.png"
        save_figure(fig, out / file, f"{title}: {name}")
        written.append(file)
    return written


def _cell(value) -> str:
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    text = html.escape(format_value(value))
    return f'<td class="num">{text}</td>' if number else f"<td>{text}</td>"


def table(rows: list[dict], columns: list[str] | None = None, table_id: str = "") -> str:
    if not rows:
        return "<p>none</p>"
    columns = columns or list(dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(_cell(r.get(c)) for c in columns) + "</tr>" for r in rows)
    return f'<table id="{table_id}"><tr>{head}</tr>{body}</table>'


def write_page(out: Path, name: str, facts: dict, sections: list[tuple[str, str]], plots: list[str],
               files: list[str]) -> Path:
    """``out/index.html``: the facts, each section (title, HTML), the plots and the files."""
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>sweep {html.escape(name)}</title><style>{_STYLE}</style></head><body>",
             f"<h1>sweep {html.escape(name)}</h1>",
             table([{"figure": k, "value": v} for k, v in facts.items()], ["figure", "value"], "facts")]
    for title, body in sections:
        parts += [f"<h2>{html.escape(title)}</h2>", body]
    parts.append("<h2>Plots</h2>")
    parts += [f'<figure><a href="{html.escape(p)}"><img src="{html.escape(p)}" alt="{html.escape(p)}"></a>'
              f"<figcaption>{html.escape(p)}</figcaption></figure>" for p in plots] or ["<p>none</p>"]
    parts.append("<h2>Files</h2><ul>")
    parts += [f'<li><a href="{html.escape(f)}">{html.escape(f)}</a></li>' for f in files]
    parts += ["</ul></body></html>", ""]
    page = out / "index.html"
    page.write_text("\n".join(parts))
    return page


def write_csv(path: Path, rows: list[dict]) -> None:
    _write_csv(path, rows)
