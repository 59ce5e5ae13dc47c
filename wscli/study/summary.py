"""What a study found, from its Parquet file and study.json alone: the best variant per
metric, the Pareto front of the two ``pareto`` metrics, report.md and the pictures
(``pareto.png``, ``parameters.png``)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from wscli.study.metrics import metric
from wscli.study.runner import PARQUET, SPEC, STATUSES, read_rows

PARETO_PNG = "pareto.png"
PARAMETERS_PNG = "parameters.png"
REPORT_MD = "report.md"


def _sign(name: str) -> tuple[str, float]:
    """(metric, +1 maximised / -1 minimised) of a pareto entry ("-" prefix: minimised)."""
    return (name[1:], -1.0) if name.startswith("-") else (name, 1.0)


def pareto_front(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Indices of the points not dominated when both a and b are maximised."""
    order = np.lexsort((-b, -a))  # a descending, ties by b descending
    front, best = [], -np.inf
    for i in order:
        if b[i] > best:
            front.append(i)
            best = b[i]
    return np.array(sorted(front), dtype=int)


def best_per_metric(rows: list[dict], metrics: list[str]) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]
    out = {}
    for n in metrics:
        have = [r for r in ok if r.get(n) is not None and np.isfinite(r[n])]
        if not have:
            out[n] = None
            continue
        m = metric(n)
        r = (max if m.maximise else min)(have, key=lambda x: x[n])
        out[n] = r
    return out


def front_rows(rows: list[dict], pareto: list[str] | None) -> list[dict]:
    if not pareto:
        return []
    (na, sa), (nb, sb) = _sign(pareto[0]), _sign(pareto[1])
    ok = [r for r in rows if r["status"] == "ok" and r.get(na) is not None
          and r.get(nb) is not None]
    if not ok:
        return []
    a = np.array([r[na] for r in ok]) * sa
    b = np.array([r[nb] for r in ok]) * sb
    return [ok[i] for i in pareto_front(a, b)]


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.4g}"


