"""engine layer of the agent; see docs/ARCHITECTURE.md."""
