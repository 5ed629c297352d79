"""Figures of the analyses, each a function that saves one PNG and returns its path.

Figures are built on `matplotlib.figure.Figure` directly (Agg canvas, no pyplot state), so they
are safe to make from any thread or process and never open a window.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.colors import Colormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, FancyArrowPatch, Patch, Rectangle

from tmaze_analysis.ablation_stats import LABELS, METRIC_LABELS, METRICS
from tmaze_analysis.decoding import Trial
from tmaze_analysis.order import STRONG_TRANSITION
from tmaze_evolver.checkpoint import atomic_write_bytes
from tmaze_sim.maze import DEFAULT_MAZE, DIRECTIONS, Box, Maze
from tmaze_sim.task import REWARD_RADIUS  # drawn as the visit circle (docs/design.md §5)

DPI = 120
MISSING_COLOUR = "#e8e8e8"
# The maze's colours, in every figure and the `tmaze maze` map alike.
WALL_COLOUR = "#404040"
DOOR_COLOUR = "#d9822b"
PANEL_EDGE_COLOUR = "#1f77b4"
BIN_EDGE_COLOUR = "#c8c8c8"
REWARD_COLOUR = "red"
JUNCTION_COLOUR = "#1f4fb4"
WALL_TEXT_COLOUR = "#f2f2f2"  # labels written on the (dark) walls
SEGMENT_COLOURS = ("#2ca02c", "#9467bd", "#8c564b", "#17becf", "#e377c2")
# Alignment and rotation of a label on one side (compass direction) of a door or panel,
# written parallel to it.
PLACEMENT = {
    "N": ("center", "bottom", 0),
    "S": ("center", "top", 0),
    "E": ("left", "center", 90),
    "W": ("right", "center", 90),
}
# Arms on the corners of a square, in cyclic order, so that every pair has its own arrow.
ARM_POSITIONS = {1: (0.0, 1.0), 2: (1.0, 1.0), 3: (1.0, 0.0), 4: (0.0, 0.0)}


def save(fig: Figure, path: Path) -> Path:
    """Write a figure as PNG, creating the folder; whole or not at all (atomic_write_bytes)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=DPI, bbox_inches="tight")
    atomic_write_bytes(path, png.getvalue())
    return path


def box_rectangle(box: Box, **style: Any) -> Rectangle:
    """The floor footprint of a maze box."""
    (cx, cy, _), (hx, hy, _) = box.center, box.half
    return Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, **style)


def bin_rectangles(maze: Maze) -> list[Rectangle]:
    """One rectangle per analysis bin, in bin order."""
    bw, bh = maze.spec.bin_size
    return [Rectangle((x - bw / 2, y - bh / 2), bw, bh) for x, y in maze.bin_centers]


def maze_axes(ax: Axes, maze: Maze) -> None:
    """Equal-aspect axes framing the maze envelope, without ticks."""
    m = maze.spec.outer_margin
    ax.set_xlim(-m, maze.spec.size[0] + m)
    ax.set_ylim(-m, maze.spec.size[1] + m)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def draw_walls(ax: Axes, maze: Maze) -> None:
    """Walls only (the light drawing used under small multiples)."""
    walls = [box_rectangle(w) for w in maze.walls]
    ax.add_collection(PatchCollection(walls, facecolor=WALL_COLOUR, edgecolor="none", zorder=3))


