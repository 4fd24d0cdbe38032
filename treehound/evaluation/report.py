"""The report of a suite run: success rates with error bars, tables, a comparison, plots.

Why: "sequential succeeded 17 times out of 20" says little until it says how sure that is.
Each rate comes with its 95 % Wilson score interval (right at 0 and n, unlike the normal
approximation), and a comparison of two runs says whether a difference in success rate
is more than luck with Fisher's exact test (exact at the small counts suites have). Both come
from ``scipy.stats``. Success rates are over the episodes whose world has a goal; false
successes (the mission declared success anywhere but at the goal, or where there is none)
count over all episodes. Times to goal are the robot-clock seconds of successful episodes.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence

import numpy as np
import scipy.stats

#: z of a two-sided 95 % interval.
Z95 = 1.959963984540054
#: A p-value under this marks a difference as significant. p-values exactly 1/20 (there are
#: such tables: [[0, 2], [19, 4]]) come out of scipy's sum one rounding below it, hence the margin.
SIGNIFICANT_BELOW = 0.05 * (1 - 1e-9)


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (``scipy.stats.binomtest``).

    Args:
        successes: successes, 0 <= successes <= n.
        n: trials (0 gives the uninformative ``(0, 1)``).
        z: the normal quantile of the two-sided interval (1.96 for 95 %); it is the
            confidence level ``erf(z / sqrt(2))`` that scipy is given, so z up to about 8.

    Returns:
        ``(low, high)`` in [0, 1], exactly 0 at 0/n and exactly 1 at n/n.

    Raises:
        ValueError: successes outside [0, n].
    """
    if not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes}/{n}")
    if n == 0:
        return 0.0, 1.0
    ci = scipy.stats.binomtest(successes, n).proportion_ci(confidence_level=math.erf(z / math.sqrt(2.0)),
                                                           method="wilson")
    return max(0.0, float(ci.low)), min(1.0, float(ci.high))


def fisher_exact(a: int, n_a: int, b: int, n_b: int) -> float:
    """Two-sided p-value of Fisher's exact test that two success rates are the same
    (``scipy.stats.fisher_exact`` on the table ``[[a, n_a - a], [b, n_b - b]]``).

    Args:
        a: successes of the first run.
        n_a: trials of the first run.
        b: successes of the second run.
        n_b: trials of the second run.

    Returns:
        The p-value in [0, 1] (1.0 when either run has no trials).
    """
    if n_a == 0 or n_b == 0:
        return 1.0
    table = [[a, n_a - a], [b, n_b - b]]
    return min(1.0, float(scipy.stats.fisher_exact(table, alternative="two-sided").pvalue))


def percentile(values: Sequence[float], q: float) -> Optional[float]:
    """The q-th percentile (linear interpolation), or None for no values."""
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else None


def group_key(record: dict[str, Any]) -> str:
    """The pattern a record counts under: its suite coordinate, else what the tree called itself."""
    if record.get("pattern") is not None:
        return str(record["pattern"])
    return str((record.get("summary") or {}).get("pattern", "custom"))


