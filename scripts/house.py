#!/usr/bin/env python3
"""The house's rules, checked over the source (run by .ci/run; exits 1 on a breach).

- No module imports one that imports it back, in any crate of the workspace: edges are read
  from `crate::a::b` and `super::` paths outside `#[cfg(test)]` (a text reading: a path made
  by a macro can be missed).
- No source file has more than 800 lines before its tests (`#[cfg(test)]`); src/main.rs has
  fewer than 200.
- The crates keep their layering: world uses no crate of ours; audio and net use world alone.
- Inside actors: `conn` and `avatars` use nothing else of the crate; `cluster::{error, limits,
  nats, bus}` use only each other; `cluster` uses only itself and `avatars` (never
  `host`); `client` uses nothing else of
  the crate (only the net, audio and world crates).

Usage: scripts/house.py [ROOT]
"""
import os
import re
import sys
from collections import defaultdict

ROOT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
LIMIT = 800
MAIN_LIMIT = 200
SKIP = re.compile(r"(^|/)(tests?|benches|examples|fuzz|target|vendor|node_modules)(/|$)")
OURS = {"world", "audio", "net", "actors", "livingspace-load", "livingspace"}
CRATE_USES = {"world": set(), "audio": {"world"}, "net": {"world"}}
# (module prefix, what it may use inside its crate: prefixes; None = anything)
ACTORS_RULES = [
    (("conn",), [("conn",)]),
    (("avatars",), []),
    (("cluster", "limits"), []),
    (("cluster", "error"), [("cluster", "limits")]),
    (("cluster", "nats"), [("cluster", "error"), ("cluster", "limits")]),
    (("cluster", "bus"), [("cluster", "error"), ("cluster", "limits")]),
    (("cluster",), [("cluster",), ("avatars",)]),
    (("client",), [("client",)]),
]

problems = []


def crates():
    for dp, dns, fns in os.walk(ROOT):
        dns[:] = [d for d in dns if d not in ("target", ".git", "node_modules", "fuzz")]
        if "Cargo.toml" in fns and os.path.isdir(os.path.join(dp, "src")):
            yield dp


def mod_of(src, path):
    parts = os.path.relpath(path, src)[:-3].split(os.sep)
    if parts[-1] in ("lib", "main", "mod"):
        parts = parts[:-1]
    return tuple(parts)


def package_name(crate_dir):
    text = open(os.path.join(crate_dir, "Cargo.toml"), encoding="utf-8").read()
    m = re.search(r'^\[package\][^\[]*?^name\s*=\s*"([^"]+)"', text, re.M | re.S)
    return m.group(1) if m else os.path.basename(crate_dir)


def dependencies(crate_dir):
    text = open(os.path.join(crate_dir, "Cargo.toml"), encoding="utf-8").read()
    m = re.search(r"^\[dependencies\]\n(.*?)(^\[|\Z)", text, re.M | re.S)
    deps = set()
    for line in (m.group(1) if m else "").splitlines():
        name = re.match(r"\s*([A-Za-z0-9_-]+)\s*(\.|=)", line)
        if name:
            deps.add(name.group(1))
    return deps


def paths_in(body, m):
    """Module paths a file names: `crate::…` as they are, `super::…` resolved against `m`."""
    out = []
    for use in re.findall(r"\bcrate::((?:[a-z_][a-z0-9_]*::)*[a-z_][a-z0-9_]*|\{[^}]*\})", body):
        for p in re.split(r"[,{}\s]+", use):
            segs = [s for s in p.split("::") if s]
            if segs:
                out.append(segs)
    for ups, rest in re.findall(r"\b((?:super::)+)((?:[a-z_][a-z0-9_]*::)*[a-z_][a-z0-9_]*)", body):
        n = ups.count("super::")
        base = list(m[: max(len(m) - n, 0)])
        out.append(base + [s for s in rest.split("::") if s])
    return out


for crate_dir in crates():
    name = package_name(crate_dir)
    rel_crate = os.path.relpath(crate_dir, ROOT)
    if name in CRATE_USES:
        extra = (dependencies(crate_dir) & OURS) - CRATE_USES[name]
        if extra:
            problems.append(f"layer {name} depends on {sorted(extra)} (allowed: {sorted(CRATE_USES[name]) or 'none of ours'})")
    src = os.path.join(crate_dir, "src")
    files = {}
    for dp, dns, fns in os.walk(src):
        for f in fns:
            p = os.path.join(dp, f)
            if f.endswith(".rs") and not SKIP.search(os.path.relpath(p, ROOT)):
                files[mod_of(src, p)] = p
    mods = set(files)
    edges = defaultdict(set)
    for m, p in files.items():
        text = open(p, encoding="utf-8", errors="replace").read()
        body = text.split("#[cfg(test)]")[0]
        n_body = body.count("\n")
        rel = os.path.relpath(p, ROOT)
        if n_body > LIMIT:
            problems.append(f"long  {rel}: {n_body} lines before its tests (limit {LIMIT})")
        if rel == os.path.join("src", "main.rs") and text.count("\n") >= MAIN_LIMIT:
            problems.append(f"long  {rel}: {text.count(chr(10))} lines (limit {MAIN_LIMIT}: it only parses and dispatches)")
        for segs in paths_in(body, m):
            for k in range(len(segs), 0, -1):
                t = tuple(segs[:k])
                if t in mods:
                    # A module naming its own ancestor's items is no edge.
                    if t != m and m[: len(t)] != t:
                        edges[m].add(t)
                    break
        if name == "actors":
            for prefix, allowed in ACTORS_RULES:
                if m[: len(prefix)] != prefix:
                    continue
                for t in edges[m]:
                    if not any(t[: len(a)] == a for a in allowed):
                        problems.append(
                            f"rule  actors::{'::'.join(m)} uses actors::{'::'.join(t)} "
                            f"({'::'.join(prefix)} may use only {['::'.join(a) for a in allowed] or 'nothing of the crate'})"
                        )
                break
    # Strongly connected components (Tarjan).
    idx, low, on, st, comps, c = {}, {}, set(), [], [], [0]

    def strong(v):
        idx[v] = low[v] = c[0]
        c[0] += 1
        st.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in idx:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], idx[w])
        if low[v] == idx[v]:
            comp = []
            while True:
                w = st.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(comp)

    sys.setrecursionlimit(10000)
    for v in list(files):
        if v not in idx:
            strong(v)
    for comp in comps:
        problems.append(f"cycle {rel_crate}: " + " <-> ".join("::".join(x) or "(root)" for x in sorted(comp)))

for p in problems:
    print(p)
print(f"house: {len(problems)} problems")
sys.exit(1 if problems else 0)
