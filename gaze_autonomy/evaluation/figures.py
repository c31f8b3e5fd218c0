"""The report's PNG figures: the paper's Figures 4, 5, 6 and 8 redrawn from our folds.

Each figure names how many folds it pools and shows the paper's figures where its text gives
them (the paper's plots themselves are not in its text).
"""

from pathlib import Path

import numpy as np

from gaze_autonomy.evaluation import paper_results as P

FIG5 = "fig5_confusion.png"
FIG6 = "fig6_ablation_radar.png"
FIG8 = "fig8_latency.png"
FIG4 = "fig4_window.png"
FIG_OBS = "observation_ratio.png"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finish(plt, fig, path: Path, title: str | None = None) -> Path:
    """Titles, lays out, saves and closes a figure; returns its path."""
    if title:
        fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _confusion_axes(ax, c: dict, title: str) -> None:
    """A confusion matrix with a precision row and a recall column (the paper's Figure 5)."""
    names = c["classes"]
    n = len(names)
    conf = np.asarray(c["confusion"], float)
    support = np.array([c["support"][k] for k in names], float)
    share = conf / np.maximum(support[:, None], 1)
    grid = np.full((n + 1, n + 1), np.nan)
    grid[:n, :n] = share
    ax.imshow(grid, cmap="Blues", vmin=0, vmax=1)
    for i in range(n):
        for j in range(n):
            ax.text(
                j,
                i,
                f"{int(conf[i, j])}\n{100 * share[i, j]:.0f}%",
                ha="center",
                va="center",
                fontsize=6.5,
                color="white" if share[i, j] > 0.5 else "black",
            )
        # recall at the row's end, precision under the column
        for x, y, v in ((n, i, c["recall"][names[i]]), (i, n, c["precision"][names[i]])):
            text = "—" if v is None else f"{100 * v:.0f}%"
            ax.text(x, y, text, ha="center", va="center", fontsize=7, color="green")
    total = support.sum()
    accuracy = np.trace(conf) / total if total else np.nan
    ax.text(n, n, f"{100 * accuracy:.0f}%", ha="center", va="center", fontsize=7, fontweight="bold")
    labels = [k.replace("_", " ") for k in names]
    ax.set_xticks(range(n + 1), [*labels, "recall"], rotation=35, ha="right", fontsize=7)
    ax.set_yticks(range(n + 1), [*labels, "precision"], fontsize=7)
    ax.set_xlabel("predicted", fontsize=8)
    ax.set_ylabel("true", fontsize=8)
    ax.set_title(title, fontsize=8)


def figure_5(report: dict, path: Path) -> Path | None:
    panels = []
    if "confusion" in report:
        n = len(report["headline"]["folds"])
        for w in ("verb", "target"):
            panels.append((report["confusion"][w], f"1→1 {w} ({n} folds)"))
    cross = report.get("table2", {}).get("2->1")
    if cross is not None:
        for w in ("verb", "target"):
            panels.append((cross[w], f"2→1 {w} ({len(cross['folds'])} folds)"))
    if not panels:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(3.4 * len(panels), 3.6), dpi=120)
    for ax, (c, title) in zip(np.atleast_1d(axes), panels, strict=True):
        _confusion_axes(ax, c, title)
    return _finish(
        plt,
        fig,
        path,
        "Figure 5: confusion matrices (counts, row shares; recall right, precision "
        "below, accuracy in the corner)\nPaper 1→1: accuracy verb 77 %, target 83 %",
    )


def figure_6(report: dict, path: Path) -> Path | None:
    ab = report.get("ablation", {})
    if not ab:
        return None
    plt = _plt()
    axes_names = (*P.VERBS, *P.TARGETS)
    angles = np.linspace(0, 2 * np.pi, len(axes_names), endpoint=False)
    fig = plt.figure(figsize=(6.4, 6.4), dpi=120)
    ax = fig.add_subplot(projection="polar")
    for tag, c in ab.items():
        f1 = {**c["verb"]["f1"], **c["target"]["f1"]}
        values = np.array([np.nan if f1.get(k) is None else 100 * f1[k] for k in axes_names])
        closed = np.append(values, values[:1])
        ax.plot(
            np.append(angles, angles[:1]),
            closed,
            "o-",
            ms=3,
            label=f"{tag} ({len(c['folds'])} folds)",
        )
    ax.set_xticks(angles, [k.replace("_", " ") for k in axes_names], fontsize=8)
    for label in ax.get_xticklabels()[: len(P.VERBS)]:
        label.set_fontweight("bold")
    ax.set_ylim(0, 100)
    ax.set_yticks([22, 44, 66, 88])  # the paper's gridlines, offset by 22 %
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, fontsize=7)
    ax.set_title(
        "Figure 6: F1 (%) per class by feature set, Activity 1 → 1\n"
        "paper averages: HO+GO verb 64 / target 71; all verb 77 / target 83",
        fontsize=8,
    )
    return _finish(plt, fig, path)


