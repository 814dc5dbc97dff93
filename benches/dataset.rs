//! Data set generation speed: samples per second (planning, rendering and the sensor
//! model, PNG encoding), measured on the paper preset.

use criterion::{Criterion, criterion_group, criterion_main};
use mmcgan::dataset::generate::{self, GenOptions, Preset};

fn bench(c: &mut Criterion) {
    let mut opts = GenOptions::new(Preset::Paper, 1);
    opts.samples = 64;
    let plan = generate::plan(&opts).expect("plan");
    let (cat, planned) = (&plan.catalog, &plan.samples);
    let mut g = c.benchmark_group("dataset");
    g.sample_size(20);
    g.bench_function("render_one_frame", |b| {
        let mut i = 0;
        b.iter(|| {
            let img = generate::render(cat, &planned[i % planned.len()], &opts);
            i += 1;
            img
        })
    });
    g.bench_function("render_and_encode_png", |b| {
        let mut i = 0;
        b.iter(|| {
            let img = generate::render(cat, &planned[i % planned.len()], &opts);
            i += 1;
            let mut buf = Vec::with_capacity(700_000);
            img.encode_png(&mut buf).expect("encode");
            buf.len()
        })
    });
    g.bench_function("plan_64_samples", |b| {
        b.iter(|| generate::plan(&opts).expect("plan").samples.len())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
