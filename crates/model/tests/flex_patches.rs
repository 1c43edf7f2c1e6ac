//! The operations that vendor/patches changes in burn-flex, each against a plain reference
//! written out here in f64, gradients included (vendor/README.md lists the patches).

use burn::tensor::module::{batch_norm, batch_norm_train};
use burn::tensor::{Device, Tensor, TensorData};

const EPSILON: f64 = 1e-5;

/// Values in [-scale, scale] + offset from a cheap deterministic sequence.
fn values(n: usize, seed: usize, scale: f32, offset: f32) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let v = ((i * 7919 + seed * 104_729) % 1009) as f32 / 504.5 - 1.0;
            v * scale + offset
        })
        .collect()
}

fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

fn close(got: &[f32], want: &[f64], tolerance: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let err = (f64::from(g) - w).abs();
        assert!(
            err <= tolerance * (1.0 + w.abs()),
            "{what}[{i}]: {g} vs reference {w}"
        );
    }
}

/// Reference batch norm over `[n, c, plane]`: output, mean, biased variance.
fn reference_forward(
    x: &[f32],
    (n, c, plane): (usize, usize, usize),
    gamma: &[f32],
    beta: &[f32],
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let at = |b: usize, ch: usize, i: usize| (b * c + ch) * plane + i;
    let count = (n * plane) as f64;
    let mut mean = vec![0.0; c];
    let mut var = vec![0.0; c];
    for ch in 0..c {
        let all = (0..n).flat_map(|b| (0..plane).map(move |i| (b, i)));
        mean[ch] = all
            .clone()
            .map(|(b, i)| f64::from(x[at(b, ch, i)]))
            .sum::<f64>()
            / count;
        var[ch] = all
            .map(|(b, i)| (f64::from(x[at(b, ch, i)]) - mean[ch]).powi(2))
            .sum::<f64>()
            / count;
    }
    let mut out = vec![0.0; x.len()];
    for b in 0..n {
        for ch in 0..c {
            for i in 0..plane {
                let xhat = (f64::from(x[at(b, ch, i)]) - mean[ch]) / (var[ch] + EPSILON).sqrt();
                out[at(b, ch, i)] = xhat * f64::from(gamma[ch]) + f64::from(beta[ch]);
            }
        }
    }
    (out, mean, var)
}

/// Reference gradients of `sum(r * batch_norm_train(x))` for x, gamma and beta, from the
/// textbook formula.
fn reference_backward(
    x: &[f32],
    dims: (usize, usize, usize),
    gamma: &[f32],
    r: &[f32],
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (n, c, plane) = dims;
    let zeros = vec![0.0; c];
    let (_, mean, var) = reference_forward(x, dims, gamma, &zeros);
    let at = |b: usize, ch: usize, i: usize| (b * c + ch) * plane + i;
    let count = (n * plane) as f64;
    let mut dx = vec![0.0; x.len()];
    let (mut dgamma, mut dbeta) = (vec![0.0; c], vec![0.0; c]);
    for ch in 0..c {
        let inv = 1.0 / (var[ch] + EPSILON).sqrt();
        let xhat = |b, i| (f64::from(x[at(b, ch, i)]) - mean[ch]) * inv;
        let (mut sg, mut sgx) = (0.0, 0.0);
        for b in 0..n {
            for i in 0..plane {
                sg += f64::from(r[at(b, ch, i)]);
                sgx += f64::from(r[at(b, ch, i)]) * xhat(b, i);
            }
        }
        dgamma[ch] = sgx;
        dbeta[ch] = sg;
        for b in 0..n {
            for i in 0..plane {
                let g = f64::from(r[at(b, ch, i)]);
                dx[at(b, ch, i)] =
                    f64::from(gamma[ch]) * inv * (g - sg / count - xhat(b, i) * sgx / count);
            }
        }
    }
    (dx, dgamma, dbeta)
}

/// Shapes: a plane shorter than the patch's summation chunk, one spanning several chunks,
/// and a rank-3 input.
const SHAPES: [&[usize]; 3] = [&[3, 5, 7, 9], &[2, 3, 33, 35], &[4, 6, 50]];

