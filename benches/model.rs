//! Speed of the networks on the CPU: E forward (one observation, as the node computes
//! x_v once per area: the frozen E the node runs, and candle's, `_candle`), a training
//! step of E (batch 64; on `train::cnn` as training runs it, and in candle, `_candle`),
//! D(4) on 37 cached areas (one instruction's scoring) and one CGAN epoch (D and G,
//! batch 50), D and G both on `model::discriminator` (what training and the node run) and in
//! candle (`_candle`). Compare with benches/reference/networks_torch.py, the same
//! shapes in PyTorch. `measure_area` is what a capture computes besides E: the free
//! squares, flat holes included, of the default table area's shipped observation.

use candle_core::{DType, Device, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};
use mmcgan::depth::DepthImage;
use mmcgan::geometry::Meta;
use mmcgan::measure::{AreaMap, measure};
use mmcgan::model::discriminator::FastD;
use mmcgan::model::discriminator::{
    DiscriminatorConfig, GanTraining, Inputs, Method, structure_hidden,
};
use mmcgan::model::extractor::{ExtractorConfig, VisualInput};
use mmcgan::rng::Rng;
use mmcgan::train::cnn::FastE;
use mmcgan::train::gan::{FeatureSet, TrialSpec, train_trial, train_trial_candle};
use mmcgan::train::plain::AdamConfig;
use mmcgan::train::reference::extractor::Extractor;
use mmcgan::train::reference::gan::Discriminator;
use mmcgan::train::reference::layers::{Adam, cross_entropy, uniform};

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn bench(c: &mut Criterion) {
    let dev = Device::Cpu;
    let mut rng = Rng::new(1);
    let e = Extractor::new(ExtractorConfig::paper(), 1).expect("E");
    let (h, w) = e.config.input_size();
    let one = uniform(&mut rng, &[1, h, w, 2], 1.0, DType::F32, &dev).expect("x");
    let meta1 = Tensor::ones((1, 3), DType::F32, &dev).expect("meta");
    let batch = uniform(&mut rng, &[64, h, w, 2], 1.0, DType::F32, &dev).expect("x");
    let meta64 = Tensor::ones((64, 3), DType::F32, &dev).expect("meta");
    let y64 = Tensor::new(&[1u32; 64], &dev).expect("y");
    let mut g = c.benchmark_group("model");
    g.sample_size(10);
    // config/areas.toml's table-1/near-left and its observation.
    let frame = DepthImage::read_png(std::path::Path::new(
        "config/observations/table-1-near-left.png",
    ))
    .expect("the shipped observation")
    .to_metres();
    let meta = Meta {
        camera_height_m: 1.108915,
        target_height_m: 0.72,
        camera_angle_rad: -0.525594,
    };
    let table = AreaMap {
        furniture: mmcgan::domain::furniture::FurnitureKind::Table,
        size_m: [0.45, 0.533333],
        clearance_m: f64::INFINITY,
        reach_depth_m: 0.225,
        side_edges_m: Some([-1.333333, 0.266667]),
    };
    g.bench_function("measure_area", |b| b.iter(|| measure(&frame, meta, &table)));
    // The frozen E, as the node runs a capture, then candle's forward.
    let frozen = e.frozen().expect("frozen E");
    let one_input = VisualInput {
        planes: one.flatten_all().expect("x").to_vec1().expect("x"),
        meta: vec![1.0; 3],
    };
    g.bench_function("extractor_forward_1", |b| {
        b.iter(|| frozen.features(&one_input).expect("fwd"))
    });
    g.bench_function("extractor_forward_1_candle", |b| {
        b.iter(|| e.forward(&one, &meta1, None).expect("fwd"))
    });
    // The step as training runs it (train::cnn), then on candle's autograd.
    let xs: Vec<f32> = batch.flatten_all().expect("x").to_vec1().expect("x");
    let inputs: Vec<VisualInput> = xs
        .chunks_exact(h * w * 2)
        .map(|p| VisualInput {
            planes: p.to_vec(),
            meta: vec![1.0; 3],
        })
        .collect();
    let refs: Vec<&VisualInput> = inputs.iter().collect();
    let labels = [1u32; 64];
    let mut fast = FastE::from_candle(&e).expect("fast E");
    let mut fast_adam = AdamConfig::new(5e-4, 0.9, 0.999);
    let mut drng = Rng::new(2);
    g.bench_function("extractor_train_step_64", |b| {
        b.iter(|| {
            fast.forward(&refs, Some(&mut drng)).expect("fwd");
            let step = fast.loss_backward(&labels, None, None);
            fast_adam.step(fast.params_mut());
            step.loss
        })
    });
    let mut adam = Adam::new(e.params.trainable(), 5e-4, 0.9, 0.999).expect("adam");
    g.bench_function("extractor_train_step_64_candle", |b| {
        b.iter(|| {
            let (logits, _) = e.forward(&batch, &meta64, Some(&mut drng)).expect("fwd");
            adam.backward_step(&cross_entropy(&logits, &y64).expect("ce"))
                .expect("step")
        })
    });
    let d = Discriminator::new(
        DiscriminatorConfig {
            inputs: Inputs::ICV,
            input_dim: 600,
            structure: 4,
            hidden: structure_hidden(4).expect("(4)").to_vec(),
            method: Method::Cgan,
        },
        1,
    )
    .expect("D");
    let areas = uniform(&mut rng, &[37, 600], 1.0, DType::F32, &dev).expect("x");
    g.bench_function("discriminator4_37_areas_candle", |b| {
        b.iter(|| d.probabilities(&areas).expect("p"))
    });
    // The same D on model::discriminator, as training and the node run it.
    let mut fast = FastD::from_candle(&d).expect("fast D");
    let rows: Vec<f32> = areas.flatten_all().expect("x").to_vec1().expect("x");
    g.bench_function("discriminator4_37_areas", |b| {
        b.iter(|| fast.class_logits(&rows, 37))
    });
    // One epoch of CGAN training on 1070 random samples = 22 GAN steps of batch 50.
    let n = 1070;
    let data = FeatureSet {
        layout: mmcgan::model::discriminator::Layout::equal(200),
        x: (0..n * 600).map(|_| rng.normal() as f32).collect(),
        y: (0..n).map(|i| (i % 4) as u32).collect(),
        train: (0..n).collect(),
        valid: Vec::new(),
        test: Vec::new(),
    };
    let training = GanTraining {
        epochs: 1,
        ..GanTraining::paper()
    };
    let spec = TrialSpec {
        method: Method::Cgan,
        inputs: Inputs::ICV,
        structure: 4,
        seed: 1,
    };
    g.bench_function("cgan4_epoch_22_steps", |b| {
        b.iter(|| {
            train_trial(spec, &training, &data)
                .expect("trial")
                .0
                .epochs
                .len()
        })
    });
    g.bench_function("cgan4_epoch_22_steps_candle", |b| {
        b.iter(|| {
            train_trial_candle(spec, &training, &data)
                .expect("trial")
                .0
                .epochs
                .len()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
