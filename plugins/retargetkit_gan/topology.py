"""Skeleton topology for skeleton-aware networks: edges, neighbourhoods, pooling.

Conventions (Aberman et al. 2020, with the known bugs fixed):

* **Edges are the unit.** Edge ``k`` joins a parent joint to a child joint
  and carries the local rotation of its *parent* joint, so a branching
  joint's rotation is copied onto each outgoing edge and leaf rotations are
  dropped (give leaves a child to keep them). Edges are listed in DFS order
  from the root, children visited in the canonical chain order (trunk,
  ``head``, ``left_hand``, ``right_hand``, then others by name).
* **Global slot.** One extra slot after the edges (index ``n_edges``) holds
  root channels. Its neighbourhood is the union of the root edges'
  neighbourhoods *plus itself* (SAN issue #30 left it out of its own list),
  and it is added to the neighbourhood of every edge in that union.
* **Neighbourhood.** Two edges sharing a joint are at distance 1; ``N(i)``
  holds every edge at edge-graph distance <= ``radius`` (2), ``i`` included.
* **Chains.** A chain starts at the root or a branching joint and runs down
  while joints have exactly one child; it ends at a leaf or a branch point.
* **Pooling.** ``pair``: in each chain of ``n`` edges, pairs of consecutive
  edges merge; with ``n`` odd the first (root-side) edge stays alone (SAN's
  rule). ``collapse``: every chain becomes one edge. The global slot is
  always kept alone, last. A pooled level is again a skeleton whose edges
  join (first edge's parent, last edge's child).

Two domains can share a latent space when their last levels have the same
*signature* (chain labels and parent chains in the same order): see
:func:`check_common_primal`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

from retargetkit.errors import RetargetkitError

#: Order in which chains below a branch point are listed (by the end-effector role they lead to).
CHAIN_ORDER = ("head", "left_hand", "right_hand", "left_foot", "right_foot")


class TopologyError(RetargetkitError):
    """A skeleton cannot be turned into the network's topology."""


@dataclass(frozen=True)
class Level:
    """One skeleton level: its edges (joint index pairs), chains and neighbourhoods.

    ``edges[k] = (parent_joint, child_joint)`` in the joint indices of the
    original (level-0) skeleton. ``chains`` lists edge indices per chain,
    root-side first; ``chain_labels`` names each chain (``trunk`` for a chain
    that ends at a branch point, else the end-effector role it contains, else
    its leaf joint's name). ``neighbours[s]`` lists the slots (edges and the
    global slot ``n_edges``) that slot ``s`` sees.
    """

    edges: tuple[tuple[int, int], ...]
    chains: tuple[tuple[int, ...], ...]
    chain_labels: tuple[str, ...]
    chain_parents: tuple[int, ...]
    neighbours: tuple[tuple[int, ...], ...]

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    @property
    def n_slots(self) -> int:
        return len(self.edges) + 1

    @property
    def global_slot(self) -> int:
        return len(self.edges)

    def signature(self) -> tuple:
        """What must match between domains: chain labels, chain tree and lengths."""
        return tuple(zip(self.chain_labels, self.chain_parents, (len(c) for c in self.chains)))


@dataclass(frozen=True)
class Hierarchy:
    """Levels 0..L of one skeleton and the pools between them.

    ``pools[l][s]`` lists the slots of level ``l`` that merge into slot ``s``
    of level ``l + 1`` (the last group is always the global slot alone).
    """

    joint_names: tuple[str, ...]
    levels: tuple[Level, ...]
    pools: tuple[tuple[tuple[int, ...], ...], ...]
    pool_kinds: tuple[str, ...]

    @property
    def base(self) -> Level:
        return self.levels[0]

    @property
    def primal(self) -> Level:
        return self.levels[-1]

    def describe(self) -> str:
        lines = []
        for i, lv in enumerate(self.levels):
            names = [f"{self.joint_names[a]}->{self.joint_names[b]}" for a, b in lv.edges]
            lines.append(f"level {i}: {lv.n_edges} edges + global: {', '.join(names)}")
        return "\n".join(lines)


def _children(parents: Sequence[int]) -> list[list[int]]:
    ch: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            ch[p].append(j)
    return ch


def _subtree(children: list[list[int]], j: int) -> list[int]:
    out, stack = [], [j]
    while stack:
        k = stack.pop()
        out.append(k)
        stack.extend(children[k])
    return out


def _sort_key(children, names, ee_of_joint, j):
    """Children of a branch point are visited in CHAIN_ORDER of the end effectors below them."""
    roles = [ee_of_joint[k] for k in _subtree(children, j) if k in ee_of_joint]
    ranks = [CHAIN_ORDER.index(r) for r in roles if r in CHAIN_ORDER]
    return (min(ranks) if ranks else len(CHAIN_ORDER), names[j])