fn split(shape: &[usize]) -> (usize, usize, usize) {
    (shape[0], shape[1], shape[2..].iter().product())
}

#[test]
fn batch_norm_train_forward_matches_the_reference() {
    let device = Device::flex();
    for (k, shape) in SHAPES.iter().enumerate() {
        let dims = split(shape);
        let x = values(shape.iter().product(), k, 3.0, 2.0);
        let gamma = values(dims.1, k + 10, 0.5, 1.0);
        let beta = values(dims.1, k + 20, 0.5, 0.0);
        let (want, mean, var) = reference_forward(&x, dims, &gamma, &beta);
        let t = |v: &[f32], s: &[usize]| {
            Tensor::<1>::from_data(TensorData::new(v.to_vec(), s.to_vec()), &device)
        };
        let out = batch_norm_train(
            Tensor::<3>::from_data(
                TensorData::new(x.clone(), [dims.0, dims.1, dims.2]),
                &device,
            ),
            t(&gamma, &[dims.1]),
            t(&beta, &[dims.1]),
            EPSILON,
        );
        close(&to_vec(out.output), &want, 1e-4, "output");
        close(&to_vec(out.mean), &mean, 1e-5, "mean");
        close(&to_vec(out.variance), &var, 1e-5, "variance");
    }
}

#[test]
fn batch_norm_inference_matches_the_reference_on_a_strided_input() {
    let device = Device::flex();
    let (n, c, h, w) = (2, 4, 6, 5);
    let x = values(n * c * h * w, 3, 2.0, -1.0);
    let gamma = values(c, 4, 0.5, 1.0);
    let beta = values(c, 5, 0.5, 0.0);
    let mean = values(c, 6, 1.0, -1.0);
    let var: Vec<f32> = values(c, 7, 0.4, 0.6);
    // Built as [n, h, w, c] and permuted: the kernel must honour strides.
    let mut nhwc = vec![0.0f32; x.len()];
    for b in 0..n {
        for ch in 0..c {
            for i in 0..h * w {
                nhwc[(b * h * w + i) * c + ch] = x[(b * c + ch) * h * w + i];
            }
        }
    }
    let input =
        Tensor::<4>::from_data(TensorData::new(nhwc, [n, h, w, c]), &device).permute([0, 3, 1, 2]);
    let t = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [c]), &device);
    let got = to_vec(batch_norm(
        input,
        t(&gamma),
        t(&beta),
        t(&mean),
        t(&var),
        EPSILON,
    ));
    let mut want = vec![0.0f64; x.len()];
    for b in 0..n {
        for ch in 0..c {
            for i in 0..h * w {
                let j = (b * c + ch) * h * w + i;
                let s = f64::from(gamma[ch]) / (f64::from(var[ch]) + EPSILON).sqrt();
                want[j] = (f64::from(x[j]) - f64::from(mean[ch])) * s + f64::from(beta[ch]);
            }
        }
    }
    close(&got, &want, 1e-5, "inference output");
}

#[test]
fn batch_norm_train_gradients_match_the_reference() {
    let device = Device::flex().autodiff();
    for (k, shape) in SHAPES.iter().enumerate() {
        let dims = split(shape);
        let x = values(shape.iter().product(), k + 30, 2.0, 1.0);
        let r = values(x.len(), k + 40, 1.0, 0.2);
        let gamma = values(dims.1, k + 50, 0.5, 1.0);
        let beta = values(dims.1, k + 60, 0.5, 0.0);
        let shape3 = [dims.0, dims.1, dims.2];
        let xt = Tensor::<3>::from_data(TensorData::new(x.clone(), shape3), &device).require_grad();
        let gt = Tensor::<1>::from_data(TensorData::new(gamma.clone(), [dims.1]), &device)
            .require_grad();
        let bt = Tensor::<1>::from_data(TensorData::new(beta, [dims.1]), &device).require_grad();
        let rt = Tensor::<3>::from_data(TensorData::new(r.clone(), shape3), &device);
        let out = batch_norm_train(xt.clone(), gt.clone(), bt.clone(), EPSILON).output;
        let grads = (out * rt).sum().backward();
        let (dx, dgamma, dbeta) = reference_backward(&x, dims, &gamma, &r);
        close(&to_vec(xt.grad(&grads).unwrap()), &dx, 1e-4, "x gradient");
        close(
            &to_vec(gt.grad(&grads).unwrap()),
            &dgamma,
            1e-4,
            "gamma gradient",
        );
        close(
            &to_vec(bt.grad(&grads).unwrap()),
            &dbeta,
            1e-4,
            "beta gradient",
        );
    }
}

