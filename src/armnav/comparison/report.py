"""The comparison's files: compare.json, compare.csv, compare.png, scenario.toml.

All are staged and moved into the folder together (:class:`armnav.present.output_folders.OutputFolder`: a
temporary name, then a rename; nothing half-written). ``read_poses`` reads the poses back from a
``compare.csv``, so any row can be rerun on its own.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from ..support.errors import ScenarioError
from ..support.text import short

OUTPUTS = ("compare.json", "compare.csv", "compare.png", "scenario.toml")
CSV_FIXED = ["method", "pose"]
CSV_FACTS = ["reached", "time_to_target", "path_length", "compute_s", "min_clearance", "min_margin",
             "landmarks_visited", "failure"]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def csv_text(comparison) -> str:
    n = comparison.n_links
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIXED + [f"q{i + 1}" for i in range(n)] + CSV_FACTS)
    for r in comparison.rows:
        w.writerow([r.method, r.pose] + [repr(v) for v in r.q] + [_cell(getattr(r, k)) for k in CSV_FACTS])
    return buf.getvalue()


def read_poses(path, n: int) -> list[tuple[int, tuple]]:
    """The distinct (pose, q1..qn) of a compare.csv, in pose order."""
    shown = short(str(path))
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"`poses_from`: cannot read {shown}: {getattr(exc, 'strerror', None) or exc}") from None
    reader = csv.DictReader(io.StringIO(text))
    rows = list(reader)
    need = ["pose"] + [f"q{i + 1}" for i in range(n)]
    if not rows:   # an empty file, or a header alone: nothing to take, whatever its columns
        raise ScenarioError(f"`poses_from` {shown} has no rows")
    head = reader.fieldnames or []
    for col in need:
        if col not in head:
            raise ScenarioError(f"`poses_from` {shown} has no column {col!r} (a compare.csv of a {n}-link arm "
                                f"has pose, q1..q{n})")
    if f"q{n + 1}" in head:
        raise ScenarioError(f"`poses_from` {shown} is for a longer arm (it has a column 'q{n + 1}'); this arm has "
                            f"{n} links")
    out = {}
    for line, row in enumerate(rows, start=2):
        try:
            i = int(row["pose"])
            q = tuple(float(row[c]) for c in need[1:])
        except (TypeError, ValueError):
            raise ScenarioError(f"`poses_from` {shown} line {line}: pose and q1..q{n} must be numbers") from None
        if i < 0 or not all(math.isfinite(v) for v in q):
            raise ScenarioError(f"`poses_from` {shown} line {line}: pose must be >= 0 and q finite")
        if i in out and out[i] != q:
            raise ScenarioError(f"`poses_from` {shown} line {line}: pose {i} has two different q")
        out[i] = q
    if not out:
        raise ScenarioError(f"`poses_from` {shown} has no rows")
    return sorted(out.items())


def _fmt(v, spec=".3g", none="-"):
    return none if v is None else format(v, spec)


def table(comparison) -> str:
    """The per-method table as Markdown (what the docs page shows)."""
    lines = ["| method | reached | success (95% Wilson) | median time to target | median path length | "
             "min clearance | median compute [s] | setup [s] |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, s in comparison.methods.items():
        lo, hi = s["wilson"]
        lines.append(f"| `{name}` | {s['reached']}/{s['runs']} | {s['success_rate']:.0%} ({lo:.0%}-{hi:.0%}) | "
                     f"{_fmt(s['median_time_to_target'], '.4g')} | {_fmt(s['median_path_length'], '.4g')} | "
                     f"{_fmt(s['min_clearance'], '.3g')} | {_fmt(s['median_compute_s'], '.3g')} | "
                     f"{s['setup_s']:.3g} |")
    return "\n".join(lines)


def figure(comparison):
    """compare.png: success rate with its interval, compute time per run, time to target."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = list(comparison.methods)
    x = range(len(names))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), constrained_layout=True)
    s = [comparison.methods[m] for m in names]
    rate = [v["success_rate"] for v in s]
    lo = [max(0.0, r - v["wilson"][0]) for r, v in zip(rate, s)]   # rounding: 1 - (1 - 1e-17) < 0
    hi = [max(0.0, v["wilson"][1] - r) for r, v in zip(rate, s)]
    ax = axes[0]
    ax.bar(x, rate, color="tab:blue", alpha=0.7)
    ax.errorbar(x, rate, yerr=[lo, hi], fmt="none", ecolor="black", capsize=4)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate (95% Wilson interval)")
    ax.set_title("success")
    by = {m: [r for r in comparison.rows if r.method == m] for m in names}
    ax = axes[1]
    data = [[max(r.compute_s, 1e-6) for r in by[m]] for m in names]
    ax.boxplot(data, positions=list(x), widths=0.6)
    ax.set_yscale("log")
    ax.set_ylabel("compute time per run [s] (after set-up)")
    ax.set_title("compute time")
    ax = axes[2]
    for k, m in enumerate(names):
        ttt = [r.time_to_target for r in by[m] if r.time_to_target is not None]
        ax.plot([k] * len(ttt), ttt, "o", alpha=0.5)
        if ttt:
            ax.hlines(sorted(ttt)[len(ttt) // 2], k - 0.3, k + 0.3, color="black")
    ax.set_ylabel("time to target (simulated), reached runs")
    ax.set_title("time to target")
    for ax in axes:
        ax.set_xticks(list(x))
        ax.set_xticklabels(names, rotation=20)
        ax.set_xlim(-0.6, len(names) - 0.4)
    return fig


def write(comparison, out, *, plots: bool = True, inputs=(), force: bool = False) -> list[str]:
    """Stage and commit the files in ``out`` (owned as every command owns its folder: its
    ``inputs``, the files it read, are never written over nor removed; a file armnav did not
    write there is refused unless ``force``)."""
    from ..support.files import json_text, write_text
    from ..present.output_folders import OutputFolder
    names = OUTPUTS if plots else tuple(n for n in OUTPUTS if n != "compare.png")
    with OutputFolder(out, "compare", names=names, inputs=inputs, force=force) as folder:
        write_text(folder.path("compare.json"), json_text(comparison.summary()))
        write_text(folder.path("compare.csv"), csv_text(comparison))
        write_text(folder.path("scenario.toml"),
                   "# The scenario LbCS ran in `armnav compare` (t_final and the speed limit applied, timing\n"
                   f"# {comparison.settings['lbcs_timing']!r}; every method ran at max_joint_speed = "
                   f"{comparison.settings['max_joint_speed']}).\n"
                   + comparison.scenario.to_toml())
        if plots:
            import matplotlib.pyplot as plt
            fig = figure(comparison)
            fig.savefig(folder.path("compare.png"), dpi=110)
            plt.close(fig)
        return folder.commit()