def base_level(parents: Sequence[int], names: Sequence[str], end_effectors: Mapping[str, str] | None = None,
               radius: int = 2) -> Level:
    """Level 0 of a joint tree (parents before children, root 0)."""
    parents = [int(p) for p in parents]
    names = list(names)
    if len(parents) < 2 or parents[0] != -1:
        raise TopologyError("a skeleton needs a root (parent -1, index 0) and at least one more joint")
    children = _children(parents)
    ee_of_joint = {names.index(j): role for role, j in (end_effectors or {}).items() if j in names}
    for c in children:
        c.sort(key=lambda j: _sort_key(children, names, ee_of_joint, j))
    edges: list[tuple[int, int]] = []
    chains: list[list[int]] = []
    chain_parents: list[int] = []
    labels: list[str] = []

    # DFS over chains: (start joint, first child, parent chain)
    todo = [(0, c, -1) for c in reversed(children[0])]
    while todo:
        start, first, parent_chain = todo.pop()
        chain: list[int] = []
        a, b = start, first
        while True:
            chain.append(len(edges))
            edges.append((a, b))
            if len(children[b]) == 1:
                a, b = b, children[b][0]
                continue
            break
        ci = len(chains)
        chains.append(chain)
        chain_parents.append(parent_chain)
        joints = [edges[e][1] for e in chain]
        if children[b]:
            labels.append("trunk")
            todo.extend((b, c, ci) for c in reversed(children[b]))
        else:
            roles = [ee_of_joint[j] for j in joints if j in ee_of_joint]
            labels.append(roles[0] if roles else names[b])
    return _make_level(edges, chains, labels, chain_parents, radius)


def _make_level(edges, chains, labels, chain_parents, radius: int) -> Level:
    E = len(edges)
    # edge graph: edges sharing a joint are adjacent
    by_joint: dict[int, list[int]] = {}
    for k, (a, b) in enumerate(edges):
        by_joint.setdefault(a, []).append(k)
        by_joint.setdefault(b, []).append(k)
    adj = [set() for _ in range(E)]
    for ks in by_joint.values():
        for i in ks:
            adj[i].update(k for k in ks if k != i)
    neigh: list[set[int]] = []
    for i in range(E):
        dist = {i: 0}
        frontier = [i]
        for d in range(1, radius + 1):
            nxt = []
            for f in frontier:
                for k in adj[f]:
                    if k not in dist:
                        dist[k] = d
                        nxt.append(k)
            frontier = nxt
        neigh.append(set(dist))
    root = edges[0][0]
    root_edges = [k for k, (a, _) in enumerate(edges) if a == root]
    g = set().union(*(neigh[k] for k in root_edges))
    for k in g:
        neigh[k].add(E)
    g.add(E)  # the global slot sees itself (SAN #30 fixed)
    neigh.append(g)
    return Level(
        tuple(edges), tuple(tuple(c) for c in chains), tuple(labels), tuple(chain_parents),
        tuple(tuple(sorted(n)) for n in neigh),
    )


def _pool_groups(level: Level, kind: str) -> list[list[int]]:
    groups: list[list[int]] = []
    for chain in level.chains:
        if kind == "collapse":
            groups.append(list(chain))
        elif kind == "pair":
            n = len(chain)
            i = 0
            if n % 2 == 1:
                groups.append([chain[0]])
                i = 1
            while i < n:
                groups.append([chain[i], chain[i + 1]])
                i += 2
        else:
            raise TopologyError(f"unknown pool kind {kind!r} (use pair or collapse)")
    return groups


def pool_level(level: Level, kind: str, radius: int = 2) -> tuple[Level, tuple[tuple[int, ...], ...]]:
    """The pooled level and the groups (slot lists) that form its slots."""
    groups = _pool_groups(level, kind)
    # groups were produced chain by chain in order, so new chains are contiguous runs
    edges = [(level.edges[g[0]][0], level.edges[g[-1]][1]) for g in groups]
    chains, k = [], 0
    for chain in level.chains:
        n = sum(1 for g in groups if g[0] in chain)
        chains.append(list(range(k, k + n)))
        k += n
    new = _make_level(edges, chains, list(level.chain_labels), list(level.chain_parents), radius)
    pools = tuple(tuple(g) for g in groups) + ((level.global_slot,),)
    return new, pools


def build_hierarchy(parents: Sequence[int], names: Sequence[str], end_effectors: Mapping[str, str] | None = None,
                    pools: Iterable[str] = ("pair", "pair", "collapse"), radius: int = 2) -> Hierarchy:
    """Every level of a skeleton, from its joints down to the primal skeleton."""
    lv = base_level(parents, names, end_effectors, radius)
    levels, groups, kinds = [lv], [], []
    for kind in pools:
        lv, g = pool_level(lv, kind, radius)
        levels.append(lv)
        groups.append(g)
        kinds.append(kind)
    return Hierarchy(tuple(names), tuple(levels), tuple(groups), tuple(kinds))


def hierarchy_of(skeleton, pools: Iterable[str] = ("pair", "pair", "collapse"), radius: int = 2) -> Hierarchy:
    """:func:`build_hierarchy` of a :class:`retargetkit.kinematics.skeleton.Skeleton`."""
    return build_hierarchy(skeleton.parents, skeleton.names, dict(skeleton.end_effectors), pools, radius)


def check_common_primal(a: Hierarchy, b: Hierarchy, names: tuple[str, str] = ("human", "robot")) -> None:
    """Raise :class:`TopologyError` unless both pool to the same primal skeleton (same chain order)."""
    sa, sb = a.primal.signature(), b.primal.signature()
    if sa != sb:
        fmt = lambda s: ", ".join(f"{lab}(parent {p})" for lab, p, _ in s)
        raise TopologyError(
            f"the {names[0]} and {names[1]} skeletons do not pool to the same primal skeleton: "
            f"{names[0]} [{fmt(sa)}] vs {names[1]} [{fmt(sb)}]; they must be homeomorphic with the same "
            "end effectors (head, left_hand, right_hand) below one branch point"
        )