def draw_maze(
    ax: Axes, maze: Maze = DEFAULT_MAZE, *, bins: bool = True, labels: bool = True
) -> None:
    """The maze: walls, doors, landmark panels in their grey, rewards, home, junctions, bins."""
    maze_axes(ax, maze)
    if bins:
        ax.add_collection(
            PatchCollection(
                bin_rectangles(maze), facecolor="none", edgecolor=BIN_EDGE_COLOUR, lw=0.4
            )
        )
    draw_walls(ax, maze)
    doors = [box_rectangle(d) for d in maze.doors]
    ax.add_collection(PatchCollection(doors, facecolor=DOOR_COLOUR, edgecolor="none", zorder=4))
    greys = {lm.name: lm.grey / 255 for lm in maze.spec.landmarks}
    for panel in maze.panels:
        g = greys[panel.name]
        ax.add_patch(
            box_rectangle(panel, facecolor=(g, g, g), edgecolor=PANEL_EDGE_COLOUR, lw=0.8, zorder=5)
        )
    for k, (x, y) in enumerate(maze.reward_sites, start=1):
        ax.add_patch(
            Circle(
                (x, y), REWARD_RADIUS, facecolor="none", edgecolor=REWARD_COLOUR, lw=1.2, zorder=6
            )
        )
        if labels:
            ax.text(
                x + 0.07,
                y,
                f"R{k}",
                color=REWARD_COLOUR,
                ha="left",
                va="center",
                fontsize=8,
                zorder=6,
            )
    if labels:
        hx, hy = maze.spec.home
        ax.text(hx, hy, "H", ha="center", va="center", fontsize=9, weight="bold", zorder=6)
        for j in maze.spec.junctions:
            ax.text(
                *j.center,
                j.name,
                color=JUNCTION_COLOUR,
                ha="center",
                va="center",
                fontsize=7,
                zorder=6,
            )


def plot_maze_map(path: Path, maze: Maze = DEFAULT_MAZE) -> Path:
    """A top-down picture of the maze with every derived feature drawn and labelled (`tmaze
    maze --png`)."""
    s = maze.spec
    fig = Figure(figsize=(13, 11))
    ax = fig.add_subplot()
    draw_maze(ax, maze, bins=True, labels=False)
    _draw_segments(ax, maze)
    _draw_junctions(ax, maze)
    _label_doors(ax, maze)
    _draw_landmarks(ax, maze)
    for k, (x, y) in enumerate(maze.reward_sites, start=1):
        ax.plot(x, y, "*", ms=12, color=REWARD_COLOUR, mec="black", mew=0.5, zorder=7)
        _map_label(ax, x, y - 0.022, f"R{k}", REWARD_COLOUR, "top", 10)
    hx, hy = s.home
    ax.plot(hx, hy, "s", ms=9, color="black", zorder=7)
    ax.text(
        hx, hy + 0.018, "H (home)", ha="center", va="bottom", fontsize=9, weight="bold", zorder=7
    )

    ticks_x = np.arange(0.0, s.size[0] + 1e-9, 0.2)
    ticks_y = np.arange(0.0, s.size[1] + 1e-9, 0.2)
    ax.set_xticks(ticks_x, [f"{t:.1f}" for t in ticks_x])
    ax.set_yticks(ticks_y, [f"{t:.1f}" for t in ticks_y])
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")
    ax.set_title(
        f"Triple T-maze: {len(s.junctions)} T-junctions, {len(maze.doors)} doors, "
        f"{len(s.landmarks)} landmark panels, {len(maze.bin_centers)} analysis bins of "
        f"{s.bin_size[0]:.2f} x {s.bin_size[1]:.2f} m"
    )
    handles = [
        Patch(fc=WALL_COLOUR, label="wall"),
        Patch(fc=DOOR_COLOUR, label="door (closes behind the robot)"),
        Line2D([], [], color="0.6", lw=6, label="landmark panel (its grey level)"),
        Circle(
            (0, 0),
            1,
            fc="none",
            ec=REWARD_COLOUR,
            label=f"reward site, visit radius {REWARD_RADIUS} m",
        ),
        Patch(fc="none", ec=JUNCTION_COLOUR, ls="--", label="T-junction (corridor crossing)"),
        Patch(fc="none", ec=BIN_EDGE_COLOUR, label="analysis bin"),
        Patch(fc=SEGMENT_COLOURS[0], alpha=0.3, label="named segment (its bins)"),
    ]
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.06),
        ncol=4,
        fontsize=9,
        frameon=False,
    )
    return save(fig, path)