/// The reference gradient itself, against central finite differences of the reference
/// forward, so that the comparison above does not share a mistake with the kernel.
#[test]
fn the_reference_gradient_agrees_with_finite_differences() {
    let dims = (2, 2, 5);
    let x = values(20, 1, 2.0, 0.5);
    let r = values(20, 2, 1.0, 0.3);
    let gamma = [0.7f32, 1.3];
    let beta = [0.0f32, 0.0];
    let (dx, _, _) = reference_backward(&x, dims, &gamma, &r);
    let loss = |x: &[f32]| -> f64 {
        let (out, _, _) = reference_forward(x, dims, &gamma, &beta);
        out.iter().zip(&r).map(|(o, &ri)| o * f64::from(ri)).sum()
    };
    for i in 0..x.len() {
        let h = 1e-3f32;
        let (mut up, mut down) = (x.clone(), x.clone());
        up[i] += h;
        down[i] -= h;
        let numeric = (loss(&up) - loss(&down)) / (2.0 * f64::from(h));
        assert!(
            (numeric - dx[i]).abs() < 1e-3,
            "x[{i}]: {numeric} vs {}",
            dx[i]
        );
    }
}

/// One convolution's shapes and options for the weight-gradient cases.
struct ConvCase {
    batch: usize,
    c_in: usize,
    c_out: usize,
    size: [usize; 2],
    kernel: [usize; 2],
    stride: [usize; 2],
    padding: [(usize, usize); 2],
    dilation: [usize; 2],
    groups: usize,
}

/// The U-Net's 3x3 convolutions, a batch larger than the thread count, an image `wide`
/// columns wide with 32 channels (several bands of rows per image), strides, dilation,
/// asymmetric padding, groups (depthwise included) and a 1x1 kernel.
fn conv_cases(wide: usize) -> Vec<ConvCase> {
    #[rustfmt::skip]
    type Row = (usize, usize, usize, [usize; 2], [usize; 2], [usize; 2], [(usize, usize); 2], [usize; 2], usize);
    #[rustfmt::skip]
    let rows: [Row; 13] = [
        (2, 3, 5, [12, 12], [3, 3], [1, 1], [(1, 1), (1, 1)], [1, 1], 1),
        // EfficientNet's depthwise layers: "same" 5x5 on a 1x1 and a 2x2 plane (every tap of
        // some rows in the padding), and TensorFlow's asymmetric stride-2 padding.
        (2, 6, 6, [1, 1], [5, 5], [1, 1], [(2, 2), (2, 2)], [1, 1], 6),
        (2, 4, 4, [2, 2], [5, 5], [1, 1], [(2, 2), (2, 2)], [1, 1], 4),
        (2, 4, 4, [8, 8], [3, 3], [2, 2], [(0, 1), (0, 1)], [1, 1], 4),
        // Depthwise with odd sizes, uneven padding, stride 2 and dilation (patch 0006).
        (3, 5, 5, [9, 10], [5, 5], [2, 2], [(1, 2), (2, 2)], [1, 1], 5),
        (2, 3, 3, [11, 9], [3, 3], [1, 2], [(2, 2), (1, 2)], [2, 1], 3),
        // Planes large enough that the depthwise kernels split them over several tasks.
        (2, 3, 3, [70, 90], [3, 3], [2, 2], [(0, 1), (0, 1)], [1, 1], 3),
        (5, 4, 6, [9, 11], [3, 3], [1, 1], [(1, 1), (1, 1)], [1, 1], 1),
        (2, 32, 3, [40, wide], [3, 3], [1, 1], [(1, 1), (1, 1)], [1, 1], 1),
        (3, 2, 4, [13, 10], [3, 2], [2, 3], [(1, 0), (2, 1)], [1, 1], 1),
        (2, 3, 2, [15, 14], [3, 3], [1, 2], [(2, 2), (0, 3)], [2, 3], 1),
        (2, 4, 6, [8, 9], [3, 3], [1, 1], [(1, 1), (1, 1)], [1, 1], 2),
        (1, 2, 3, [6, 6], [1, 1], [1, 1], [(0, 0), (0, 0)], [1, 1], 1),
    ];
    rows.into_iter()
        .map(
            |(batch, c_in, c_out, size, kernel, stride, padding, dilation, groups)| ConvCase {
                batch,
                c_in,
                c_out,
                size,
                kernel,
                stride,
                padding,
                dilation,
                groups,
            },
        )
        .collect()
}

