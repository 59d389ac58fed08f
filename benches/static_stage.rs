//! Static-stage speed: reading a binary PLY through typed setters against ply-rs-bw's generic
//! element path, over cloud sizes.
#![allow(clippy::unwrap_used)] // tests and benchmarks may panic on a failed step
#![allow(missing_docs)] // criterion_main! defines an undocumented main

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use roadtwin::domain::PointCloud;
use roadtwin::formats::ply;

fn cloud(n: usize) -> PointCloud {
    PointCloud {
        positions: (0..n)
            .map(|i| {
                [
                    i as f64 * 0.01,
                    (i % 1000) as f64,
                    290.0 + (i % 7) as f64 * 0.01,
                ]
            })
            .collect(),
        colors: Some((0..n).map(|i| [(i % 256) as u8, 100, 50]).collect()),
        normals: None,
        labels: Some((0..n).map(|i| (i % 9) as u8).collect()),
    }
}

fn read_ply(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut group = c.benchmark_group("ply_read");
    group.sample_size(10);
    for n in [100_000usize, 1_000_000] {
        let path = dir.path().join(format!("c{n}.ply"));
        ply::write(&path, &cloud(n), &[]).expect("write");
        assert_eq!(ply::read(&path).expect("read").len(), n);
        group.bench_with_input(BenchmarkId::new("typed", n), &path, |b, p| {
            b.iter(|| ply::read(p).expect("read"))
        });
        group.bench_with_input(BenchmarkId::new("generic_elements", n), &path, |b, p| {
            b.iter(|| {
                let mut f = std::io::BufReader::new(std::fs::File::open(p).expect("open"));
                let parser = ply_rs_bw::parser::Parser::<ply_rs_bw::ply::DefaultElement>::new();
                parser.read_ply(&mut f).expect("read")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, read_ply);
criterion_main!(benches);