def _draw_segments(ax: Axes, maze: Maze) -> None:
    """Each named segment's bins shaded in its colour, with its name and bin count."""
    bins = bin_rectangles(maze)
    for n, (name, idx) in enumerate(maze.segment_bins.items()):
        colour = SEGMENT_COLOURS[n % len(SEGMENT_COLOURS)]
        for i in idx:
            r = bins[i]
            ax.add_patch(
                Rectangle(r.get_xy(), r.get_width(), r.get_height(), fc=colour, alpha=0.3, lw=0)
            )
        x = maze.bin_centers[idx, 0].mean()
        y = np.quantile(maze.bin_centers[idx, 1], 0.35)  # below the mid-height landmarks
        ax.text(
            x,
            y,
            f"{name}\n{len(idx)} bins",
            color=colour,
            ha="center",
            va="center",
            rotation=90,
            fontsize=9,
            weight="bold",
            zorder=7,
            bbox={"fc": "white", "ec": colour, "alpha": 0.85, "pad": 2},
        )


def _draw_junctions(ax: Axes, maze: Maze) -> None:
    """The seven T-junctions: corridor crossing outlined, centre marked, name above it."""
    hw = maze.half_width
    for j in maze.spec.junctions:
        x, y = j.center
        ax.add_patch(
            Rectangle(
                (x - hw, y - hw),
                2 * hw,
                2 * hw,
                fc="none",
                ec=JUNCTION_COLOUR,
                ls="--",
                lw=1.0,
                zorder=6,
            )
        )
        ax.plot(x, y, "o", ms=4, color=JUNCTION_COLOUR, zorder=7)
        _map_label(ax, x, y + 0.012, j.name, JUNCTION_COLOUR, "bottom", 9)


def _map_label(
    ax: Axes, x: float, y: float, text: str, colour: str, va: str, fontsize: int
) -> None:
    """A bold label of the maze map, centred on x, above or below y (va)."""
    ax.text(
        x, y, text, color=colour, ha="center", va=va, fontsize=fontsize, weight="bold", zorder=7
    )


def _label_doors(ax: Axes, maze: Maze) -> None:
    """Each door's name just past it, along it, on the side of the branch it closes."""
    off = maze.spec.door_thickness / 2 + 0.006
    for d in maze.doors:
        branch = d.name.rsplit("_", 1)[1]  # doors are named <junction>_<branch>
        ux, uy = DIRECTIONS[branch]
        ha, va, rot = PLACEMENT[branch]
        ax.text(
            d.center[0] + ux * off,
            d.center[1] + uy * off,
            d.name,
            color=DOOR_COLOUR,
            ha=ha,
            va=va,
            rotation=rot,
            fontsize=7,
            weight="bold",
            zorder=7,
        )


def _draw_landmarks(ax: Axes, maze: Maze) -> None:
    """Landmark panels as thick strokes of their grey, named with their level on the wall."""
    from matplotlib import patheffects

    outline = [patheffects.Stroke(linewidth=8, foreground="black"), patheffects.Normal()]
    landmarks = {lm.name: lm for lm in maze.spec.landmarks}
    for panel in maze.panels:
        lm = landmarks[panel.name]
        (cx, cy, _), (hx, hy, _) = panel.center, panel.half
        g = lm.grey / 255
        if hx > hy:
            xs, ys = [cx - hx, cx + hx], [cy, cy]
        else:
            xs, ys = [cx, cx], [cy - hy, cy + hy]
        ax.plot(
            xs, ys, color=(g, g, g), lw=6, solid_capstyle="butt", zorder=6, path_effects=outline
        )
        ux, uy = DIRECTIONS[lm.side]
        ha, va, rot = PLACEMENT[lm.side]
        ax.text(
            cx + ux * 0.01,
            cy + uy * 0.01,
            f"{lm.name}\ngrey {lm.grey}",
            color=WALL_TEXT_COLOUR,
            ha=ha,
            va=va,
            rotation=rot,
            fontsize=7,
            zorder=7,
        )


def colour_bins(
    ax: Axes, values: np.ndarray, maze: Maze, cmap: str | Colormap, norm: Normalize
) -> PatchCollection:
    """Fill each analysis bin with the colour of its value (NaN: light grey)."""
    cmap = mpl.colormaps[cmap] if isinstance(cmap, str) else cmap
    coll = PatchCollection(
        bin_rectangles(maze),
        cmap=cmap.with_extremes(bad=MISSING_COLOUR),
        norm=norm,
        edgecolor="none",
    )
    coll.set_array(np.ma.masked_invalid(np.asarray(values, float)))
    ax.add_collection(coll)
    return coll