impl ConvCase {
    fn options(&self) -> burn::tensor::ops::ConvOptions<2> {
        burn::tensor::ops::ConvOptions {
            stride: self.stride,
            padding: self.padding,
            dilation: self.dilation,
            groups: self.groups,
        }
    }

    fn x_dims(&self) -> [usize; 4] {
        [self.batch, self.c_in, self.size[0], self.size[1]]
    }

    fn w_dims(&self) -> [usize; 4] {
        [
            self.c_out,
            self.c_in / self.groups,
            self.kernel[0],
            self.kernel[1],
        ]
    }

    fn y_dims(&self) -> [usize; 4] {
        let [ho, wo] = self.output();
        [self.batch, self.c_out, ho, wo]
    }

    fn output(&self) -> [usize; 2] {
        let out = |d: usize| {
            let span = self.dilation[d] * (self.kernel[d] - 1) + 1;
            (self.size[d] + self.padding[d].0 + self.padding[d].1 - span) / self.stride[d] + 1
        };
        [out(0), out(1)]
    }

    /// The input pixel under tap (`ky`, `kx`) of output pixel (`y`, `x`); `None` in the padding.
    fn tap(&self, y: usize, x: usize, ky: usize, kx: usize) -> Option<(usize, usize)> {
        let iy = (y * self.stride[0] + ky * self.dilation[0]).checked_sub(self.padding[0].0)?;
        let ix = (x * self.stride[1] + kx * self.dilation[1]).checked_sub(self.padding[1].0)?;
        (iy < self.size[0] && ix < self.size[1]).then_some((iy, ix))
    }

