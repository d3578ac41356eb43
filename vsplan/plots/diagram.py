"""Draw a Drake Diagram's block structure with matplotlib (no Graphviz needed).

Each subsystem is a box; boxes are placed in columns by their longest distance from the systems
without inputs (feedback loops are broken at the back edges of a depth-first search and drawn
as curved arrows); each connection is an arrow labeled with its ports.
For Graphviz users, `diagram.GetGraphvizString()` gives the same graph in DOT.
"""

from __future__ import annotations

from collections import defaultdict

from matplotlib.figure import Figure
from pydrake.systems.framework import Diagram


def diagram_edges(diagram: Diagram) -> list[tuple[str, str, str, str]]:
    """(source system, output port, destination system, input port) names of every connection."""
    edges = []
    for (dest, in_index), (src, out_index) in diagram.connection_map().items():
        edges.append((src.get_name(), src.get_output_port(out_index).get_name(),
                      dest.get_name(), dest.get_input_port(in_index).get_name()))
    return sorted(edges)


def diagram_columns(names: list[str], edges: list[tuple[str, str, str, str]]) -> dict[str, int]:
    """Longest-path layering after dropping the back edges found by a depth-first search that
    starts from the systems without inputs."""
    following = defaultdict(set)
    incoming = defaultdict(int)
    for src, _, dest, _ in edges:
        if src != dest and dest not in following[src]:
            following[src].add(dest)
            incoming[dest] += 1
    state, forward = {}, []
    for root in sorted(names, key=lambda n: (incoming[n] > 0, n)):
        if root in state:
            continue
        state[root] = "open"
        stack = [(root, iter(sorted(following[root])))]
        while stack:
            node, children = stack[-1]
            child = next(children, None)
            if child is None:
                state[node] = "done"
                stack.pop()
            elif state.get(child) != "open":
                forward.append((node, child))
                if child not in state:
                    state[child] = "open"
                    stack.append((child, iter(sorted(following[child]))))
    column = {name: 0 for name in names}
    for _ in names:
        for src, dest in forward:
            column[dest] = max(column[dest], column[src] + 1)
    return column


def draw_diagram(diagram: Diagram, ax=None, title: str | None = None) -> Figure:
    """Draw the diagram's subsystems and connections on `ax` (or a new Figure); returns the figure."""
    names = [s.get_name() for s in diagram.GetSystems()]
    edges = diagram_edges(diagram)
    column = diagram_columns(names, edges)
    rows = defaultdict(list)
    for name in names:
        rows[column[name]].append(name)
    position = {name: (2.6 * c, -1.4 * (r - 0.5 * (len(members) - 1)))
                for c, members in rows.items() for r, name in enumerate(members)}
    labels = defaultdict(list)
    for src, out_port, dest, in_port in edges:
        labels[(src, dest)].append(out_port if out_port == in_port else f"{out_port} → {in_port}")
    if ax is None:
        width = 2.4 * (max(rows) + 1) + 1
        height = 1.2 * max(len(m) for m in rows.values()) + 1
        ax = Figure(figsize=(max(width, 6), max(height, 3)), layout="constrained").add_subplot()
    for name, (x, y) in position.items():
        ax.text(x, y, name, ha="center", va="center", fontsize=8,
                bbox={"boxstyle": "round", "facecolor": "#e8f0fb", "edgecolor": "#3465a4"})
    for (src, dest), text in labels.items():
        (x0, y0), (x1, y1) = position[src], position[dest]
        back, long = x1 <= x0, x1 - x0 > 3.0
        rad = 0.35 if back else (0.3 if long else 0.0)
        ax.annotate("", xy=(x1 + (0.55 if back else -0.55), y1), xytext=(x0 + (-0.55 if back else 0.55), y0),
                    arrowprops={"arrowstyle": "->", "color": "0.35", "connectionstyle": f"arc3,rad={rad}"})
        lift = 0.6 if back else (-0.22 * (x1 - x0) if long else 0.12)
        ax.text(0.5 * (x0 + x1), 0.5 * (y0 + y1) + lift, "\n".join(text),
                fontsize=6, ha="center", va="bottom" if lift > 0 else "top", color="0.25")
    xs, ys = zip(*position.values())
    ax.set_xlim(min(xs) - 1.3, max(xs) + 1.3)
    ax.set_ylim(min(ys) - 2.0, max(ys) + 1.2)
    ax.axis("off")
    ax.set_title(title or diagram.get_name())
    return ax.figure
