"""`tmaze maze`: the maze's derived geometry in numbers, and as a labelled top-down picture."""

from __future__ import annotations

import argparse
from pathlib import Path

from tmaze_sim.maze import DEFAULT_MAZE, Maze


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


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("maze", help="describe the maze; --png draws it, every feature labelled")
    p.add_argument("--png", type=Path, metavar="FILE", help="write a top-down picture")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    for line in summary():
        print(line)
    if args.png is not None:
        from tmaze_analysis.figures import plot_maze_map

        print(f"wrote {plot_maze_map(args.png)}")
    return 0
