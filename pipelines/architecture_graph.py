"""The package import graph as a Mermaid diagram: ``python -m pipelines.architecture_graph``.

Reads the imports of the four top packages with grimp (the graph library under import-linter,
a dev dependency) and writes the block between the markers in docs/architecture.md: one node per
layer group (the CLI, the workflows, app's sub-packages, the detector), one arrow per group that
imports another, labelled with the number of importing modules.
"""

from __future__ import annotations

import argparse
import re
from collections import Counter
from pathlib import Path

from app.paths import REPO_ROOT

PACKAGES = ("graspdemo", "pipelines", "app", "detectors")
DOC = REPO_ROOT / "docs" / "architecture.md"
BEGIN, END = "<!-- import-graph:begin -->", "<!-- import-graph:end -->"
# app's modules grouped by role; the rest of app (spatial, paper, grasp, paths) is "app (core)".
APP_GROUPS = ("app.sim", "app.kinematics", "app.ik", "app.calibration")


def group(module: str) -> str:
    """The diagram node a module belongs to."""
    top = module.split(".")[0]
    if top != "app":
        return top
    return next((g for g in APP_GROUPS if module == g or module.startswith(g + ".")), "app (core)")


def group_edges() -> Counter:
    """(importer group, imported group) -> number of importing modules."""
    import grimp

    graph = grimp.build_graph(*PACKAGES)
    edges: Counter = Counter()
    for module in sorted(graph.modules):
        imported = {group(m) for m in graph.find_modules_directly_imported_by(module)}
        for target in imported - {group(module)}:
            edges[(group(module), target)] += 1
    return edges


def mermaid(edges: Counter) -> str:
    def node(name: str) -> str:
        return re.sub(r"\W", "_", name)

    lines = ["```mermaid", "flowchart TD"]
    for name in ("graspdemo", "pipelines", "detectors", *APP_GROUPS, "app (core)"):
        lines.append(f'    {node(name)}["{name}"]')
    for (a, b), count in sorted(edges.items()):
        lines.append(f"    {node(a)} -->|{count}| {node(b)}")
    lines.append("```")
    return "\n".join(lines)


def write(doc: Path = DOC) -> str:
    """Replace the diagram block in ``doc``; returns the block."""
    block = mermaid(group_edges())
    text = doc.read_text()
    if BEGIN not in text or END not in text:
        raise ValueError(f"{doc}: no {BEGIN} ... {END} block to replace")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    doc.write_text(f"{head}{BEGIN}\n{block}\n{END}{tail}")
    return block


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--print", action="store_true", help="print the diagram instead of writing the doc")
    args = parser.parse_args()
    if args.print:
        print(mermaid(group_edges()))
    else:
        print(f"wrote the import graph ({write().count('-->')} arrows) into {DOC.relative_to(REPO_ROOT)}")


if __name__ == "__main__":
    main()
