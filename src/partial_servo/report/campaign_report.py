"""A campaign's robustness report: report.json, report.md and figures, from its results table.

Per variant (``report.json["variants"][name]``): ``trials`` (runs that ran: refusals apart),
``successes`` (converged), ``success_rate`` = successes / trials, ``success_ci95`` (Wilson's
score interval, z = 1.959964), ``looks`` (``median``, ``p90``, ``p95``, ``max`` of the
look-and-move steps to convergence over the successful trials; percentiles by numpy's default
linear interpolation), ``floor_median`` (the median of results.csv's ``floor``, the information
floor, over the trials that ran and have one), ``looks_over_floor`` (the median of looks / floor
over the successful trials with a floor: 1 is as few looks as any estimator could need; None
without such a trial), ``crashes``, ``nan_results``, ``refusals``; for the robot cell also
``joint_limits`` (runs with joint-limit failures, their count, the smallest joint-limit margin's
min, p5 and median over the runs, the runs that came within NEAR_LIMIT_RAD of a limit). ``paired``: for every two
variants, on the trials both ran: how many both / only the first / only the second solved,
the difference of success rates, McNemar's exact two-sided p-value on the discordant pairs,
and the median and mean of the paired difference of looks where both converged. ``failures``:
every failed run (not converged, crash, NaN) with a one-line reproducer. ``throughput``: the
folder's sessions (``timing.json``, :func:`partial_servo.campaign.throughput.session_throughput`:
workers, runs, runs per second, per worker, the workers' busy fraction) and the ``latest``.

Figures: ``looks_cdf.png`` (the empirical distribution of looks per variant),
``joint_limits.png`` (the robot cell only: each run's smallest distance of a joint to its limit,
its empirical distribution per variant), ``by_parameter.png`` (success rate and median looks per
variant against each drawn scalar and
vector component, named by the task's pose labels, seeds left out, in equal-count bins; a grid
of COLUMNS parameters a row, one colour per variant, one legend), ``failures.png`` (failed runs
per variant and kind), drawn on ``Figure`` objects with their own Agg canvas
(:mod:`partial_servo.report.canvas`). Every file is written through a temporary sibling renamed
into place.
"""

import json
import math
import os

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from partial_servo.campaign.runner import TABLE, read_table
from partial_servo.campaign.throughput import read_timing
from partial_servo.files.output_folders import add_to_manifest, staged_file
from partial_servo.report.canvas import new_figure, save_png, subplots

Z95 = 1.959963984540054
BINS = 5
# Parameters a row of by_parameter.png (each a pair of panels: success rate above, looks below).
COLUMNS = 3


def wilson_interval(successes, trials, z=Z95):
    """Wilson's score interval [low, high] of a binomial proportion; [0, 1] with no trial."""
    if trials == 0:
        return [0.0, 1.0]
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return [max(0.0, centre - half), min(1.0, centre + half)]


