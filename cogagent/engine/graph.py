"""The state-transition graph of one task: cycle detection and shortest paths."""

from __future__ import annotations

from collections import deque
from collections.abc import Hashable

State = Hashable


class TransitionGraph:
    """Nodes are knowledge states; an edge is one applied option (production name, or
    None for an action no production proposed) leading from one state to the next."""

    def __init__(self, start: State):
        self.start = start
        self.edges: dict[State, list[tuple[str | None, str, State]]] = {start: []}
        self.steps: list[tuple[State, str, State]] = []
        """Every edge in the order taken: (state, action, next state)."""

    def reaches(self, src: State, dst: State) -> bool:
        """Depth-first search: is there a path from src to dst?"""
        stack, seen = [src], set()
        while stack:
            node = stack.pop()
            if node == dst:
                return True
            if node in seen:
                continue
            seen.add(node)
            stack.extend(nxt for _, _, nxt in self.edges.get(node, ()))
        return False

    def add(self, src: State, production: str | None, action: str, dst: State) -> bool:
        """Add an edge; True if it closes a cycle (dst already leads back to src)."""
        cycle = self.reaches(dst, src)
        self.steps.append((src, action, dst))
        self.edges.setdefault(src, []).append((production, action, dst))
        self.edges.setdefault(dst, [])
        return cycle

    def actions_from(self, state: State) -> set[str]:
        return {a for _, a, _ in self.edges.get(state, ())}

    def shortest_path(self, dst: State) -> list[str | None] | None:
        """Production names along the shortest path from the start to dst (BFS), or None."""
        edges = self.path_edges(dst)
        return None if edges is None else [prod for _, prod, _ in edges]

    def path_edges(self, dst: State) -> list[tuple[State, str | None, str]] | None:
        """(state, production, action) of each edge along the shortest path from the
        start to dst (BFS), or None where dst is not reached."""
        prev: dict[State, tuple[State, str | None, str]] = {}
        queue, seen = deque([self.start]), {self.start}
        while queue:
            node = queue.popleft()
            if node == dst:
                path: list[tuple[State, str | None, str]] = []
                while node != self.start:
                    src, prod, action = prev[node]
                    path.append((src, prod, action))
                    node = src
                return path[::-1]
            for prod, action, nxt in self.edges.get(node, ()):
                if nxt not in seen:
                    seen.add(nxt)
                    prev[nxt] = (node, prod, action)
                    queue.append(nxt)
        return None

    def detours(self, dst: State, move: str = "") -> set[tuple[State, str]]:
        """(state, action) of the steps that the task, once it ended at dst, shows were not
        needed: every edge off the shortest path from the start to dst; and, given the
        prefix of a move (`move`), each move that showed nothing new (the state's first
        part, the robot's place, is all that changed) and was followed at once by another
        move: the robot went there for nothing."""
        path = self.path_edges(dst)
        if path is None:
            return set()
        on = {(src, action) for src, _, action in path}
        out = {(src, action) for src, edges in self.edges.items() for _, action, _ in edges
               if (src, action) not in on}
        if move:
            for (src, action, nxt), (_, after, _) in zip(self.steps, self.steps[1:], strict=False):
                if action.startswith(move) and after.startswith(move) \
                        and isinstance(src, tuple) and src[1:] == nxt[1:]:
                    out.add((src, action))
        return out