def stats(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The figures of one group of records (see the module docstring for the definitions)."""
    ran = [r for r in records if r.get("outcome") != "error"]
    with_goal = [r for r in ran if r.get("has_goal")]
    wins = [r for r in with_goal if r["outcome"] == "success"]
    low, high = wilson_interval(len(wins), len(with_goal))
    times = [r["summary"]["sim_time_s"] for r in wins]
    summaries = [r["summary"] for r in ran]
    return {
        "episodes": len(records), "errors": len(records) - len(ran),
        "with_goal": len(with_goal), "successes": len(wins),
        "success_rate": len(wins) / len(with_goal) if with_goal else None,
        "wilson_low": low if with_goal else None, "wilson_high": high if with_goal else None,
        "false_successes": sum(r["outcome"] == "false_success" for r in ran),
        "timeouts": sum(r["outcome"] == "timeout" for r in ran),
        "no_goal": len(ran) - len(with_goal),
        "refused": sum(r["outcome"] in ("failure", "timeout") for r in ran if not r.get("has_goal")),
        "median_time_s": percentile(times, 50), "p90_time_s": percentile(times, 90),
        "median_vlm_calls": percentile([s.get("vlm_calls", 0) for s in summaries], 50),
        "median_detector_calls": percentile([s.get("detector_calls", 0) for s in summaries], 50),
        "times_s": times,
    }


def grouped(records: Iterable[dict[str, Any]], by_family: bool = False) -> dict[tuple[str, ...], list[dict]]:
    """Records grouped by pattern (and world family), in first-seen order."""
    groups: dict[tuple[str, ...], list[dict]] = {}
    for record in records:
        key = (group_key(record), str(record.get("family"))) if by_family else (group_key(record),)
        groups.setdefault(key, []).append(record)
    return groups


def _num(value: Optional[float], digits: int = 1) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _rate(s: dict[str, Any]) -> str:
    if s["success_rate"] is None:
        return "–"
    return f"{100 * s['success_rate']:.0f} % ({s['successes']}/{s['with_goal']})"


def _interval(s: dict[str, Any]) -> str:
    if s["success_rate"] is None:
        return "–"
    return f"{100 * s['wilson_low']:.0f}–{100 * s['wilson_high']:.0f} %"


TABLE_HEADER = ("| pattern | episodes | success | 95 % Wilson | false succ. | timeouts | refused (no goal) "
                "| t to goal median / p90 (s) | VLM calls (median) | detector calls (median) | errors |")


def table(records: Sequence[dict[str, Any]], by_family: bool = False) -> str:
    """The Markdown table of a run: one row per pattern (or per pattern and world family)."""
    header = TABLE_HEADER if not by_family else TABLE_HEADER.replace("| pattern |", "| pattern | family |", 1)
    lines = [header, "|" + " --- |" * (header.count("|") - 1)]
    for key, group in grouped(records, by_family).items():
        s = stats(group)
        refused = f"{s['refused']}/{s['no_goal']}" if s["no_goal"] else "–"
        cells = list(key) + [str(s["episodes"]), _rate(s), _interval(s), str(s["false_successes"]),
                             str(s["timeouts"]), refused,
                             f"{_num(s['median_time_s'])} / {_num(s['p90_time_s'])}",
                             _num(s["median_vlm_calls"], 0), _num(s["median_detector_calls"], 0), str(s["errors"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown_report(records: Sequence[dict[str, Any]], title: str, command: Optional[str] = None) -> str:
    """The whole report: per pattern, per pattern and family, and the errors (if any)."""
    parts = [f"# {title}", ""]
    if command:
        parts += [f"Made by: `{command}`", ""]
    versions = next((r.get("versions") for r in records if r.get("versions")), None)
    if versions:
        parts += ["Versions: " + ", ".join(f"{k} {v}" for k, v in sorted(versions.items())), ""]
    parts += ["## Per pattern", "", table(records), ""]
    if len({r.get("family") for r in records}) > 1:
        parts += ["## Per pattern and world family", "", table(records, by_family=True), ""]
    errors = [r for r in records if r.get("outcome") == "error"]
    if errors:
        parts += ["## Errors", ""] + [f"- `{r['key']}`: {r.get('error')}" for r in errors] + [""]
    parts += ["Success: over episodes whose world has a goal, 95 % Wilson score interval. False successes and "
              "timeouts: over all episodes. Times: robot-clock seconds of successful episodes.", ""]
    return "\n".join(parts)


def compare(records_a: Sequence[dict[str, Any]], records_b: Sequence[dict[str, Any]],
            name_a: str = "this run", name_b: str = "other") -> str:
    """A Markdown table of the difference between two runs, per pattern both have.

    The p-value is Fisher's exact test on the success counts (episodes with a goal);
    ``yes`` marks p < 0.05.
    """
    ga, gb = grouped(records_a), grouped(records_b)
    lines = [f"| pattern | success {name_a} | success {name_b} | difference (points) | p (Fisher) | significant "
             f"| false succ. {name_a} / {name_b} |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for key in [k for k in ga if k in gb] + [k for k in gb if k not in ga]:
        if key not in ga:
            lines.append(f"| {key[0]} | – | {_rate(stats(gb[key]))} | – | – | – | – |")
            continue
        sa, sb = stats(ga[key]), stats(gb[key])
        if sa["success_rate"] is None or sb["success_rate"] is None:
            diff, p = "–", None
        else:
            diff = f"{100 * (sa['success_rate'] - sb['success_rate']):+.0f}"
            p = fisher_exact(sa["successes"], sa["with_goal"], sb["successes"], sb["with_goal"])
        lines.append(f"| {key[0]} | {_rate(sa)} | {_rate(sb)} | {diff} | {_num(p, 3)} | "
                     f"{'–' if p is None else ('yes' if p < SIGNIFICANT_BELOW else 'no')} | "
                     f"{sa['false_successes']} / {sb['false_successes']} |")
    for key in ga:
        if key not in gb:
            lines.append(f"| {key[0]} | {_rate(stats(ga[key]))} | – | – | – | – | – |")
    return "\n".join(lines)


def plot(records: Sequence[dict[str, Any]], out: Path, title: str) -> list[Path]:
    """``success.png`` (success rate and its interval per pattern) and ``time_to_goal.png``
    (the distribution of times to goal per pattern). Headless: matplotlib's Agg backend,
    its bundled DejaVu font.

    Returns:
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [(key[0], stats(group)) for key, group in grouped(records).items()]
    groups = [(name, s) for name, s in groups if s["with_goal"]]
    written: list[Path] = []
    if not groups:
        return written
    names = [name for name, _ in groups]
    rates = np.array([100 * s["success_rate"] for _, s in groups])
    # Clipped: at 0/n or n/n the interval's end equals the rate up to rounding, and matplotlib refuses a -1e-15.
    low = np.maximum(0.0, rates - np.array([100 * s["wilson_low"] for _, s in groups]))
    high = np.maximum(0.0, np.array([100 * s["wilson_high"] for _, s in groups]) - rates)
    fig, ax = plt.subplots(figsize=(1.4 * len(names) + 2.5, 3.6), dpi=110)
    ax.bar(names, rates, color="#4C72B0", alpha=0.85)
    ax.errorbar(names, rates, yerr=[low, high], fmt="none", ecolor="black", capsize=5)
    for i, (_, s) in enumerate(groups):
        ax.text(i, 2, f"{s['successes']}/{s['with_goal']}", ha="center", va="bottom", color="white", fontsize=9)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success (%), 95 % Wilson interval")
    ax.set_title(title)
    fig.tight_layout()
    written.append(out / "success.png")
    fig.savefig(written[-1])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(1.4 * len(names) + 2.5, 3.6), dpi=110)
    data = [s["times_s"] or [float("nan")] for _, s in groups]
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(range(1, len(names) + 1), names)
    for i, times in enumerate(data, start=1):
        jitter = np.linspace(-0.12, 0.12, len(times)) if len(times) > 1 else [0.0]
        ax.scatter(np.full(len(times), i) + jitter, times, s=8, alpha=0.5, color="#DD8452")
    ax.set_ylabel("time to goal (robot s, successes)")
    ax.set_title(title)
    fig.tight_layout()
    written.append(out / "time_to_goal.png")
    fig.savefig(written[-1])
    plt.close(fig)
    return written