def none_to_nan(values: Sequence[float | None]) -> np.ndarray:
    """Float array of values that went through JSON (None standing for NaN)."""
    return np.array([np.nan if v is None else v for v in values], float)


def finite_max(values: np.ndarray, floor: float) -> float:
    """Largest finite value, at least `floor` (a colour scale that never collapses)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return max(float(v.max()) if v.size else floor, floor)


def plot_bin_error_map(
    per_bin_error: Sequence[float | None], path: Path, maze: Maze = DEFAULT_MAZE
) -> Path:
    """Each analysis bin coloured by its mean spatial-decoding error (bins); grey: never tested."""
    values = none_to_nan(per_bin_error)
    fig = Figure(figsize=(7, 5.8))
    ax = fig.add_subplot()
    coll = colour_bins(ax, values, maze, "coolwarm", Normalize(0, finite_max(values, 1.0)))
    draw_maze(ax, maze, bins=False)
    fig.colorbar(coll, ax=ax, shrink=0.8, label="mean prediction error (bins)")
    ax.set_title("Spatial decoding: mean error per bin (test trials)")
    return save(fig, path)


def plot_activity_heatmaps(reference: np.ndarray, path: Path, maze: Maze = DEFAULT_MAZE) -> Path:
    """Mean activity of every neuron on the maze bins, as 5 x 10 small multiples."""
    n = reference.shape[1]
    cols = 10
    rows = -(-n // cols)
    fig = Figure(figsize=(cols * 1.5, rows * 1.35 + 0.6))
    norm = Normalize(-1.0, 1.0)  # tanh units span [-1, 1]
    coll = None
    for i in range(n):
        ax = fig.add_subplot(rows, cols, i + 1)
        coll = colour_bins(ax, reference[:, i], maze, "RdBu_r", norm)
        draw_walls(ax, maze)
        maze_axes(ax, maze)
        ax.set_title(f"n{i}", fontsize=7, pad=1)
        ax.axis("off")
    if coll is not None:
        fig.colorbar(coll, ax=fig.axes, shrink=0.6, label="mean activity")
    fig.suptitle("Mean bin activity of the 50 recurrent neurons (training trials)")
    return save(fig, path)


def arc3_point(a: np.ndarray, b: np.ndarray, rad: float, t: float) -> np.ndarray:
    """Point at parameter t of matplotlib's arc3 curve from a to b (a quadratic Bezier)."""
    d = b - a
    control = (a + b) / 2 + rad * np.array([d[1], -d[0]])
    return (1 - t) ** 2 * a + 2 * t * (1 - t) * control + t**2 * b


def draw_transitions(ax: Axes, matrix: np.ndarray, threshold: float, title: str) -> None:
    """Numbered arm circles and labelled arrows for transition probabilities above threshold."""
    r, rad = 0.16, 0.2
    for arm, xy in ARM_POSITIONS.items():
        ax.add_patch(Circle(xy, r, facecolor="#f3f3f3", edgecolor="black", lw=1.2))
        ax.text(*xy, str(arm), ha="center", va="center", fontsize=12, weight="bold")
    for i, j in zip(*np.nonzero(matrix > threshold), strict=True):
        p = matrix[i, j]
        a, b = np.array(ARM_POSITIONS[i + 1]), np.array(ARM_POSITIONS[j + 1])
        if i == j:  # a repeat: no arrow fits, write it beside the circle
            ax.text(a[0], a[1] + 1.45 * r, f"↻ {p:.2f}", ha="center", va="center", fontsize=8)
            continue
        u = (b - a) / np.linalg.norm(b - a)
        start, end = a + u * r, b - u * r
        ax.add_patch(
            FancyArrowPatch(
                start,
                end,
                connectionstyle=f"arc3,rad={rad}",
                arrowstyle="-|>",
                mutation_scale=12,
                lw=0.6 + 2.4 * p,
                color="#1f4fb4",
            )
        )
        # a third of the way along: the labels of i->j and j->i, and of crossing diagonals,
        # then never meet
        x, y = arc3_point(start, end, rad, 0.3)
        ax.text(
            x,
            y,
            f"{p:.2f}",
            ha="center",
            va="center",
            fontsize=8,
            bbox={"facecolor": "white", "edgecolor": "none", "pad": 0.5},
        )
    ax.set_xlim(-0.45, 1.45)
    ax.set_ylim(-0.45, 1.5)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title, fontsize=10)


