#!/usr/bin/env python3
"""Import cycles between the modules of a crate, and the functions longer than a limit.

    tools/module-graph.py [--crate core/src] [--max-lines 120]

A module is a file (`bim/coupling.rs` is `bim::coupling`, `bim/mod.rs` is `bim`). Module A depends
on B when A's code outside its tests names B by path: `crate::bim::periodic::…`, `super::rigid::…`,
`self::…` inside a `mod.rs`, in a `use` or inline. A path into a module that is neither A nor one of
its ancestors or descendants adds the edge to the deepest module of the path that exists. Test code
is left out: files named `*_tests.rs` or `tests.rs`, and everything from a `#[cfg(test)]` line on.
An edge from a parent to its own child (a `mod.rs` re-exporting its children) is not a dependency,
nor is a child's use of its ancestors' items, so only cycles between siblings' subtrees count.

Prints every cycle (strongly connected component of more than one module) with the edges that
close it, and every function outside tests longer than the limit (from its `fn` line to its
closing brace); exits 1 if there is either, 0 otherwise.
"""

import argparse
import os
import re
import sys

PATH = re.compile(r"\b(crate|super|self)((?:::[A-Za-z_][A-Za-z0-9_]*)+)")
USE_GROUP = re.compile(r"\buse\s+(crate|super|self)((?:::[A-Za-z_][A-Za-z0-9_]*)*)::\{([^;]*)\};", re.S)


def modules(root):
    """Module path (tuple) -> file, for every non-test file under root."""
    out = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            if not f.endswith(".rs") or f == "tests.rs" or f.endswith("_tests.rs"):
                continue
            rel = os.path.relpath(os.path.join(dirpath, f), root)
            parts = rel[:-3].split(os.sep)
            if parts[-1] in ("mod", "lib", "main"):
                parts = parts[:-1]
            out[tuple(parts)] = os.path.join(dirpath, f)
    return out


def code_outside_tests(text):
    """The file's text up to its first `#[cfg(test)]`, without comments."""
    cut = text.find("#[cfg(test)]")
    if cut >= 0:
        text = text[:cut]
    text = re.sub(r"//[^\n]*", "", text)
    return re.sub(r"/\*.*?\*/", "", text, flags=re.S)


def resolve(module, head, tail):
    """The absolute module path a `head::tail` path written in `module` points into."""
    names = tail.strip(":").split("::") if tail else []
    if head == "crate":
        return tuple(names)
    base = list(module)
    if head == "super":
        base = base[:-1]
        while names and names[0] == "super":
            base = base[:-1]
            names = names[1:]
    return tuple(base + names)


def deepest(mods, path):
    for n in range(len(path), -1, -1):
        if path[:n] in mods:
            return path[:n]
    return ()


def related(a, b):
    return a[: len(b)] == b or b[: len(a)] == a


def edges(mods, root):
    out = {m: set() for m in mods}
    for m, f in mods.items():
        code = code_outside_tests(open(f, encoding="utf-8").read())
        targets = []
        for g in USE_GROUP.finditer(code):
            for item in re.split(r"[,\s]+", g.group(3)):
                item = item.split("::")[0].strip("{} ")
                if item and item != "self":
                    targets.append((g.group(1), g.group(2) + "::" + item))
                elif item == "self":
                    targets.append((g.group(1), g.group(2)))
        for p in PATH.finditer(code):
            targets.append((p.group(1), p.group(2)))
        for head, tail in targets:
            t = deepest(mods, resolve(m, head, tail))
            if t and not related(m, t):
                out[m].add(t)
    return out


def sibling_graph(e):
    """Edges lifted to the children of the deepest common ancestor of their ends."""
    g = {}
    for a, targets in e.items():
        for b in targets:
            n = 0
            while n < min(len(a), len(b)) and a[n] == b[n]:
                n += 1
            x, y = a[: n + 1], b[: n + 1]
            g.setdefault(x, set()).add(y)
            g.setdefault(y, set())
    return g


def cycles(g):
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def long_functions(mods, limit):
    out = []
    fn = re.compile(r"^\s*(pub(\([a-z]+\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?fn\s+([A-Za-z_0-9]+)")
    for f in sorted(set(mods.values())):
        lines = open(f, encoding="utf-8").read().split("\n")
        end_of_code = next((i for i, l in enumerate(lines) if "#[cfg(test)]" in l), len(lines))
        i = 0
        while i < end_of_code:
            m = fn.match(lines[i])
            if not m:
                i += 1
                continue
            indent = len(lines[i]) - len(lines[i].lstrip())
            k = i
            while k < end_of_code and "{" not in lines[k] and not lines[k].rstrip().endswith(";"):
                k += 1
            if k >= end_of_code or "{" not in lines[k]:
                i = k + 1  # a declaration without a body
                continue
            if lines[k].rstrip().endswith("}") and lines[k].count("{") == lines[k].count("}"):
                i = k + 1  # a one-line body
                continue
            # The body closes at the first line that is a brace at the fn's indentation.
            j = k + 1
            while j < len(lines) and not (
                lines[j].startswith(" " * indent + "}")
                and len(lines[j]) - len(lines[j].lstrip()) == indent
            ):
                j += 1
            n = j - i + 1
            if n > limit:
                out.append((f, i + 1, m.group(6), n))
            i += 1
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--crate", default="core/src")
    ap.add_argument("--max-lines", type=int, default=120)
    args = ap.parse_args()
    mods = modules(args.crate)
    g = sibling_graph(edges(mods, args.crate))
    bad = 0
    for comp in cycles(g):
        bad += 1
        names = ["::".join(c) for c in comp]
        print("cycle:", " ".join(names))
        for a in comp:
            for b in sorted(g[a]):
                if b in comp:
                    print(f"  {'::'.join(a)} -> {'::'.join(b)}")
    for f, line, name, n in long_functions(mods, args.max_lines):
        bad += 1
        print(f"long function: {f}:{line} {name} ({n} lines)")
    if not bad:
        print(f"{args.crate}: no import cycle, no function over {args.max_lines} lines outside tests")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
