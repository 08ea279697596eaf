//! Placeholder: filled in by its issue.

use criterion::Criterion;

pub fn benches(_c: &mut Criterion) {}