def plot_transition_diagrams(
    matrices: Mapping[str, np.ndarray], path: Path, threshold: float = STRONG_TRANSITION
) -> Path:
    """One transition diagram per agent (arrows for probabilities above the threshold)."""
    n = max(len(matrices), 1)
    fig = Figure(figsize=(2.8 * n, 3.2))
    for k, (agent, m) in enumerate(matrices.items(), start=1):
        draw_transitions(fig.add_subplot(1, n, k), np.asarray(m, float), threshold, agent)
    fig.suptitle(f"Reward-arm transition probabilities (> {threshold})")
    return save(fig, path)


def band_panel(
    ax: Axes, x: Sequence[int], band: Mapping[str, Sequence[float]], colour: str
) -> None:
    """A mean line with its confidence band (gaps where the band is undefined)."""
    ax.fill_between(
        x, none_to_nan(band["lo"]), none_to_nan(band["hi"]), color=colour, alpha=0.25, lw=0
    )
    ax.plot(x, none_to_nan(band["mean"]), color=colour, lw=1.5)


def plot_evolution_curves(
    curves: Mapping[str, Any], path: Path, references: Mapping[str, float] | None = None
) -> Path:
    """Best-so-far fitness and its steps per generation, mean over runs with the band."""
    fig = Figure(figsize=(10, 3.8))
    level = curves["band_level"]
    for k, (key, colour, label) in enumerate(
        [
            ("fitness", "#1f77b4", "best-so-far fitness"),
            ("steps", "#d62728", "steps of best-so-far"),
        ],
        start=1,
    ):
        ax = fig.add_subplot(1, 2, k)
        band_panel(ax, curves["generation"], curves[key], colour)
        if key == "fitness":
            agents = [a for a in curves.get("agents") or () if a is not None]
            if agents:
                ax.errorbar(
                    [a["generation"] for a in agents],
                    [a["validation_fitness_mean"] for a in agents],
                    yerr=[a["validation_fitness_sd"] for a in agents],
                    fmt="o",
                    color="black",
                    ms=5,
                    capsize=3,
                    label=f"chosen agent, {agents[0]['validation_trials']} fresh seeds (± sd)",
                )
                ax.legend(loc="best", fontsize=8)
        if references and key in references:
            ax.axhline(references[key], color="black", ls="--", lw=1, label="paper")
            ax.legend(loc="best", fontsize=8)
        ax.set_xlabel("generation")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Evolution over {curves['n_runs']} runs (mean, {level:.0%} t-based CI band)")
    return save(fig, path)


def plot_trajectory(trial: Trial, path: Path, maze: Maze = DEFAULT_MAZE, title: str = "") -> Path:
    """A trial's path coloured by time, with its reward visits numbered in order."""
    xy = np.asarray(trial.pose, float)[:, :2]
    fig = Figure(figsize=(7, 5.8))
    ax = fig.add_subplot()
    draw_maze(ax, maze, bins=False)
    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    lines = LineCollection(list(segments), cmap="viridis", lw=1.6, zorder=7)
    lines.set_array(np.arange(len(segments)))
    ax.add_collection(lines)
    fig.colorbar(lines, ax=ax, shrink=0.8, label="control step")
    rewards = [e for e in trial.events if e["event"] == "reward"]
    for n, e in enumerate(rewards, start=1):
        x, y = xy[min(int(e["step"]), len(xy) - 1)]
        colour = "#ff7f0e" if e.get("repeat") else "#d62728"
        ax.plot(x, y, marker="*", ms=14, color=colour, mec="black", zorder=8)
        ax.annotate(
            str(n),
            (x, y),
            xytext=(-14, 8),
            textcoords="offset points",
            fontsize=9,
            zorder=8,
            bbox={"boxstyle": "circle,pad=0.15", "facecolor": "white", "edgecolor": colour},
        )
    order = ", ".join(str(int(e["arm"])) for e in rewards)
    fitness = "n/a" if trial.fitness is None else f"{trial.fitness:.2f}"
    ax.set_title(title or f"Trial {trial.seed}: fitness {fitness}, rewards {order}")
    return save(fig, path)


