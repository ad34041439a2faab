//! Functions shared by the benchmarks.
