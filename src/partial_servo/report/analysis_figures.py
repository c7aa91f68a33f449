"""Figures of the stability analysis; each returns a matplotlib ``Figure`` on its own Agg canvas
(:mod:`partial_servo.report.canvas`): no pyplot state, no backend chosen."""

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from partial_servo.maths.camera_policies import POLICIES
from partial_servo.report.canvas import new_figure, subplots

# One colour per camera policy in every panel and every cycle figure (a policy not named here,
# a plugin's, takes the next free colour).
POLICY_COLOURS = {name: f"C{index}" for index, name in enumerate(POLICIES)}

WORST_CASE = "worst case: rho(A_N-1 ... A_0)^(1/N), the slowest direction of the start error"
ALONG_RUN = "along its own run: (|A_N-1 ... A_0 p0| / |p0|)^(1/N), the scenario's start p0 (task.p0)"


def policy_colours(names):
    """{policy: matplotlib colour}: :data:`POLICY_COLOURS`, then the next free colours in order."""
    colours = {name: POLICY_COLOURS[name] for name in names if name in POLICY_COLOURS}
    spare = (f"C{index}" for index in range(len(POLICY_COLOURS), 10 + len(POLICY_COLOURS)))
    for name in names:
        if name not in colours:
            colours[name] = next(spare, "0.3")
    return colours


def plot_cycle_lambda(cycles):
    """Contraction per step of the camera cycle against lam, one panel per task.

    A_j = I - lam M(theta_j) is the one-step map of the pose error, linearised at the goal
    (weak perspective), at the camera angle theta_j that the policy visits at step j of N =
    ``cycle["steps"]`` steps from a start near the goal along task.p0. Solid: the worst case
    rho(A_N-1 ... A_0)^(1/N) (the spectral radius per step: the slowest direction of the start
    error); dashed: along its own run, (|A_N-1 ... A_0 p0| / |p0|)^(1/N) (the start the
    adaptive policies chose their angles for). Below 1 the error shrinks. One colour per policy
    (:func:`policy_colours`) in every panel; one legend under the panels.

    Args:
        cycles: {task title: cycle study dict (:func:`partial_servo.analysis.study.cycle_study`)}.
    """
    names = list(dict.fromkeys(policy for cycle in cycles.values() for policy in cycle["against_lam"]))
    names.sort(key=lambda name: POLICIES.index(name) if name in POLICIES else len(POLICIES))
    colours = policy_colours(names)
    fig = new_figure(figsize=(max(9.0, 5.6 * len(cycles)), 5.0), layout="constrained")
    axes = fig.subplots(1, len(cycles), squeeze=False)
    for ax, (task, cycle) in zip(axes[0], cycles.items()):
        for policy, values in cycle["against_lam"].items():
            ax.plot(cycle["lam"], values, ".-", color=colours[policy], label=policy)
            along = cycle.get("decay_along_run_against_lam", {}).get(policy)
            if along is not None:
                ax.plot(
                    cycle["lam"], along, "--", color=colours[policy], linewidth=1.0, label=f"{policy}, along its run"
                )
        ax.axhline(1.0, color="k", linewidth=0.8)
        ax.axvline(2.0, color="r", linestyle=":", linewidth=0.8)
        ax.set_xlabel("gain lam")
        ax.set_ylabel("contraction per step (below 1: the error shrinks)")
        ax.set_title(f"{task}: N = {cycle['steps']} steps of the camera cycle", fontsize=10)
        values = np.concatenate(
            [
                np.asarray(v)
                for key in ("against_lam", "decay_along_run_against_lam")
                for v in cycle.get(key, {}).values()
            ]
        )
        ax.set_ylim(max(0.0, np.nanmin(values) - 0.05), max(1.25, np.nanmax(values) * 1.02))
        ax.grid(True, alpha=0.3)
    fig.suptitle(
        "contraction per step of the pose error near the goal (linearised, weak perspective)\nover the N camera "
        "angles theta_0 ... theta_N-1 that each policy visits from a start along task.p0",
        fontsize=10,
    )
    handles = [Line2D([], [], color=colours[name], marker=".", label=name) for name in names]
    handles += [
        Line2D([], [], color="0.3", marker=".", label=WORST_CASE),
        Line2D([], [], color="0.3", linestyle="--", linewidth=1.0, label=ALONG_RUN),
        Line2D([], [], color="r", linestyle=":", linewidth=0.8, label="lam = 2 (the end of the gain range (0, 2))"),
    ]
    fig.legend(handles=handles[: len(names)], loc="outside lower left", ncol=2, fontsize=8, title="policy")
    fig.legend(handles=handles[len(names) :], loc="outside lower right", ncol=1, fontsize=8, title="line")
    return fig


