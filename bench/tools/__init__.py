"""Developer tools: benchmarks (perf), the results table, A/B rides against another commit."""