def plot_ablation_bars(
    table: Mapping[str, Any], path: Path, paper: Mapping[str, Mapping[str, float]] | None = None
) -> Path:
    """Mean +- CI per condition for fitness and steps; significant ablations marked *."""
    rows = table["rows"]
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    fig = Figure(figsize=(11, 4))
    for k, metric in enumerate(METRICS, start=1):
        ax = fig.add_subplot(1, 2, k)
        cells = {r["condition"]: r for r in rows if r["metric"] == metric}
        x = np.arange(len(conditions))
        means = [cells[c]["mean"] for c in conditions]
        cis = [cells[c]["ci"] or 0.0 for c in conditions]
        colours = ["#d62728" if cells[c]["significant"] else "#7f7f7f" for c in conditions]
        ax.bar(x, means, yerr=cis, color=colours, capsize=3, label="ours")
        for i, c in enumerate(conditions):
            if cells[c]["significant"]:
                ax.text(i, means[i] + cis[i], "*", ha="center", va="bottom", fontsize=14)
        if paper:
            px = [i for i, c in enumerate(conditions) if c in paper]
            ax.plot(px, [paper[conditions[i]][metric] for i in px], "kD", ms=5, label="paper")
            ax.legend(fontsize=8)
        ax.set_xticks(
            x, [LABELS.get(c, c) for c in conditions], rotation=35, ha="right", fontsize=8
        )
        ax.set_ylabel(METRIC_LABELS[metric])
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"Ablations (mean ± 95% CI; * p < {table['threshold']:.4f}, Wilcoxon rank-sum)")
    return save(fig, path)


# What a network is set against in the forest plot, in drawing order: (results.json source,
# label, colour, marker).
FOREST_SOURCES = (
    ("agent", "agent", "#1f77b4", "o"),
    ("state_reset", "its state-reset twin", "#d62728", "s"),
    ("memoryless_own_pace", "memoryless at its own pace", "#7f7f7f", "D"),
    ("blind_drive", "blind robot", "#2ca02c", "^"),
)


def plot_memory_forest(
    rows: Sequence[tuple[str, Mapping[str, tuple[float, float, float]]]],
    path: Path,
    bounds: tuple[float, float] = (0.0, 5.0),
    trials: int = 20,
) -> Path:
    """One line per agent (top to bottom in `rows`' order): each of FOREST_SOURCES' fitness as
    a mean with its 95 % interval, (mean, low, high), beside the others; the task's bounds
    (memoryless oracle aside) as dotted lines. The agent far right of its twin is memory."""
    n = len(rows)
    fig = Figure(figsize=(8.5, 0.42 * n + 1.6))
    ax = fig.add_subplot(1, 1, 1)
    offsets = np.linspace(0.24, -0.24, len(FOREST_SOURCES))
    for k, (source, label, colour, marker) in enumerate(FOREST_SOURCES):
        ys, means, low, high = [], [], [], []
        for i, (_, cells) in enumerate(rows):
            if source in cells:
                mean, lo, hi = cells[source]
                ys.append(n - 1 - i + offsets[k])
                means.append(mean)
                low.append(mean - lo)
                high.append(hi - mean)
        if not ys:  # a source no row has: no legend entry either
            continue
        ax.errorbar(
            means, ys, xerr=[low, high], fmt=marker, color=colour, ms=5, capsize=2, label=label
        )
    for x in bounds:
        ax.axvline(x, color="black", lw=0.6, ls=":")
    ax.set_yticks(np.arange(n)[::-1], [name for name, _ in rows], fontsize=8)
    ax.set_xlabel(f"fitness (paper eq. 3), mean and 95 % CI over {trials} trials")
    ax.set_xlim(bounds[0] - 0.2, bounds[1] + 0.2)
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(FOREST_SOURCES))
    return save(fig, path)