def plot_cycle_camera_step(cycle, task):
    """Worst-case contraction per step (as :func:`plot_cycle_lambda`'s solid lines) against the
    camera step [rad] at the scenario's lam, one line per policy in its :data:`POLICY_COLOURS`."""
    colours = policy_colours(list(cycle["against_camera_step"]))
    fig, ax = subplots(figsize=(6.0, 4.0))
    for policy, values in cycle["against_camera_step"].items():
        ax.plot(cycle["camera_step"], values, ".-", color=colours[policy], label=policy)
    ax.axhline(1.0, color="k", linewidth=0.8)
    ax.set_xlabel("camera step [rad]")
    ax.set_ylabel("contraction per step, worst case")
    ax.set_title(f"{task}: contraction against the camera step (N = {cycle['steps']})")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_calibration(study):
    """Effective position gain against the error ratio k / k_hat, and what the simulation did."""
    rows = study["rows"]
    ratios = np.array([row["ratio"] for row in rows])
    gains = np.array([row["linearised_position_gain"] for row in rows])
    decays = np.array([row["decays"] for row in rows])
    fig, ax = subplots(figsize=(6.0, 4.0))
    ax.plot(ratios, gains, "-", color="0.5", label="lam_eff from linearisation")
    ax.plot(ratios[decays], gains[decays], "go", label="simulation: error decays")
    ax.plot(ratios[~decays], gains[~decays], "rx", markersize=9, label="simulation: does not decay")
    ax.axhline(2.0, color="r", linestyle=":", label="lam_eff = 2")
    ax.axvline(
        study["stable_ratio_limit"],
        color="b",
        linestyle="--",
        linewidth=0.8,
        label=f"predicted limit k/k_hat = 2/lam = {study['stable_ratio_limit']:.3g}",
    )
    ax.set_xlabel("error ratio k / k_hat  (= (1 + r_error) / (1 + f_error))")
    ax.set_ylabel("effective position gain")
    ax.set_title(f"rough calibration, lam = {study['lam']:g}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


# The region figure's colours: the error decays, does not decay, the analysis is undefined.
DECAYS, GROWS, UNDEFINED = "#b9e4b9", "#f4b6b6", "0.8"


def _region_patches(undefined_label):
    return [
        Patch(facecolor=DECAYS, label="decays: eigenvalues > 0"),
        Patch(facecolor=GROWS, label="does not decay: an eigenvalue <= 0"),
        Patch(facecolor=UNDEFINED, label=undefined_label),
    ]


def plot_region(region, r):
    """Where the weak-perspective controller's error decays on a perspective camera.

    Green and red: the smallest real part of eig(J_pers pinv(J_weak)) is positive or not. Grey
    (the axes' own colour, showing through where the study has no value): the analysis is
    undefined there, at w_H <= 0 (the rod's lower end behind the camera) and on w_J = 0 (the
    rod's image is horizontal: i_alpha = (...) / w_J has no value), so the grid points on the
    w_J = 0 curve show as grey dots."""
    arrays = region["arrays"]
    fig, (ax1, ax2) = subplots(1, 2, figsize=(11.0, 5.2))
    for ax in (ax1, ax2):
        ax.set_facecolor(UNDEFINED)
    X, Z = np.meshgrid(arrays["X"], arrays["Z"])
    positive = np.where(np.isfinite(arrays["xz"]), (arrays["xz"] > 0).astype(float), np.nan)
    ax1.contourf(X, Z, positive, levels=[-0.5, 0.5, 1.5], colors=[GROWS, DECAYS])
    ax1.contour(X, Z, arrays["w_H"], levels=[0.0], colors="k", linewidths=1.5)
    ax1.contour(X, Z, arrays["w_J"], levels=[0.0], colors="b", linewidths=1.5, linestyles="--")
    theta = region["theta"]
    (camera,) = ax1.plot([r * np.sin(theta)], [-r * np.cos(theta)], "ks", label="camera")
    (goal,) = ax1.plot([0.0], [0.0], "k*", label="goal")
    (w_H_line,) = ax1.plot([], [], "k-", label="w_H = 0: the lower end in the camera's plane")
    (w_J_line,) = ax1.plot([], [], "b--", label="w_J = 0: the rod's image horizontal")
    ax1.set_aspect("equal")
    ax1.set_xlabel("X [m]")
    ax1.set_ylabel("Z [m]")
    ax1.set_title(
        f"eigenvalues of J_pers pinv(J_weak) > 0 (green)\n"
        f"Y = {region['xz_height_Y']} m, tilt (dalpha, dbeta) = {tuple(region['xz_tilt'])}"
    )
    ax1.legend(
        handles=[camera, goal, w_H_line, w_J_line]
        + _region_patches("undefined: w_H <= 0 (behind the camera) or w_J = 0"),
        fontsize=6.5,
        loc="upper left",
        framealpha=0.9,
    )
    T, H = np.meshgrid(arrays["tilts"], arrays["heights"])
    positive = np.where(np.isfinite(arrays["yt"]), (arrays["yt"] > 0).astype(float), np.nan)
    ax2.contourf(T, H, positive, levels=[-0.5, 0.5, 1.5], colors=[GROWS, DECAYS])
    ax2.contour(T, H, arrays["yt_w_J"], levels=[0.0], colors="b", linewidths=1.5, linestyles="--")
    (w_J_line,) = ax2.plot([], [], "b--", label="w_J = 0: the rod's image horizontal")
    ax2.legend(
        handles=[w_J_line] + _region_patches("undefined (grey dots on w_J = 0): i_alpha = (...) / w_J has no value"),
        fontsize=6.5,
        loc="upper right",
        framealpha=0.9,
    )
    ax2.set_xlabel("rod tilt towards the camera  t = dalpha sin th - dbeta cos th")
    ax2.set_ylabel("height Y of the lower endpoint [m]")
    ax2.set_title("at X = Z = 0: decay region over height and tilt\n(red: w_J < 0, the slope's gain w_H / w_J < 0)")
    fig.tight_layout()
    return fig
