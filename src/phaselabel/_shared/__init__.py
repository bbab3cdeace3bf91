"""Internal helpers every stage uses: array aliases, run lengths, atomic file writes.

Nothing here is public API; each module is small and has no phaselabel imports of its own, so any
layer may use it without creating an import cycle.
"""
