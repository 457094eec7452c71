"""The package's shape against another revision: files and lines per stage, the longest
functions, the largest files.

    python benchmarks/tree_report.py [REV] [--top 12]      # default REV: 2ebe051

Static (``ast``): nothing is imported or run.  A function's length is its lines from the
``def`` to its last statement, docstring included; methods count apart from their class.
"""
from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

from worktree import revision_parser, side_by_side


def functions(tree: Path) -> list[tuple[int, str]]:
    """(lines, 'file:qualified name') of every function and method under symtrain/."""
    out = []
    for f in sorted((tree / "symtrain").rglob("*.py")):
        mod = ast.parse(f.read_text())
        rel = f.relative_to(tree)

        def walk(node, prefix=""):
            for ch in ast.iter_child_nodes(node):
                if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    out.append((ch.end_lineno - ch.lineno + 1, f"{rel}:{prefix}{ch.name}"))
                    walk(ch, f"{prefix}{ch.name}.")
                elif isinstance(ch, ast.ClassDef):
                    walk(ch, f"{prefix}{ch.name}.")
        walk(mod)
    return sorted(out, reverse=True)


def stages(tree: Path) -> dict:
    """stage -> (files, lines) of symtrain/<stage>/ (the top-level modules as 'symtrain')."""
    acc = defaultdict(lambda: [0, 0])
    for f in (tree / "symtrain").rglob("*.py"):
        rel = f.relative_to(tree / "symtrain")
        stage = rel.parts[0] if len(rel.parts) > 1 else "(top level)"
        acc[stage][0] += 1
        acc[stage][1] += len(f.read_text().splitlines())
    return dict(acc)


def files(tree: Path) -> list[tuple[int, str]]:
    return sorted(((len(f.read_text().splitlines()), str(f.relative_to(tree)))
                   for f in (tree / "symtrain").rglob("*.py")), reverse=True)


def main():
    ap = revision_parser(__doc__, "2ebe051")
    ap.add_argument("--top", type=int, default=12)
    args = ap.parse_args()
    with side_by_side(args.rev, "symtrain-tree-") as trees:
        st = {n: stages(t) for n, t in trees.items()}
        fn = {n: functions(t) for n, t in trees.items()}
        fl = {n: files(t) for n, t in trees.items()}
    names = list(trees)
    print(f"{'stage':14s} " + " ".join(f"{n + ' files':>16s} {'lines':>7s}" for n in names))
    for s in sorted(set(st[names[0]]) | set(st[names[1]])):
        print(f"{s:14s} " + " ".join(f"{st[n].get(s, (0, 0))[0]:16d} {st[n].get(s, (0, 0))[1]:7d}" for n in names))
    for n in names:
        f = fn[n]
        print(f"\n{n}: {len(f)} functions, {sum(1 for k, _ in f if k > 60)} longer than 60 lines, "
              f"{sum(1 for k, _ in f if k > 100)} longer than 100; the longest:")
        for k, name in f[:args.top]:
            print(f"  {k:5d}  {name}")
        print(f"{n}: the largest files:")
        for k, name in fl[n][:6]:
            print(f"  {k:5d}  {name}")


if __name__ == "__main__":
    main()