def markdown(spec: dict, rows: list[dict]) -> str:
    params, metrics = list(spec["parameters"]), spec["metrics"]
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    walls = [r["wall_s"] for r in rows if r.get("wall_s")]
    L = [f"# Design study: {spec['name']}", "",
         f"Study file `{spec['source']}`, base design `{spec.get('base', '?')}`; "
         f"{spec['sampler']} sampling"
         + (f" of {spec['samples']} variants (seed {spec['seed']})" if spec["samples"] else "")
         + f" over {', '.join(f'`{p}`' for p in params)}; fidelity "
         + (", ".join(f"`sweep.{k}` = {v}" for k, v in spec["fidelity"].items()) or "default")
         + ".", "",
         f"{len(rows)} variants: " + ", ".join(f"{counts[s]} {s}" for s in STATUSES) + "."
         + (f" Mean wall time per variant on a worker: {np.mean(walls):.1f} s." if walls
            else ""), "", "## Parameters", "", "| parameter | min | max | points |",
         "|---|---|---|---|"]
    for p, d in spec["parameters"].items():
        L.append(f"| `{p}` | {d['min']:g} | {d['max']:g} | "
                 f"{d['points'] if spec['sampler'] == 'grid' else '-'} |")
    L += ["", "## Best variant per metric", "",
          "| metric | best | variant | " + " | ".join(f"`{p}`" for p in params) + " |",
          "|---|---|---|" + "---|" * len(params)]
    for n, r in best_per_metric(rows, metrics).items():
        m = metric(n)
        if r is None:
            L.append(f"| {n} | none | | " + " | " * len(params))
            continue
        err = r.get(f"{n}_error")
        value = _fmt(r[n]) + (f" +- {err:.2g}" if err is not None else "") + \
            (f" {m.unit}" if m.unit else "")
        if err is not None and r[n] and abs(err / r[n]) > 0.1:
            value += " (error over 10 %: a finer fidelity would tell)"
        L.append(f"| {n} ({'max' if m.maximise else 'min'}) | {value} | {r['variant']} | "
                 + " | ".join(f"{r[p]:.4g}" for p in params) + " |")
    front = front_rows(rows, spec.get("pareto"))
    if spec.get("pareto"):
        na, nb = (_sign(x)[0] for x in spec["pareto"])
        L += ["", f"## Pareto front of {spec['pareto'][0]} and {spec['pareto'][1]}", "",
              "Not dominated by any other variant (both maximised unless marked -; "
              f"`{PARETO_PNG}`):", "",
              f"| variant | {na} | {nb} | " + " | ".join(f"`{p}`" for p in params) + " |",
              "|---|---|---|" + "---|" * len(params)]
        for r in front:
            L.append(f"| {r['variant']} | {_fmt(r[na])} | {_fmt(r[nb])} | "
                     + " | ".join(f"{r[p]:.4g}" for p in params) + " |")
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        L += ["", "## Variants without metrics", "", "| variant | status | reason |",
              "|---|---|---|"]
        for r in bad[:50]:
            L.append(f"| {r['variant']} | {r['status']} | {(r['reason'] or '')[:160]} |")
        if len(bad) > 50:
            L.append(f"| ... | | {len(bad) - 50} more in `{PARQUET}` |")
    L += ["", f"Every row, with the parameters, the design hash, each metric and its error, "
              f"the status, the reason and the wall time: `{PARQUET}`. `{PARAMETERS_PNG}`: "
              f"each metric against each parameter.", ""]
    return "\n".join(L)


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def pictures(spec: dict, rows: list[dict]) -> dict[str, bytes]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = {}
    ok = [r for r in rows if r["status"] == "ok"]
    params, metrics = list(spec["parameters"]), spec["metrics"]
    if spec.get("pareto") and ok:
        na, nb = (_sign(x)[0] for x in spec["pareto"])
        pts = [r for r in ok if r.get(na) is not None and r.get(nb) is not None]
        front = front_rows(rows, spec["pareto"])
        fig, ax = plt.subplots(figsize=(6.4, 5.0), layout="constrained")
        ax.scatter([r[na] for r in pts], [r[nb] for r in pts], s=18, c="0.6",
                   label="variants")
        f = sorted(front, key=lambda r: r[na])
        ax.plot([r[na] for r in f], [r[nb] for r in f], "o-", color="tab:red", ms=6,
                label="Pareto front")
        for r in f:
            ax.annotate(str(r["variant"]), (r[na], r[nb]), fontsize=7, xytext=(3, 3),
                        textcoords="offset points")
        ax.set_xlabel(f"{spec['pareto'][0]} [{metric(na).unit or '-'}]")
        ax.set_ylabel(f"{spec['pareto'][1]} [{metric(nb).unit or '-'}]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"{spec['name']}: {len(pts)} variants, {len(front)} on the front",
                     fontsize=10)
        out[PARETO_PNG] = _png(fig)
    if ok:
        fig, axes = plt.subplots(len(metrics), len(params), squeeze=False,
                                 figsize=(3.6 * len(params), 2.8 * len(metrics)),
                                 layout="constrained")
        for i, n in enumerate(metrics):
            for j, p in enumerate(params):
                ax = axes[i, j]
                have = [r for r in ok if r.get(n) is not None]
                x = np.array([r[p] for r in have])
                y = np.array([r[n] for r in have])
                e = np.array([r.get(f"{n}_error") or 0.0 for r in have])
                ax.errorbar(x, y, yerr=e, fmt="o", ms=3, lw=0.8, color="tab:blue")
                ax.set_xlabel(p, fontsize=8)
                ax.set_ylabel(n, fontsize=8)
                ax.tick_params(labelsize=7)
                ax.grid(alpha=0.3)
        fig.suptitle(f"{spec['name']}: each metric against each parameter", fontsize=10)
        out[PARAMETERS_PNG] = _png(fig)
    return out


def write_report(out: Path) -> list[str]:
    """report.md and the pictures of OUT from study.parquet and study.json alone; returns
    the terminal summary's lines."""
    from wscli.results import atomic_write

    out = Path(out)
    spec = json.loads((out / SPEC).read_text())
    rows = read_rows(out)
    files = {REPORT_MD: markdown(spec, rows).encode(), **pictures(spec, rows)}
    for name, data in files.items():
        atomic_write(out / name, data)
    lines = [f"study {spec['name']}: {len(rows)} variants in {out}/{PARQUET}"]
    for n, r in best_per_metric(rows, spec["metrics"]).items():
        if r is not None:
            lines.append(f"  best {n}: {r[n]:.4g} (variant {r['variant']}: "
                         + ", ".join(f"{p} = {r[p]:.4g}" for p in spec["parameters"]) + ")")
    front = front_rows(rows, spec.get("pareto"))
    if front:
        lines.append(f"  Pareto front of {' and '.join(spec['pareto'])}: variants "
                     + ", ".join(str(r["variant"]) for r in front))
    lines.append("  files: " + ", ".join([PARQUET, SPEC, *files]))
    return lines
