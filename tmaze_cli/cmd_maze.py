"""`tmaze maze`: the maze's derived geometry in numbers, and as a labelled top-down picture."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tmaze_sim.maze import DEFAULT_MAZE, DIRECTIONS, Maze

if TYPE_CHECKING:
    from matplotlib.axes import Axes

SEGMENT_COLOURS = ("#2ca02c", "#9467bd", "#8c564b", "#17becf", "#e377c2")
WALL_TEXT = "#f2f2f2"  # labels written on the (dark) walls
DOOR_COLOUR = "#d9822b"  # as tmaze_analysis.figures draws doors
JUNCTION_COLOUR = "#1f4fb4"
# Alignment and rotation of a label on one side (compass direction) of a door or panel,
# written parallel to it.
PLACEMENT = {
    "N": ("center", "bottom", 0),
    "S": ("center", "top", 0),
    "E": ("left", "center", 90),
    "W": ("right", "center", 90),
}


def summary(maze: Maze = DEFAULT_MAZE) -> list[str]:
    """One line per kind of thing the maze description gives."""
    s = maze.spec
    segments = ", ".join(f"{k} ({len(v)} bins)" for k, v in maze.segment_bins.items())
    return [
        f"envelope   {s.size[0]:.2f} x {s.size[1]:.2f} m, corridors {s.corridor_width:.2f} m "
        f"wide, walls {s.wall_height:.2f} m high ({len(maze.walls)} wall boxes)",
        f"junctions  {', '.join(j.name for j in s.junctions)}",
        f"doors      {', '.join(maze.door_names)}",
        f"landmarks  {', '.join(f'{lm.name} ({lm.grey})' for lm in s.landmarks)}",
        f"home       ({s.home[0]:.2f}, {s.home[1]:.2f})",
        "rewards    "
        + ", ".join(f"R{k} ({x:.2f}, {y:.2f})" for k, (x, y) in enumerate(s.rewards, 1)),
        f"bins       {len(maze.bin_centers)} analysis bins of {s.bin_size[0]:.2f} x "
        f"{s.bin_size[1]:.2f} m",
        f"segments   {segments}",
    ]


def plot_maze_map(path: Path, maze: Maze = DEFAULT_MAZE) -> Path:
    """A top-down picture of the maze with every derived feature drawn and labelled."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch

    from tmaze_analysis.figures import REWARD_RADIUS, draw_maze, save

    s = maze.spec
    fig = Figure(figsize=(13, 11))
    ax = fig.add_subplot()
    draw_maze(ax, maze, bins=True, labels=False)
    draw_segments(ax, maze)
    draw_junctions(ax, maze)
    label_doors(ax, maze)
    draw_landmarks(ax, maze)
    for k, (x, y) in enumerate(maze.reward_sites, start=1):
        ax.plot(x, y, "*", ms=12, color="red", mec="black", mew=0.5, zorder=7)
        ax.text(
            x,
            y - 0.022,
            f"R{k}",
            color="red",
            ha="center",
            va="top",
            fontsize=10,
            weight="bold",
            zorder=7,
        )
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
        Patch(fc="#404040", label="wall"),
        Patch(fc=DOOR_COLOUR, label="door (closes behind the robot)"),
        Line2D([], [], color="0.6", lw=6, label="landmark panel (its grey level)"),
        Circle(
            (0, 0), 1, fc="none", ec="red", label=f"reward site, visit radius {REWARD_RADIUS} m"
        ),
        Patch(fc="none", ec=JUNCTION_COLOUR, ls="--", label="T-junction (corridor crossing)"),
        Patch(fc="none", ec="#c8c8c8", label="analysis bin"),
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


def draw_segments(ax: Axes, maze: Maze) -> None:
    """Each named segment's bins shaded in its colour, with its name and bin count."""
    from matplotlib.patches import Rectangle

    from tmaze_analysis.figures import bin_rectangles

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


def draw_junctions(ax: Axes, maze: Maze) -> None:
    """The seven T-junctions: corridor crossing outlined, centre marked, name above it."""
    from matplotlib.patches import Rectangle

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
        ax.text(
            x,
            y + 0.012,
            j.name,
            color=JUNCTION_COLOUR,
            ha="center",
            va="bottom",
            fontsize=9,
            weight="bold",
            zorder=7,
        )


def label_doors(ax: Axes, maze: Maze) -> None:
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


def draw_landmarks(ax: Axes, maze: Maze) -> None:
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
            color=WALL_TEXT,
            ha=ha,
            va=va,
            rotation=rot,
            fontsize=7,
            zorder=7,
        )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("maze", help="describe the maze; --png draws it, every feature labelled")
    p.add_argument("--png", type=Path, metavar="FILE", help="write a top-down picture")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    for line in summary():
        print(line)
    if args.png is not None:
        print(f"wrote {plot_maze_map(args.png)}")
    return 0
