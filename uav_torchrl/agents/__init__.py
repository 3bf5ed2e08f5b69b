"""Agents: one module per agent; ``heuristics`` holds the hand-written policies."""
