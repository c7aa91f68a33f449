"""The mathematics: pure functions of arrays (docs/ARCHITECTURE.md)."""