def mcnemar_exact(only_first, only_second):
    """McNemar's exact two-sided p-value: the discordant pairs against Binomial(n, 1/2)."""
    n = only_first + only_second
    if n == 0:
        return 1.0
    k = min(only_first, only_second)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def _float(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _flag(text):
    return text in ("1", "True", "true")


# A run "passes near a joint limit" when some joint comes within this much of one [rad].
NEAR_LIMIT_RAD = 0.05


def variant_statistics(rows):
    """The statistics of one variant's rows (see the module's docstring)."""
    ran = [r for r in rows if r["status"] != "refused"]
    successes = [r for r in ran if r["status"] == "ok" and _flag(r["converged"])]
    looks = np.array([_float(r["looks"]) for r in successes])
    floors = np.array([_float(r.get("floor", "")) for r in ran])
    ratios = np.array([_float(r["looks"]) / _float(r.get("floor", "")) for r in successes])
    floors, ratios = floors[np.isfinite(floors)], ratios[np.isfinite(ratios)]
    stats = {
        "trials": len(ran),
        "successes": len(successes),
        "success_rate": len(successes) / len(ran) if ran else None,
        "success_ci95": wilson_interval(len(successes), len(ran)),
        "looks": (
            {
                "median": float(np.median(looks)),
                "p90": float(np.percentile(looks, 90)),
                "p95": float(np.percentile(looks, 95)),
                "max": float(np.max(looks)),
            }
            if looks.size
            else None
        ),
        "floor_median": float(np.median(floors)) if floors.size else None,
        "looks_over_floor": float(np.median(ratios)) if ratios.size else None,
        "crashes": sum(r["status"] == "crash" for r in rows),
        "nan_results": sum(r["status"] == "nan" for r in rows),
        "refusals": sum(r["status"] == "refused" for r in rows),
    }
    margins = np.array([_float(r.get("min_joint_limit_margin_rad", "")) for r in ran])
    margins = margins[np.isfinite(margins)]
    if margins.size:  # the robot cell: its arm's joint limits
        failures = [_float(r.get("joint_limit_failures", "")) for r in ran]
        stats["joint_limits"] = {
            "runs_with_failures": int(sum(f > 0 for f in failures if np.isfinite(f))),
            "failures": int(sum(f for f in failures if np.isfinite(f))),
            "margin_min_rad": float(np.min(margins)),
            "margin_p5_rad": float(np.percentile(margins, 5)),
            "margin_median_rad": float(np.median(margins)),
            "runs_within_near_limit": int(np.sum(margins < NEAR_LIMIT_RAD)),
        }
    return stats


def paired_statistics(by_variant, first, second):
    """Paired comparison of two variants on the trials both ran."""
    a = {int(r["trial"]): r for r in by_variant[first] if r["status"] != "refused"}
    b = {int(r["trial"]): r for r in by_variant[second] if r["status"] != "refused"}
    common = sorted(set(a) & set(b))

    def solved(row):
        return row["status"] == "ok" and _flag(row["converged"])

    both = [t for t in common if solved(a[t]) and solved(b[t])]
    only_a = sum(solved(a[t]) and not solved(b[t]) for t in common)
    only_b = sum(solved(b[t]) and not solved(a[t]) for t in common)
    difference = np.array([_float(a[t]["looks"]) - _float(b[t]["looks"]) for t in both])
    n = len(common)
    return {
        "first": first,
        "second": second,
        "trials": n,
        "both_succeeded": len(both),
        "only_first": only_a,
        "only_second": only_b,
        "success_rate_difference": (only_a - only_b) / n if n else None,
        "mcnemar_p": mcnemar_exact(only_a, only_b),
        "looks_difference_median": float(np.median(difference)) if difference.size else None,
        "looks_difference_mean": float(np.mean(difference)) if difference.size else None,
    }


def reproducer(scenario_path, row, paths, variant_overrides):
    """``partial-servo simulate FILE --set PATH=VALUE ...`` of one run (its draws, then the
    variant's overrides)."""
    sets = [(path, row[path]) for path in paths]
    sets += [(path, json.dumps(value)) for path, value in variant_overrides.items()]
    words = " ".join(f"--set '{path}={value}'" for path, value in sets)
    return f"partial-servo simulate {os.path.relpath(scenario_path)} {words}"


def campaign_report(campaign, out):
    """The report dict of the campaign folder ``out`` (rows of trials < campaign.trials)."""
    rows, _ = read_table(os.path.join(out, TABLE))
    rows = [r for r in rows if int(r["trial"]) < campaign.trials]
    by_variant = {name: [r for r in rows if r["variant"] == name] for name in campaign.variants}
    names = list(campaign.variants)
    sessions = read_timing(out)
    failures = []
    for r in rows:
        if r["status"] in ("crash", "nan") or (r["status"] == "ok" and not _flag(r["converged"])):
            failures.append(
                {
                    "trial": int(r["trial"]),
                    "variant": r["variant"],
                    "status": r["status"],
                    "error": r["error"],
                    "reproducer": reproducer(
                        campaign.scenario_path, r, list(campaign.distributions), campaign.variants[r["variant"]]
                    ),
                }
            )
    return {
        "campaign": os.path.relpath(campaign.path),
        "scenario": os.path.relpath(campaign.scenario_path),
        "seed": campaign.seed,
        "trials": campaign.trials,
        "runs": len(rows),
        "complete": len(rows) == campaign.trials * len(names),
        "variants": {name: variant_statistics(by_variant[name]) for name in names},
        "paired": [paired_statistics(by_variant, a, b) for i, a in enumerate(names) for b in names[i + 1 :]],
        "failures": failures,
        "throughput": {"sessions": sessions, "latest": sessions[-1] if sessions else None},
    }


def _markdown(report):
    lines = [
        f"# Campaign {report['campaign']}",
        "",
        f"Base scenario `{report['scenario']}`, seed {report['seed']}, {report['trials']} trials, "
        f"{report['runs']} runs{'' if report['complete'] else ' (incomplete: rerun the command to resume)'}.",
        "",
        "Floor: the information floor, the fewest looks any estimator could need from each trial's views "
        "(results.csv's `floor`); looks / floor: the median ratio over the successful trials with a floor.",
        "",
        "| variant | trials | successes | success rate | 95 % CI | looks median | p90 | p95 | max | floor median "
        "| looks / floor | crashes | NaN | refused |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in report["variants"].items():
        looks = s["looks"] or {}
        rate = "-" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f} %"
        low, high = s["success_ci95"]
        lines.append(
            f"| {name} | {s['trials']} | {s['successes']} | {rate} | [{100 * low:.1f}, {100 * high:.1f}] % | "
            + " | ".join(f"{looks[k]:g}" if k in looks else "-" for k in ("median", "p90", "p95", "max"))
            + " | "
            + " | ".join("-" if s[k] is None else f"{s[k]:.3g}" for k in ("floor_median", "looks_over_floor"))
            + f" | {s['crashes']} | {s['nan_results']} | {s['refusals']} |"
        )
    joint_limits = {name: s["joint_limits"] for name, s in report["variants"].items() if "joint_limits" in s}
    if joint_limits:
        lines += [
            "",
            f"The arm's joint limits (results.csv's `joint_limit_failures`, `min_joint_limit_margin_rad`: "
            f"the smallest distance of a joint to its limit over the run; near: within {NEAR_LIMIT_RAD} rad).",
            "",
            "| variant | runs with joint-limit failures | failures | margin min [rad] | p5 | median "
            "| runs near a limit |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, j in joint_limits.items():
            lines.append(
                f"| {name} | {j['runs_with_failures']} | {j['failures']} | {j['margin_min_rad']:.3f} | "
                f"{j['margin_p5_rad']:.3f} | {j['margin_median_rad']:.3f} | {j['runs_within_near_limit']} |"
            )
    if report["paired"]:
        lines += [
            "",
            "Paired (same draws): solved by both / only the first / only the second, McNemar's exact p, "
            "and the median paired difference of looks (first - second) where both converged.",
            "",
            "| first | second | both | only first | only second | p | looks difference (median) |",
            "|---|---|---|---|---|---|---|",
        ]
        for p in report["paired"]:
            median = "-" if p["looks_difference_median"] is None else f"{p['looks_difference_median']:g}"
            lines.append(
                f"| {p['first']} | {p['second']} | {p['both_succeeded']} | {p['only_first']} | "
                f"{p['only_second']} | {p['mcnemar_p']:.3g} | {median} |"
            )
    latest = (report.get("throughput") or {}).get("latest")
    if latest and latest.get("runs_per_s"):
        lines += [
            "",
            f"Throughput (the latest session): {latest['runs']} runs on {latest['workers']} workers at "
            f"{latest['runs_per_s']:.3g} runs per second ({latest['runs_per_s_per_worker']:.3g} per worker), "
            f"the workers busy {100 * latest['busy_fraction']:.0f} % of the {latest['span_s']:.1f} s from the "
            "first run's start to the last one's end (timing.json).",
        ]
    lines += ["", f"## Failures ({len(report['failures'])})", ""]
    for f in report["failures"][:50]:
        why = f" ({f['error']})" if f["error"] else ""
        lines.append(
            f"- trial {f['trial']}, {f['variant']}: {f['status'] if f['status'] != 'ok' else 'not converged'}"
            f"{why}: `{f['reproducer']}`"
        )
    if len(report["failures"]) > 50:
        lines.append(f"- ... and {len(report['failures']) - 50} more in report.json")
    return "\n".join(lines) + "\n"


# Vector parameters whose components are the task's pose entries (their names: maths.pose_labels).
POSE_VECTORS = ("task.p0", "task.desired_pose")


def _component_names(campaign, path, size):
    """The names of a drawn vector's ``size`` components: the task's pose labels for
    :data:`POSE_VECTORS` (``task.p0 X [m]`` ..., the leading ``position_size`` entries in
    metres), else ``path[i]``."""
    maths = getattr(getattr(campaign.base, "task", None), "maths", None)
    if path in POSE_VECTORS and maths is not None and len(maths.pose_labels) == size:
        return [
            f"{path} {label}" + (" [m]" if i < maths.position_size else "") for i, label in enumerate(maths.pose_labels)
        ]
    return [f"{path}[{i}]" for i in range(size)]


def _is_seed(campaign, path):
    """A seed (``!Seed``, or a path ending in ``.seed``): an integer name of a noise stream,
    not a parameter to plot results against."""
    return campaign.distributions[path].kind == "Seed" or path.rsplit(".", 1)[-1] == "seed"


def _scalar_columns(campaign, rows):
    """(label, values) of every drawn scalar and vector component that varies, as floats
    (seeds left out: :func:`_is_seed`; components named by :func:`_component_names`)."""

    def decode(text):
        try:
            return json.loads(text) if text else math.nan
        except ValueError:  # a bare string (a !Choice of names): not a number to bin
            return text

    out = []
    for path in campaign.distributions:
        if _is_seed(campaign, path):
            continue
        values = [decode(r[path]) for r in rows]
        if values and all(isinstance(v, list) for v in values) and len({len(v) for v in values}) == 1:
            names = _component_names(campaign, path, len(values[0]))
            for i, name in enumerate(names):
                if all(isinstance(v[i], (int, float)) for v in values):
                    out.append((name, np.array([v[i] for v in values], float)))
        elif values and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            out.append((path, np.array(values, float)))
    return [(label, v) for label, v in out if np.ptp(v) > 0]


def variant_colours(names):
    """{variant: colour}: the same colour for a variant in every campaign figure."""
    return {name: f"C{i % 10}" for i, name in enumerate(names)}


def plot_looks_cdf(report, rows_by_variant):
    colours = variant_colours(rows_by_variant)
    fig, ax = subplots(figsize=(6.4, 4.0))
    for name, rows in rows_by_variant.items():
        looks = np.sort([_float(r["looks"]) for r in rows if r["status"] == "ok" and _flag(r["converged"])])
        ran = sum(r["status"] != "refused" for r in rows)
        if looks.size:
            ax.step(looks, np.arange(1, looks.size + 1) / max(ran, 1), where="post", color=colours[name], label=name)
    ax.set_xlabel("looks to convergence")
    ax.set_ylabel("fraction of trials converged")
    ax.set_ylim(0.0, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("looks per variant (the curve ends at the success rate)")
    fig.tight_layout()
    return fig


def _binned(values, ran):
    """(bin centres, success rates, median looks) of the runs ``ran`` in BINS equal-count bins of ``values``."""
    edges = np.quantile(values, np.linspace(0.0, 1.0, BINS + 1))
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, BINS - 1)
    centres, rates, medians = [], [], []
    for b in range(BINS):
        members = [r for r, i in zip(ran, index) if i == b]
        if not members:
            continue
        centres.append(0.5 * (edges[b] + edges[b + 1]))
        ok = [r for r in members if r["status"] == "ok" and _flag(r["converged"])]
        rates.append(len(ok) / len(members))
        medians.append(np.median([_float(r["looks"]) for r in ok]) if ok else np.nan)
    return centres, rates, medians


def plot_by_parameter(campaign, rows_by_variant, columns=COLUMNS):
    """Success rate (upper panel) and median looks (lower panel) per variant against each
    drawn parameter (:func:`_scalar_columns`: seeds left out), in BINS equal-count bins; one
    pair of panels per parameter, ``columns`` pairs a row; one colour per variant in every
    panel, one legend under the panels."""
    some = next(iter(rows_by_variant.values()))
    parameters = _scalar_columns(campaign, some)
    colours = variant_colours(rows_by_variant)
    width = max(1, min(columns, len(parameters)))
    height = max(1, -(-len(parameters) // width))
    fig = new_figure(figsize=(3.9 * width + 0.6, 3.5 * height + 1.1), layout="constrained")
    grid = fig.add_gridspec(height, width)
    if not parameters:
        ax = fig.add_subplot(grid[0, 0])
        ax.axis("off")
        ax.text(0.5, 0.5, "no drawn parameter varies", ha="center", va="center")
    for slot, (label, _) in enumerate(parameters):
        pair = grid[slot // width, slot % width].subgridspec(2, 1, hspace=0.0)
        ax_rate = fig.add_subplot(pair[0])
        ax_looks = fig.add_subplot(pair[1], sharex=ax_rate)
        for name, rows in rows_by_variant.items():
            ran = [r for r in rows if r["status"] != "refused"]
            values = dict(_scalar_columns(campaign, ran)).get(label)
            if values is None or not ran:
                continue
            centres, rates, medians = _binned(values, ran)
            ax_rate.plot(centres, rates, "o-", markersize=3, color=colours[name], label=name)
            ax_looks.plot(centres, medians, "o-", markersize=3, color=colours[name], label=name)
        ax_rate.set_title(label, fontsize=9)
        ax_rate.set_ylim(-0.05, 1.05)
        ax_rate.set_ylabel("success rate", fontsize=8)
        ax_rate.tick_params(labelbottom=False)
        ax_looks.set_ylabel("median looks", fontsize=8)
        ax_looks.set_xlabel(label, fontsize=8)
        ax_looks.yaxis.set_major_locator(MaxNLocator(nbins=4, integer=True))
        ax_looks.xaxis.set_major_locator(MaxNLocator(nbins=4))
        for ax in (ax_rate, ax_looks):
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
    fig.suptitle(f"success and looks against each drawn parameter ({BINS} equal-count bins; seeds not shown)")
    handles = [Line2D([], [], color=colours[name], marker="o", markersize=3) for name in rows_by_variant]
    fig.legend(
        handles, list(rows_by_variant), loc="outside lower center", ncol=min(len(handles), 4), fontsize=9, frameon=False
    )
    return fig


def plot_failures(report):
    names = list(report["variants"])
    kinds = {"not converged": [], "crash": [], "nan": [], "refused": []}
    for name in names:
        s = report["variants"][name]
        kinds["not converged"].append(s["trials"] - s["successes"] - s["crashes"] - s["nan_results"])
        kinds["crash"].append(s["crashes"])
        kinds["nan"].append(s["nan_results"])
        kinds["refused"].append(s["refusals"])
    fig, ax = subplots(figsize=(6.4, 3.8))
    bottom = np.zeros(len(names))
    for kind, counts in kinds.items():
        ax.bar(names, counts, bottom=bottom, label=kind)
        bottom += np.array(counts, float)
    ax.set_ylabel("runs")
    ax.set_ylim(0.0, max(1.0, 1.15 * float(np.max(bottom, initial=0.0))))
    if not np.any(bottom):
        ax.text(0.5, 0.5, "no failed or refused run", transform=ax.transAxes, ha="center", va="center")
    ax.set_title(f"failed runs per variant ({len(report['failures'])} failures; refused draws shown apart)")
    ax.legend(fontsize=8)
    ax.tick_params(axis="x", labelsize=8, rotation=15)
    fig.tight_layout()
    return fig


def plot_joint_limits(rows_by_variant):
    """The empirical CDF of each run's smallest joint-limit margin, per variant (the robot cell)."""
    colours = variant_colours(rows_by_variant)
    fig, ax = subplots(figsize=(6.4, 4.0))
    for name, rows in rows_by_variant.items():
        ran = [r for r in rows if r["status"] == "ok"]
        margins = np.sort([_float(r.get("min_joint_limit_margin_rad", "")) for r in ran])
        margins = margins[np.isfinite(margins)]
        failed = sum(_float(r.get("joint_limit_failures", "")) > 0 for r in ran)
        if margins.size:
            fraction = np.arange(1, margins.size + 1) / margins.size
            label = f"{name} (joint-limit failures in {failed} of {len(ran)} runs)"
            ax.step(margins, fraction, where="post", color=colours[name], label=label)
    ax.axvline(NEAR_LIMIT_RAD, color="0.5", linestyle=":", linewidth=1.0)
    ax.set_xlabel("smallest distance of any joint to its limit over the run [rad]")
    ax.set_ylabel("fraction of runs")
    ax.set_ylim(0.0, 1.02)
    ax.set_xlim(left=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"the arm's nearest approach to a joint limit (dotted: {NEAR_LIMIT_RAD} rad)")
    fig.tight_layout()
    return fig


def write_campaign_report(campaign, out):
    """Write report.json, report.md and the figures into ``out``; return the report."""
    report = campaign_report(campaign, out)
    with staged_file(os.path.join(out, "report.json")) as path:
        with open(path, "w", encoding="utf-8") as stream:
            json.dump(report, stream, indent=2)
    with staged_file(os.path.join(out, "report.md")) as path:
        with open(path, "w", encoding="utf-8") as stream:
            stream.write(_markdown(report))
    rows, _ = read_table(os.path.join(out, TABLE))
    rows = [r for r in rows if int(r["trial"]) < campaign.trials]
    by_variant = {name: [r for r in rows if r["variant"] == name] for name in campaign.variants}
    figures = [
        ("looks_cdf", plot_looks_cdf(report, by_variant)),
        ("by_parameter", plot_by_parameter(campaign, by_variant)),
        ("failures", plot_failures(report)),
    ]
    if any("joint_limits" in s for s in report["variants"].values()):
        figures.append(("joint_limits", plot_joint_limits(by_variant)))
    for stem, fig in figures:
        with staged_file(os.path.join(out, f"{stem}.png")) as path:
            save_png(fig, path)
    add_to_manifest(out, "campaign", ["report.json", "report.md"] + [f"{stem}.png" for stem, _ in figures])
    return report