    /// Calls `f(x, w, y)` with the flat indices of the input, weight and output under every
    /// tap of the convolution that falls inside the image: the loop every reference shares.
    fn each_tap(&self, mut f: impl FnMut(usize, usize, usize)) {
        let [h, w] = self.size;
        let [ho, wo] = self.output();
        let (ci_g, co_g) = (self.c_in / self.groups, self.c_out / self.groups);
        let [kh, kw] = self.kernel;
        for n in 0..self.batch {
            for o in 0..self.c_out {
                let group = o / co_g;
                for i in 0..ci_g {
                    let channel = group * ci_g + i;
                    for ky in 0..kh {
                        for kx in 0..kw {
                            let wi = ((o * ci_g + i) * kh + ky) * kw + kx;
                            for y in 0..ho {
                                for x in 0..wo {
                                    let Some((iy, ix)) = self.tap(y, x, ky, kx) else {
                                        continue;
                                    };
                                    let xi = ((n * self.c_in + channel) * h + iy) * w + ix;
                                    let yi = ((n * self.c_out + o) * ho + y) * wo + x;
                                    f(xi, wi, yi);
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// dW by the definition (sum over images and output pixels of dY x the input under the
    /// tap), and for each entry the sum of the terms' magnitudes, which bounds f32 rounding.
    fn reference(&self, xs: &[f32], gs: &[f32]) -> (Vec<f64>, Vec<f64>) {
        let mut dw = vec![0.0f64; self.w_dims().iter().product()];
        let mut magnitude = dw.clone();
        self.each_tap(|xi, wi, yi| {
            let (xv, gv) = (xs[xi], gs[yi]);
            dw[wi] += f64::from(xv) * f64::from(gv);
            magnitude[wi] += f64::from(xv * gv).abs();
        });
        (dw, magnitude)
    }

    /// `got` within f32 rounding of the reference.
    fn check(&self, got: &[f32], xs: &[f32], gs: &[f32], what: &str) {
        let (want, magnitude) = self.reference(xs, gs);
        assert_eq!(got.len(), want.len(), "{what}: length");
        for (i, ((&g, &w), &m)) in got.iter().zip(&want).zip(&magnitude).enumerate() {
            assert!(
                (f64::from(g) - w).abs() <= 1e-5 * m + 1e-6,
                "{what}[{i}]: {g} vs reference {w} (terms of total size {m})"
            );
        }
    }
}

/// Patch 0003 computes 2D weight gradients: against the definition over `conv_cases`.
#[test]
fn convolution_weight_gradient_matches_the_definition() {
    use burn::tensor::module::conv2d_weight_backward;
    let device = Device::flex();
    for (k, c) in conv_cases(1100).iter().enumerate() {
        let xs = values(c.x_dims().iter().product(), k, 1.0, 0.0);
        let gs = values(c.y_dims().iter().product(), k + 100, 1.0, 0.1);
        let x = Tensor::<4>::from_data(TensorData::new(xs.clone(), c.x_dims()), &device);
        let g = Tensor::<4>::from_data(TensorData::new(gs.clone(), c.y_dims()), &device);
        let w = Tensor::<4>::zeros(c.w_dims(), &device);
        let got = to_vec(conv2d_weight_backward(x, w, g, c.options()));
        c.check(&got, &xs, &gs, &format!("case {k}"));
    }
}

/// Through autodiff, as training uses it: the convolution's weight gradient is the
/// definition's, and the same on every run.
#[test]
fn autodiff_weight_gradient_is_the_definition_and_repeatable() {
    use burn::tensor::module::conv2d;
    use burn::tensor::ops::ConvOptions;
    let device = Device::flex().autodiff();
    let c = ConvCase {
        batch: 4,
        c_in: 4,
        c_out: 8,
        size: [34, 30],
        kernel: [3, 3],
        stride: [1, 1],
        padding: [(1, 1), (1, 1)],
        dilation: [1, 1],
        groups: 1,
    };
    let xs = values(4 * 4 * 34 * 30, 7, 1.0, 0.0);
    let rs = values(4 * 8 * 34 * 30, 8, 1.0, 0.0);
    let ws = values(8 * 4 * 9, 9, 0.3, 0.0);
    let run = || {
        let x = Tensor::<4>::from_data(TensorData::new(xs.clone(), [4, 4, 34, 30]), &device);
        let w = Tensor::<4>::from_data(TensorData::new(ws.clone(), [8, 4, 3, 3]), &device)
            .require_grad();
        let r = Tensor::<4>::from_data(TensorData::new(rs.clone(), [4, 8, 34, 30]), &device);
        let y = conv2d(
            x,
            w.clone(),
            None,
            ConvOptions::new([1, 1], [1, 1], [1, 1], 1),
        );
        let grads = (y * r).sum().backward();
        to_vec(w.grad(&grads).unwrap())
    };
    let first = run();
    c.check(&first, &xs, &rs, "autodiff weight gradient");
    assert_eq!(first, run(), "two runs gave different weight gradients");
}

impl ConvCase {
    /// y = conv2d(x, w) + bias by the definition.
    fn forward_reference(&self, xs: &[f32], ws: &[f32], bias: &[f32]) -> Vec<f64> {
        let [_, c_out, ho, wo] = self.y_dims();
        let mut y: Vec<f64> = (0..self.batch * c_out * ho * wo)
            .map(|yi| f64::from(bias[yi / (ho * wo) % c_out]))
            .collect();
        self.each_tap(|xi, wi, yi| y[yi] += f64::from(xs[xi]) * f64::from(ws[wi]));
        y
    }
}

/// Patch 0004's forward convolution, against the definition, bias included, over
/// `conv_cases`.
#[test]
fn convolution_forward_matches_the_definition() {
    use burn::tensor::module::conv2d;
    let device = Device::flex();
    for (k, c) in conv_cases(300).iter().enumerate() {
        let xs = values(c.x_dims().iter().product(), k + 200, 1.0, 0.0);
        let ws = values(c.w_dims().iter().product(), k + 300, 0.5, 0.0);
        let bias = values(c.c_out, k + 400, 0.5, 0.0);
        let x = Tensor::<4>::from_data(TensorData::new(xs.clone(), c.x_dims()), &device);
        let w = Tensor::<4>::from_data(TensorData::new(ws.clone(), c.w_dims()), &device);
        let b = Tensor::<1>::from_data(TensorData::new(bias.clone(), [c.c_out]), &device);
        let got = to_vec(conv2d(x, w, Some(b), c.options()));
        assert_eq!(got.len(), c.y_dims().iter().product::<usize>());
        let want = c.forward_reference(&xs, &ws, &bias);
        close(&got, &want, 1e-4, &format!("case {k}"));
    }
}

/// Patch 0004 routes unit-stride transposed convolutions (every 3x3 layer's input gradient)
/// through the forward convolution with a flipped kernel: against the definition of the
/// transposed convolution, and as the input gradient through autodiff.
#[test]
fn unit_stride_transposed_convolution_and_input_gradient_match_the_definition() {
    use burn::tensor::module::{conv_transpose2d, conv2d};
    use burn::tensor::ops::{ConvOptions, ConvTransposeOptions};
    let (n, ci, co, h, w, k) = (2usize, 5usize, 3usize, 11usize, 9usize, 3usize);
    for pad in [0usize, 1, 2] {
        let xs = values(n * ci * h * w, pad + 500, 1.0, 0.0);
        let ws = values(ci * co * k * k, pad + 600, 0.5, 0.0);
        let bias = values(co, pad + 700, 0.5, 0.0);
        let (ho, wo) = (h + k - 1 - 2 * pad, w + k - 1 - 2 * pad);
        // y[n, j, oy, ox] = bias[j] + sum over i, ky, kx with oy = iy + ky - pad.
        let mut want = vec![0.0f64; n * co * ho * wo];
        for b in 0..n {
            for j in 0..co {
                for oy in 0..ho {
                    for ox in 0..wo {
                        let mut sum = f64::from(bias[j]);
                        for i in 0..ci {
                            for ky in 0..k {
                                for kx in 0..k {
                                    let iy = oy as isize + pad as isize - ky as isize;
                                    let ix = ox as isize + pad as isize - kx as isize;
                                    if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                        continue;
                                    }
                                    let xv = xs[((b * ci + i) * h + iy as usize) * w + ix as usize];
                                    sum += f64::from(xv)
                                        * f64::from(ws[((i * co + j) * k + ky) * k + kx]);
                                }
                            }
                        }
                        want[((b * co + j) * ho + oy) * wo + ox] = sum;
                    }
                }
            }
        }
        let device = Device::flex();
        let got = to_vec(conv_transpose2d(
            Tensor::<4>::from_data(TensorData::new(xs.clone(), [n, ci, h, w]), &device),
            Tensor::<4>::from_data(TensorData::new(ws.clone(), [ci, co, k, k]), &device),
            Some(Tensor::<1>::from_data(
                TensorData::new(bias.clone(), [co]),
                &device,
            )),
            ConvTransposeOptions::new([1, 1], [pad, pad], [0, 0], [1, 1], 1),
        ));
        close(&got, &want, 1e-4, &format!("transposed, padding {pad}"));
    }
    // The input gradient of a 3x3 convolution: dx = sum over taps of w x dy, by definition.
    let device = Device::flex().autodiff();
    let (n, ci, co, h, w) = (2usize, 3usize, 4usize, 10usize, 7usize);
    let xs = values(n * ci * h * w, 800, 1.0, 0.0);
    let ws = values(co * ci * 9, 801, 0.5, 0.0);
    let rs = values(n * co * h * w, 802, 1.0, 0.0);
    let x = Tensor::<4>::from_data(TensorData::new(xs, [n, ci, h, w]), &device).require_grad();
    let y = conv2d(
        x.clone(),
        Tensor::<4>::from_data(TensorData::new(ws.clone(), [co, ci, 3, 3]), &device),
        None,
        ConvOptions::new([1, 1], [1, 1], [1, 1], 1),
    );
    let r = Tensor::<4>::from_data(TensorData::new(rs.clone(), [n, co, h, w]), &device);
    let grads = (y * r).sum().backward();
    let got = to_vec(x.grad(&grads).unwrap());
    let mut want = vec![0.0f64; n * ci * h * w];
    for b in 0..n {
        for o in 0..co {
            for oy in 0..h {
                for ox in 0..w {
                    let g = f64::from(rs[((b * co + o) * h + oy) * w + ox]);
                    for i in 0..ci {
                        for ky in 0..3 {
                            for kx in 0..3 {
                                let (iy, ix) = (oy + ky, ox + kx);
                                if iy < 1 || ix < 1 || iy > h || ix > w {
                                    continue;
                                }
                                let wv = f64::from(ws[((o * ci + i) * 3 + ky) * 3 + kx]);
                                want[((b * ci + i) * h + iy - 1) * w + ix - 1] += g * wv;
                            }
                        }
                    }
                }
            }
        }
    }
    close(&got, &want, 1e-4, "input gradient");
}

impl ConvCase {
    /// dx of sum(r x conv2d(x, w)) by the definition: every tap's weight times the output
    /// gradient, added at the input pixel under the tap.
    fn input_gradient_reference(&self, ws: &[f32], rs: &[f32]) -> Vec<f64> {
        let mut dx = vec![0.0f64; self.x_dims().iter().product()];
        self.each_tap(|xi, wi, yi| dx[xi] += f64::from(rs[yi]) * f64::from(ws[wi]));
        dx
    }
}

/// The input gradient through autodiff over `conv_cases`: burn's transposed convolutions,
/// patch 0004's flipped-kernel route and patch 0006's depthwise kernel, against the
/// definition.
#[test]
fn autodiff_input_gradient_matches_the_definition() {
    use burn::tensor::module::conv2d;
    let device = Device::flex().autodiff();
    for (k, c) in conv_cases(70).iter().enumerate() {
        let xs = values(c.x_dims().iter().product(), k + 900, 1.0, 0.0);
        let ws = values(c.w_dims().iter().product(), k + 901, 0.5, 0.0);
        let rs = values(c.y_dims().iter().product(), k + 902, 1.0, 0.1);
        let x = Tensor::<4>::from_data(TensorData::new(xs, c.x_dims()), &device).require_grad();
        let w = Tensor::<4>::from_data(TensorData::new(ws.clone(), c.w_dims()), &device);
        let r = Tensor::<4>::from_data(TensorData::new(rs.clone(), c.y_dims()), &device);
        let grads = (conv2d(x.clone(), w, None, c.options()) * r)
            .sum()
            .backward();
        let got = to_vec(x.grad(&grads).unwrap());
        let want = c.input_gradient_reference(&ws, &rs);
        close(&got, &want, 1e-4, &format!("case {k}"));
    }
}

/// Patch 0001 still decides the path of 1D and 3D weight gradients (burn computes them as a
/// convolution whose kernel is the output gradient): a 1D one through autodiff, against the
/// definition.
#[test]
fn one_dimensional_weight_gradient_matches_the_definition() {
    use burn::tensor::module::conv1d;
    use burn::tensor::ops::ConvOptions;
    let device = Device::flex().autodiff();
    let (n, ci, co, len) = (2usize, 3usize, 4usize, 300usize);
    let xs = values(n * ci * len, 900, 1.0, 0.0);
    let rs = values(n * co * len, 901, 1.0, 0.0);
    let ws = values(co * ci * 3, 902, 0.5, 0.0);
    let x = Tensor::<3>::from_data(TensorData::new(xs.clone(), [n, ci, len]), &device);
    let w = Tensor::<3>::from_data(TensorData::new(ws, [co, ci, 3]), &device).require_grad();
    let r = Tensor::<3>::from_data(TensorData::new(rs.clone(), [n, co, len]), &device);
    let y = conv1d(x, w.clone(), None, ConvOptions::new([1], [1], [1], 1));
    let grads = (y * r).sum().backward();
    let got = to_vec(w.grad(&grads).unwrap());
    let mut want = vec![0.0f64; co * ci * 3];
    for o in 0..co {
        for i in 0..ci {
            for k in 0..3 {
                let mut sum = 0.0f64;
                for b in 0..n {
                    for t in 0..len {
                        let at = t + k;
                        if at < 1 || at > len {
                            continue;
                        }
                        sum += f64::from(xs[(b * ci + i) * len + at - 1])
                            * f64::from(rs[(b * co + o) * len + t]);
                    }
                }
                want[(o * ci + i) * 3 + k] = sum;
            }
        }
    }
    close(&got, &want, 1e-3, "1D weight gradient");
}

/// Patch 0007's 2x2 max pooling at stride 2, against the definition: per window the first
/// maximum in row-major order, a NaN always winning (the last NaN), the index within the
/// input plane. Values from a few levels, so windows hold ties; odd sizes drop the last row
/// and column. The gradient through autodiff lands on the winners.
#[test]
fn two_by_two_max_pooling_matches_the_definition() {
    use burn::tensor::Int;
    use burn::tensor::module::{max_pool2d, max_pool2d_with_indices};
    use burn::tensor::ops::MaxPoolOptions;
    let options = || MaxPoolOptions::new([2, 2]).with_stride([2, 2]);
    let device = Device::flex().autodiff();
    for (k, dims) in [[2, 3, 6, 8], [1, 2, 7, 5], [3, 1, 2, 2], [1, 40, 9, 130]]
        .into_iter()
        .enumerate()
    {
        let [b, c, h, w] = dims;
        let n = b * c * h * w;
        let mut xs: Vec<f32> = values(n, k + 950, 2.0, 0.0)
            .into_iter()
            .map(|v| v.round())
            .collect();
        for i in (k..n).step_by(29) {
            xs[i] = f32::NAN;
        }
        let (ho, wo) = (h / 2, w / 2);
        let (mut want, mut want_at) = (Vec::new(), Vec::new());
        for plane in 0..b * c {
            let src = &xs[plane * h * w..(plane + 1) * h * w];
            for oy in 0..ho {
                for ox in 0..wo {
                    let window = [0, 1, w, w + 1].map(|d| 2 * oy * w + 2 * ox + d);
                    let mut at = window[0];
                    for &p in &window[1..] {
                        if src[p] > src[at] || src[p].is_nan() {
                            at = p;
                        }
                    }
                    want.push(src[at]);
                    want_at.push(at as i64);
                }
            }
        }
        let same = |got: &[f32], what: &str| {
            assert_eq!(got.len(), want.len(), "{what}: length");
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert!(
                    g == w || (g.is_nan() && w.is_nan()),
                    "{what} {dims:?} [{i}]: {g} vs {w}"
                );
            }
        };
        let x = Tensor::<4>::from_data(TensorData::new(xs.clone(), dims), &device).require_grad();
        let plain = max_pool2d(x.clone().inner(), options());
        same(&to_vec(plain), "values");
        let (pooled, at): (Tensor<4>, Tensor<4, Int>) =
            max_pool2d_with_indices(x.clone(), options());
        same(&to_vec(pooled.clone()), "values with indices");
        let got_at = at.into_data().convert::<i64>().try_to_vec::<i64>().unwrap();
        assert_eq!(got_at, want_at, "indices {dims:?}");
        let r: Vec<f32> = (0..want.len()).map(|i| 1.0 + i as f32).collect();
        let r = Tensor::<4>::from_data(TensorData::new(r, [b, c, ho, wo]), &device);
        let grads = (pooled * r).sum().backward();
        let grad = to_vec(x.grad(&grads).unwrap());
        for (o, &at) in want_at.iter().enumerate() {
            let plane = o / (ho * wo);
            let g = grad[plane * h * w + at as usize];
            assert!(
                g == 1.0 + o as f32 || g.is_nan(),
                "gradient {dims:?} [{o}]: {g}"
            );
        }
    }
}
