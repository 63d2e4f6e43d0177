"""The block graph: formats on every edge, latencies and the schedule."""

from .graph import Edge, Graph, Ref, Sink, build_graph

__all__ = ["Edge", "Graph", "Ref", "Sink", "build_graph"]