def figure_8(report: dict, path: Path) -> Path | None:
    lc = report.get("latency_comparison")
    if lc is None:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), dpi=120)
    for ax, which in zip(axes, ("verb", "target"), strict=True):
        per = lc[which]["per_class"]
        names = list(per)
        pos = np.arange(len(names))
        for offset, key, color in (
            (-0.18, "without_scored_ms", "C1"),
            (0.18, "with_scored_ms", "C0"),
        ):
            data = [per[n][key] if per[n][key] else [np.nan] for n in names]
            ax.boxplot(
                data,
                positions=pos + offset,
                widths=0.3,
                showfliers=False,
                patch_artist=True,
                boxprops={"facecolor": color, "alpha": 0.5},
                medianprops={"color": "k"},
            )
        for i, n in enumerate(names):
            p = per[n]["p_one_tailed"]
            ax.text(
                i,
                1.0,
                f"{per[n]['n']} pairs\n" + ("p n/a" if p is None else f"p={p:.2g}"),
                ha="center",
                va="bottom",
                fontsize=7,
                transform=ax.get_xaxis_transform(),
            )
        ax.axhline(0, color="grey", lw=0.6)
        ax.set_xticks(pos, [n.replace("_", " ") for n in names], fontsize=8)
        ax.set_ylabel("observational latency (ms)")
        ax.set_title(
            f"{which}: orange HO+GO, blue HO+GO+GOA+GOAS ({len(lc['folds'])} folds)",
            fontsize=8,
            pad=24,
        )
    paper = P.FIGURE_8
    return _finish(
        plt,
        fig,
        path,
        f"Figure 8: latency with and without GOA/GOAS, Activity 1 → 1 (one-tailed "
        f"Wilcoxon). Paper: mean {paper['mean_latency_ms']['verb']:.0f} / "
        f"{paper['mean_latency_ms']['target']:.0f} ms, drops "
        f"{paper['mean_drop_ms']['verb']:.0f} / {paper['mean_drop_ms']['target']:.0f} ms",
    )


def figure_4(report: dict, path: Path) -> Path | None:
    sw = report.get("window_sweep", {})
    if not sw:
        return None
    plt = _plt()
    ws = sorted(int(w) for w in sw)
    folds = sorted({len(sw[str(w)]["folds"]) for w in ws})
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4), dpi=120)
    t = np.array(ws) / 60

    def series(which, cls=None):
        return [
            100
            * (
                sw[str(w)][which]["f1_weighted"]
                if cls is None
                else (sw[str(w)][which]["f1"].get(cls) or np.nan)
            )
            for w in ws
        ]

    axes[0].plot(t, series("verb"), "o-", label="verb")
    axes[0].plot(t, series("target"), "s-", label="target")
    axes[0].set_title("A: weighted F1", fontsize=9)
    for cls in P.VERBS:
        axes[1].plot(t, series("verb", cls), "o-", ms=3, label=cls)
    axes[1].set_title("B: verb classes", fontsize=9)
    for cls in P.TARGETS:
        axes[2].plot(t, series("target", cls), "o-", ms=3, label=cls)
    axes[2].set_title("C: target classes", fontsize=9)
    for ax in axes:
        ax.axvline(75 / 60, color="grey", lw=0.6, ls="--")
        ax.set_xlabel("window (s)")
        ax.set_ylabel("F1 (%)")
        ax.set_ylim(0, 100)
        ax.legend(fontsize=7)
    return _finish(
        plt,
        fig,
        path,
        f"Figure 4: window sweep, Activity 1 → 1, folds per point: "
        f"{', '.join(map(str, folds))}. Paper: verb flat past 0.5 s; Object 3 "
        "~30 % → 80 % up to 1.8 s; 1.25 s chosen (dashed)",
    )


def figure_observation_ratio(report: dict, path: Path) -> Path | None:
    o = report.get("observation_ratio")
    if not o:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.4), dpi=120)
    for which, marker in (("verb", "o"), ("target", "s")):
        acc = [np.nan if a is None else 100 * a for a in o[which]["accuracy"]]
        ax.plot(100 * np.array(o[which]["ratios"]), acc, label=f"{which} (ours)")
        ax.plot(
            P.OBSERVATION_RATIO[which],
            P.OBSERVATION_RATIO["level"],
            marker,
            ms=7,
            mfc="none",
            label=f"{which}: paper's 60 % point",
        )
    ax.axhline(60, color="grey", lw=0.6, ls="--")
    ax.set_xlabel("observation ratio (% of the primitive seen)")
    ax.set_ylabel("primitives predicted right (%)")
    ax.set_title("Accuracy by observation ratio, Activity 1 → 1 (filtered)", fontsize=9)
    ax.legend(fontsize=7)
    return _finish(plt, fig, path)


def write_figures(report: dict, report_dir: Path) -> list[Path]:
    """Every figure the report's finished folds allow; returns the files written."""
    from gaze_autonomy.io_atomic import write_bytes_atomic

    out = []
    for name, make in (
        (FIG5, figure_5),
        (FIG6, figure_6),
        (FIG8, figure_8),
        (FIG4, figure_4),
        (FIG_OBS, figure_observation_ratio),
    ):
        target = Path(report_dir) / name
        tmp = target.with_name(f".{name}.tmp.png")
        if make(report, tmp) is not None:
            write_bytes_atomic(target, tmp.read_bytes())
            tmp.unlink()
            out.append(target)
    return out
