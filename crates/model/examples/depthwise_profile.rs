//! Where EfficientNet-Lite0's depthwise convolutions spend a training step: forward, input
//! gradient (a transposed convolution) and weight gradient of each depthwise layer at the
//! U-Net's 256 px input, batch 4, on the CPU (flex).
//! `cargo run --profile dev -p energymap-model --example depthwise_profile -- [batch] [size]`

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
    // (channels, input stride, kernel, stride) of each depthwise layer, in order.
    let layers = [
        (32, 2, 3, 1),
        (96, 2, 3, 2),
        (144, 4, 3, 1),
        (144, 4, 5, 2),
        (240, 8, 5, 1),
        (240, 8, 3, 2),
        (480, 16, 3, 1),
        (480, 16, 3, 1),
        (480, 16, 5, 1),
        (672, 16, 5, 1),
        (672, 16, 5, 1),
        (672, 16, 5, 2),
        (1152, 32, 5, 1),
        (1152, 32, 5, 1),
        (1152, 32, 5, 1),
        (1152, 32, 3, 1),
    ];
    let time = |f: &mut dyn FnMut()| {
        f();
        let t = Instant::now();
        for _ in 0..3 {
            f();
        }
        t.elapsed().as_secs_f64() / 3.0 * 1e3
    };
    let (mut fwd, mut input, mut weight) = (0.0, 0.0, 0.0);
    for (c, at, k, stride) in layers {
        let side = size / at;
        let out = side.div_ceil(stride);
        let total = ((out - 1) * stride + k).saturating_sub(side);
        let pad = [(total / 2, total - total / 2); 2];
        let x = Tensor::<4>::random([batch, c, side, side], Distribution::Default, &device);
        let w = Tensor::<4>::random([c, 1, k, k], Distribution::Default, &device);
        let g = Tensor::<4>::random([batch, c, out, out], Distribution::Default, &device);
        let options = ConvOptions::new_with_padding([stride; 2], pad, [1, 1], c);
        let f = time(&mut || {
            conv2d(x.clone(), w.clone(), None, options.clone()).into_data();
        });
        // The input gradient as autodiff computes it: the transposed convolution.
        let t_options = ConvTransposeOptions::new([stride; 2], [pad[0].0; 2], [0, 0], [1, 1], c);
        let i = time(&mut || {
            conv_transpose2d(g.clone(), w.clone(), None, t_options.clone()).into_data();
        });
        let wg = time(&mut || {
            conv2d_weight_backward(x.clone(), w.clone(), g.clone(), options.clone()).into_data();
        });
        println!(
            "{c:>5} ch {side:>4} px k{k} s{stride}: forward {f:7.2} ms, input grad {i:7.2} ms, weight grad {wg:7.2} ms"
        );
        (fwd, input, weight) = (fwd + f, input + i, weight + wg);
    }
    println!(
        "depthwise layers, batch {batch}, {size} px: forward {fwd:.1} ms, input grad {input:.1} ms, weight grad {weight:.1} ms, in all {:.1} ms",
        fwd + input + weight
    );
    // The 1x1 expansions and projections beside them (forward only), for scale.
    let pointwise = [
        (32, 16, 2),
        (16, 96, 2),
        (96, 24, 4),
        (24, 144, 4),
        (144, 24, 4),
        (144, 40, 8),
        (40, 240, 8),
        (240, 40, 8),
        (240, 80, 16),
        (80, 480, 16),
        (480, 80, 16),
        (480, 112, 16),
        (112, 672, 16),
        (672, 112, 16),
        (672, 192, 32),
        (192, 1152, 32),
        (1152, 192, 32),
        (1152, 320, 32),
    ];
    let mut total = 0.0;
    for (c_in, c_out, at) in pointwise {
        let side = size / at;
        let x = Tensor::<4>::random([batch, c_in, side, side], Distribution::Default, &device);
        let w = Tensor::<4>::random([c_out, c_in, 1, 1], Distribution::Default, &device);
        let options = ConvOptions::new([1, 1], [0, 0], [1, 1], 1);
        total += time(&mut || {
            conv2d(x.clone(), w.clone(), None, options.clone()).into_data();
        });
    }
    println!("1x1 convolutions of the encoder (one of each shape), forward: {total:.1} ms");
}
