"""Speed and learning benchmarks (scripts; run from the repository root, not run by CI)."""
