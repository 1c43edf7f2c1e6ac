//! Where a training step's convolution time goes: forward, input gradient and weight gradient
//! of each 3x3 convolution of the width-16 U-Net at 256x256, batch 4, on the CPU (flex).
//! `cargo run --profile dev -p energymap-model --example conv_profile -- [batch] [size]`

use std::time::Instant;

use burn::tensor::module::{conv_transpose2d, conv2d, conv2d_weight_backward};
use burn::tensor::ops::{ConvOptions, ConvTransposeOptions};
use burn::tensor::{Distribution, Tensor};

fn main() {
    energymap_model::keep_freed_memory();
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let batch = args.first().copied().unwrap_or(4);
    let size = args.get(1).copied().unwrap_or(256);
    let device = energymap_model::device("cpu").expect("the CPU device");
    let layers = [
        (0, 4, 16),
        (0, 16, 16),
        (0, 32, 16),
        (1, 16, 32),
        (1, 32, 32),
        (1, 64, 32),
        (2, 32, 64),
        (2, 64, 64),
        (2, 128, 64),
        (3, 64, 128),
        (3, 128, 128),
        (3, 256, 128),
        (4, 128, 256),
        (4, 256, 256),
    ];
    let (mut tf, mut tx, mut tw) = (0.0, 0.0, 0.0);
    println!("level cin cout: forward / input grad / weight grad (ms), GFLOP/s forward");
    for (level, cin, cout) in layers {
        let s = size >> level;
        let x = Tensor::<4>::random([batch, cin, s, s], Distribution::Default, &device);
        let w = Tensor::<4>::random([cout, cin, 3, 3], Distribution::Default, &device);
        let g = Tensor::<4>::random([batch, cout, s, s], Distribution::Default, &device);
        let opts = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
        let time = |f: &dyn Fn() -> Tensor<4>| {
            f().into_data();
            let t = Instant::now();
            for _ in 0..3 {
                f().into_data();
            }
            t.elapsed().as_secs_f64() / 3.0 * 1e3
        };
        let f = time(&|| conv2d(x.clone(), w.clone(), None, opts.clone()));
        let xg = time(&|| {
            conv_transpose2d(
                g.clone(),
                w.clone(),
                None,
                ConvTransposeOptions::new([1, 1], [1, 1], [0, 0], [1, 1], 1),
            )
        });
        let wg = time(&|| conv2d_weight_backward(x.clone(), w.clone(), g.clone(), opts.clone()));
        let flop = 2.0 * (batch * s * s * cin * cout * 9) as f64;
        println!(
            "{level} {cin:>3} {cout:>3}: {f:8.1} / {xg:8.1} / {wg:8.1}   {:.1}",
            flop / (f * 1e-3) / 1e9
        );
        tf += f;
        tx += xg;
        tw += wg;
    }
    println!("total: forward {tf:.0} ms, input grad {tx:.0} ms, weight grad {tw:.0} ms");
}
