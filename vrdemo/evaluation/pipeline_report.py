"""The `make demo` report: one offline HTML page of the whole pipeline's results."""

from __future__ import annotations

import base64
import html
from pathlib import Path


def _img(path: Path) -> str:
    if not path.is_file():
        return ""
    return f'<img alt="{html.escape(path.name)}" src="data:image/png;base64,{base64.b64encode(path.read_bytes()).decode()}">'


def _md_table(markdown: str) -> str:
    """The eval.md table (header, rule, one row) as HTML."""
    rows = [line for line in markdown.splitlines() if line.startswith("|")]
    if len(rows) < 3:
        return f"<pre>{html.escape(markdown)}</pre>"

    def cells(row: str) -> list[str]:
        return [c.strip() for c in row.strip("|").split("|")]

    head = "".join(f"<th>{html.escape(c)}</th>" for c in cells(rows[0]))
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells(r)) + "</tr>" for r in rows[2:]
    )
    caption = html.escape(markdown.splitlines()[0])
    return f"<p class='small'>{caption}</p><table><tr>{head}</tr>{body}</table>"


def write_pipeline_report(
    out: Path, datasets: dict, dataset_reports: list[Path], runs: dict, evals: dict
) -> Path:
    """runs: stage -> RunReport; evals: name -> EvalReport."""
    parts = ["<h2>Datasets</h2><ul>"]
    for stage, path in datasets.items():
        parts.append(f"<li>{stage}: <code>{html.escape(str(path))}</code></li>")
    parts.append(
        "</ul><p>Reports: "
        + ", ".join(f'<a href="{html.escape(p.name)}">{html.escape(p.name)}</a>' for p in dataset_reports)
        + "</p>"
    )
    parts.append(
        "<h2>Training</h2><table><tr><th>stage</th><th>version</th><th>steps</th><th>minutes</th><th>BC pretraining accuracy (held out)</th><th>evaluation (seed 1241)</th></tr>"
    )
    for stage, r in runs.items():
        acc = r.pretrain.get("pretrain/val_accuracy")
        parts.append(
            f"<tr><td>{stage}</td><td><code>{html.escape(str(r.version))}</code></td><td>{r.steps:,}</td><td>{r.wall_s / 60:.1f}</td>"
            f"<td>{'' if acc is None else f'{acc:.1%}'}</td><td>{r.eval_success:.1%}</td></tr>"
        )
    parts.append("</table>")
    for stage, r in runs.items():
        parts.append(
            f"<h3>{stage} stage: success of training episodes</h3>{_img(Path(r.version) / 'training_curve.png')}"
        )
    parts.append("<h2>Evaluation (the paper's protocol)</h2>")
    for name, report in evals.items():
        parts.append(f"<h3>{html.escape(name)}</h3>{_md_table(report.markdown())}")
    page = f"""<!doctype html><html lang="en"><head><meta charset="utf-8"><title>vrdemo demo</title>
<style>body {{ font-family: system-ui, sans-serif; margin: 24px; max-width: 1100px; color: #222; }}
table {{ border-collapse: collapse; margin: 8px 0 16px; font-size: 14px; }} td, th {{ border: 1px solid #ccc; padding: 3px 8px; }}
.small {{ color: #666; font-size: 13px; }} img {{ max-width: 100%; }}</style></head><body>
<h1>vrdemo: the pipeline on the shipped samples</h1>
<p class="small">Small budgets (make demo); docs/training.md and docs/benchmarks.md have the full runs.</p>
{"".join(parts)}</body></html>"""
    path = out / "index.html"
    tmp = path.with_name(".index.html.part")
    tmp.write_text(page)
    tmp.replace(path)
    return path
