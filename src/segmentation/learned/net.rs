//! The network: a small fully convolutional encoder–decoder on candle's CPU backend.
//!
//! Three stride-2 convolutions take the input to 1/8, two dilated residual convolutions
//! widen the context to about 110 input pixels, and two decoder stages with skip connections
//! come back to 1/2 of the input, where a 1×1 head gives one logit per class. Every
//! convolution but the head is followed by group normalisation (Wu and He, ECCV 2018; groups
//! of four channels, so it does not depend on the batch) and a ReLU. At the default
//! input (a quarter of the frame) an output cell is 8×8 frame pixels; the post-processing
//! ([`crate::segmentation::postprocess`]) refines the boundary at full resolution.

use candle_core::{CpuStorage, CustomOp1, CustomOp2, DType, Device, Layout, Shape, Tensor, Var};
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Input pixels per output cell.
pub const OUTPUT_STRIDE: usize = 2;
/// The input's sides must be multiples of this (three stride-2 stages).
pub const INPUT_MULTIPLE: usize = 8;

/// One convolution: name, input and output channels, kernel side, stride, dilation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Layer {
    name: &'static str,
    input: usize,
    output: usize,
    kernel: usize,
    stride: usize,
    dilation: usize,
}

impl Layer {
    fn padding(&self) -> usize {
        self.dilation * (self.kernel - 1) / 2
    }
}

/// The layers of a network with `inputs` input channels, `c` base channels and `classes`
/// outputs, in forward order.
fn layers(inputs: usize, c: usize, classes: usize) -> [Layer; 10] {
    let l = |name, input, output, kernel, stride, dilation| Layer { name, input, output, kernel, stride, dilation };
    [
        l("enc1", inputs, c, 3, 2, 1),
        l("enc2", c, 2 * c, 3, 2, 1),
        l("enc3", 2 * c, 3 * c, 3, 2, 1),
        l("ctx1", 3 * c, 3 * c, 3, 1, 2),
        l("ctx2", 3 * c, 3 * c, 3, 1, 4),
        l("dec2_mix", 5 * c, 2 * c, 1, 1, 1),
        l("dec2", 2 * c, 2 * c, 3, 1, 1),
        l("dec1_mix", 3 * c, c, 1, 1, 1),
        l("dec1", c, c, 3, 1, 1),
        l("head", c, classes, 1, 1, 1),
    ]
}

/// Channels per normalisation group.
const GROUP_CHANNELS: usize = 4;
/// The group normalisation's ε.
const NORM_EPS: f64 = 1e-5;

/// The weights of a network: per layer a kernel `[out, in, k, k]`, a bias `[out]`, and but
/// for the head a normalisation scale and shift `[out]`.
#[derive(Debug)]
pub struct SegNet {
    layers: [Layer; 10],
    /// Per layer in layer order: kernel, bias, then (not the head) scale and shift.
    params: Vec<Var>,
    /// Index of each layer's kernel in `params`.
    first: Vec<usize>,
}

/// The tensors of layer `layer` by suffix and shape.
fn layer_tensors(layer: &Layer, normalised: bool) -> Vec<(&'static str, Vec<usize>)> {
    let mut v =
        vec![("weight", vec![layer.output, layer.input, layer.kernel, layer.kernel]), ("bias", vec![layer.output])];
    if normalised {
        v.push(("norm_scale", vec![layer.output]));
        v.push(("norm_shift", vec![layer.output]));
    }
    v
}

impl SegNet {
    /// A freshly initialised network of `inputs` input channels (He-normal kernels, zero
    /// biases, unit scales), from `rng`.
    pub fn new(inputs: usize, base_channels: usize, classes: usize, rng: &mut impl Rng) -> candle_core::Result<Self> {
        let layers = layers(inputs, base_channels, classes);
        let mut params = Vec::new();
        let mut first = Vec::new();
        for (i, layer) in layers.iter().enumerate() {
            first.push(params.len());
            let fan_in = layer.input * layer.kernel * layer.kernel;
            let normal = Normal::new(0.0, (2.0 / fan_in as f64).sqrt()).expect("a positive deviation");
            let w: Vec<f32> = (0..layer.output * fan_in).map(|_| normal.sample(rng) as f32).collect();
            let shape = (layer.output, layer.input, layer.kernel, layer.kernel);
            params.push(Var::from_tensor(&Tensor::from_vec(w, shape, &Device::Cpu)?)?);
            params.push(Var::zeros(layer.output, DType::F32, &Device::Cpu)?);
            if i + 1 < layers.len() {
                params.push(Var::ones(layer.output, DType::F32, &Device::Cpu)?);
                params.push(Var::zeros(layer.output, DType::F32, &Device::Cpu)?);
            }
        }
        Ok(SegNet { layers, params, first })
    }

    /// The network with the named tensors of a weights file; errors name the missing or
    /// misshapen tensor.
    pub fn from_tensors(
        inputs: usize,
        base_channels: usize,
        classes: usize,
        tensors: &std::collections::HashMap<String, Tensor>,
    ) -> Result<Self, String> {
        let layers = layers(inputs, base_channels, classes);
        let mut params = Vec::new();
        let mut first = Vec::new();
        for (i, layer) in layers.iter().enumerate() {
            first.push(params.len());
            for (suffix, shape) in layer_tensors(layer, i + 1 < layers.len()) {
                let name = format!("{}.{suffix}", layer.name);
                let t = tensors.get(&name).ok_or_else(|| format!("has no tensor '{name}'"))?;
                if t.dims() != shape.as_slice() {
                    return Err(format!("tensor '{name}' has shape {:?}, the network needs {shape:?}", t.dims()));
                }
                let t = t.to_dtype(DType::F32).map_err(|e| e.to_string())?;
                params.push(Var::from_tensor(&t).map_err(|e| e.to_string())?);
            }
        }
        Ok(SegNet { layers, params, first })
    }

    /// Starts the head at a constant prediction: zero kernel, and the bias the logarithm of
    /// `prior` (class probabilities). Training then starts from the best constant predictor
    /// instead of from noise, as RetinaNet's prior initialisation does.
    pub fn start_from_prior(&self, prior: &[f64]) -> candle_core::Result<()> {
        let head = self.layers.len() - 1;
        let p = self.first[head];
        self.params[p].set(&self.params[p].zeros_like()?)?;
        let bias: Vec<f32> = prior.iter().map(|q| q.max(1e-6).ln() as f32).collect();
        self.params[p + 1].set(&Tensor::from_vec(bias, prior.len(), &Device::Cpu)?)
    }

    /// Every trainable tensor, kernels and biases in layer order.
    pub fn vars(&self) -> &[Var] {
        &self.params
    }

    /// The named tensors, for a weights file.
    pub fn named_tensors(&self) -> Vec<(String, Tensor)> {
        let n = self.layers.len();
        self.layers
            .iter()
            .enumerate()
            .flat_map(|(i, l)| {
                layer_tensors(l, i + 1 < n).into_iter().enumerate().map(move |(k, (suffix, _))| {
                    (format!("{}.{suffix}", l.name), self.params[self.first[i] + k].as_tensor().clone())
                })
            })
            .collect()
    }

    /// Number of scalar parameters.
    pub fn parameter_count(&self) -> usize {
        self.params.iter().map(|p| p.elem_count()).sum()
    }

    /// Convolution `i` and its bias (the head's: the other layers are [`SegNet::block`]s).
    fn conv(&self, i: usize, x: &Tensor) -> candle_core::Result<Tensor> {
        let l = &self.layers[i];
        let p = self.first[i];
        let y = patch_conv(x, self.params[p].as_tensor(), l.padding(), l.stride, l.dilation)?;
        y.broadcast_add(&self.params[p + 1].as_tensor().reshape((1, l.output, 1, 1))?)
    }

    /// Convolution `i`, its bias, group normalisation and ReLU (the last three one op).
    fn block(&self, i: usize, x: &Tensor) -> candle_core::Result<Tensor> {
        let l = &self.layers[i];
        let y = patch_conv(x, self.params[self.first[i]].as_tensor(), l.padding(), l.stride, l.dilation)?;
        self.normalise(i, &y)
    }

    /// Layer `i`'s bias, group normalisation and ReLU of its convolution `y`.
    fn normalise(&self, i: usize, y: &Tensor) -> candle_core::Result<Tensor> {
        let p = self.first[i];
        let groups = (self.layers[i].output / GROUP_CHANNELS).max(1);
        let affine = Tensor::stack(&[1, 2, 3].map(|k| self.params[p + k].as_tensor()), 0)?;
        y.contiguous()?.apply_op2(&affine, GroupNormRelu { groups })
    }

    /// Decoder mix `i`: the block of the 1×1 convolution of `coarse` upsampled to `skip`'s
    /// size and `skip`, channels concatenated. The coarse channels are mixed at their own
    /// resolution and the result upsampled: the same sum (nearest upsampling commutes with a
    /// 1×1 convolution), with no concatenation and a quarter of their multiply-adds.
    fn mix_block(&self, i: usize, coarse: &Tensor, skip: &Tensor) -> candle_core::Result<Tensor> {
        let kernel = self.params[self.first[i]].as_tensor();
        let from = coarse.dim(1)?;
        let part = |x: &Tensor, start: usize, len: usize| -> candle_core::Result<Tensor> {
            patch_conv(x, &kernel.narrow(1, start, len)?.contiguous()?, 0, 1, 1)
        };
        let (_, _, h, w) = skip.dims4()?;
        let y = (upsample(&part(coarse, 0, from)?, h, w)? + part(skip, from, self.layers[i].input - from)?)?;
        self.normalise(i, &y)
    }

    /// Input channels.
    pub fn inputs(&self) -> usize {
        self.layers[0].input
    }

    /// Class logits `[batch, classes, h/2, w/2]` of a normalised input `[batch, inputs, h, w]`
    /// (h and w multiples of [`INPUT_MULTIPLE`]).
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let e1 = self.block(0, x)?;
        let e2 = self.block(1, &e1)?;
        let e3 = self.block(2, &e2)?;
        let e3 = (&e3 + self.block(3, &e3)?)?;
        let e3 = (&e3 + self.block(4, &e3)?)?;
        let d2 = self.block(6, &self.mix_block(5, &e3, &e2)?)?;
        let d1 = self.block(8, &self.mix_block(7, &d2, &e1)?)?;
        self.conv(9, &d1)
    }
}

/// Where a convolution's kernel taps read its input `[batch, channels, height, width]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Patches {
    batch: usize,
    channels: usize,
    height: usize,
    width: usize,
    kernel: usize,
    stride: usize,
    dilation: usize,
    padding: usize,
}

impl Patches {
    /// Output length along an input side of `side` pixels.
    fn out_len(&self, side: usize) -> usize {
        (side + 2 * self.padding - self.dilation * (self.kernel - 1) - 1) / self.stride + 1
    }

    fn out_h(&self) -> usize {
        self.out_len(self.height)
    }

    fn out_w(&self) -> usize {
        self.out_len(self.width)
    }

    /// Rows of the patch matrix: one per channel and kernel tap.
    fn rows(&self) -> usize {
        self.channels * self.kernel * self.kernel
    }

    /// For every patch-matrix row `(channel, tap y, tap x)` and output row, the input row and
    /// the output columns `[x0, x1)` whose tap lands inside the input, with the input column
    /// of `x0`: `f(row, out_y, in_y, x0, x1, in_x0)`. Taps in the padding are skipped.
    fn for_each_span(&self, mut f: impl FnMut(usize, usize, usize, usize, usize, usize)) {
        let (oh, ow) = (self.out_h(), self.out_w());
        let (s, p) = (self.stride as isize, self.padding as isize);
        for c in 0..self.channels {
            for ky in 0..self.kernel {
                for kx in 0..self.kernel {
                    let row = (c * self.kernel + ky) * self.kernel + kx;
                    let off_x = (kx * self.dilation) as isize - p;
                    // Output columns with 0 <= x·s + off_x < width.
                    let x0 = if off_x < 0 { ((-off_x) + s - 1) / s } else { 0 } as usize;
                    let last = self.width as isize - 1 - off_x;
                    if last < 0 {
                        continue;
                    }
                    let x1 = ((last / s) as usize + 1).min(ow);
                    if x0 >= x1 {
                        continue;
                    }
                    let in_x0 = (x0 as isize * s + off_x) as usize;
                    for oy in 0..oh {
                        let iy = oy as isize * s + (ky * self.dilation) as isize - p;
                        if iy >= 0 && (iy as usize) < self.height {
                            f(row, oy, iy as usize, x0, x1, in_x0);
                        }
                    }
                }
            }
        }
    }
}

/// The patch matrix `[batch, channels·k·k, out_h·out_w]` of an input (im2col): a convolution
/// becomes one matrix product, which candle runs on its gemm, where its own CPU convolution
/// spends most of training in scalar loops.
struct Im2Col(Patches);

/// The adjoint of [`Im2Col`] (col2im): each patch entry is added back onto the input pixel
/// it was read from. It is the patch matrix's gradient.
struct Col2Im(Patches);

fn contiguous_f32<'a>(storage: &'a CpuStorage, layout: &Layout, op: &str) -> candle_core::Result<&'a [f32]> {
    let (start, end) =
        layout.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg(format!("{op} needs a contiguous input")))?;
    Ok(&storage.as_slice::<f32>()?[start..end])
}

impl CustomOp1 for Im2Col {
    fn name(&self) -> &'static str {
        "im2col"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let p = self.0;
        let src = contiguous_f32(storage, layout, "im2col")?;
        let (oh, ow) = (p.out_h(), p.out_w());
        let plane = p.height * p.width;
        let n = oh * ow;
        let mut dst = vec![0f32; p.batch * p.rows() * n];
        for b in 0..p.batch {
            let src = &src[b * p.channels * plane..(b + 1) * p.channels * plane];
            let dst = &mut dst[b * p.rows() * n..(b + 1) * p.rows() * n];
            p.for_each_span(|row, oy, iy, x0, x1, ix0| {
                let c = row / (p.kernel * p.kernel);
                let from = &src[c * plane + iy * p.width..];
                let to = &mut dst[row * n + oy * ow..];
                if p.stride == 1 {
                    to[x0..x1].copy_from_slice(&from[ix0..ix0 + (x1 - x0)]);
                } else {
                    for (k, x) in (x0..x1).enumerate() {
                        to[x] = from[ix0 + k * p.stride];
                    }
                }
            });
        }
        Ok((CpuStorage::F32(dst), Shape::from((p.batch, p.rows(), n))))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> candle_core::Result<Option<Tensor>> {
        Ok(Some(grad_res.contiguous()?.apply_op1_no_bwd(&Col2Im(self.0))?))
    }
}

impl CustomOp1 for Col2Im {
    fn name(&self) -> &'static str {
        "col2im"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let p = self.0;
        let src = contiguous_f32(storage, layout, "col2im")?;
        let (oh, ow) = (p.out_h(), p.out_w());
        let plane = p.height * p.width;
        let n = oh * ow;
        let mut dst = vec![0f32; p.batch * p.channels * plane];
        for b in 0..p.batch {
            let src = &src[b * p.rows() * n..(b + 1) * p.rows() * n];
            let dst = &mut dst[b * p.channels * plane..(b + 1) * p.channels * plane];
            p.for_each_span(|row, oy, iy, x0, x1, ix0| {
                let c = row / (p.kernel * p.kernel);
                let from = &src[row * n + oy * ow..];
                let to = &mut dst[c * plane + iy * p.width..];
                for (k, x) in (x0..x1).enumerate() {
                    to[ix0 + k * p.stride] += from[x];
                }
            });
        }
        Ok((CpuStorage::F32(dst), Shape::from((p.batch, p.channels, p.height, p.width))))
    }
}

/// A convolution's bias, group normalisation (biased variance, ε [`NORM_EPS`]), a scale and
/// shift per channel, then ReLU, of `[batch, channels, h, w]`, in one pass and with its
/// gradient written out: as candle's elementwise ops, it was most of the network's time on
/// one core. The second operand is `[3, channels]`: bias, scale, shift.
struct GroupNormRelu {
    groups: usize,
}

/// Lanes of the partial sums below: eight running sums vectorise, one is a serial chain.
const LANES: usize = 8;

/// Σ f(x) over `xs`, in [`LANES`] interleaved partial sums.
fn lane_sum(xs: &[f32], f: impl Fn(f32) -> f64) -> f64 {
    let mut acc = [0f64; LANES];
    let mut chunks = xs.chunks_exact(LANES);
    for chunk in &mut chunks {
        for (a, &v) in acc.iter_mut().zip(chunk) {
            *a += f(v);
        }
    }
    acc.iter().sum::<f64>() + chunks.remainder().iter().map(|&v| f(v)).sum::<f64>()
}

/// Per batch and group: the mean and 1/√(variance + ε) of `x + bias` (`x` `[batch, channels,
/// plane]`, `bias` per channel).
fn group_statistics(
    x: &[f32],
    bias: &[f32],
    batch: usize,
    channels: usize,
    plane: usize,
    groups: usize,
) -> Vec<(f32, f32)> {
    let per_group = channels / groups;
    let n = (per_group * plane) as f64;
    let channel = |b: usize, c: usize| &x[(b * channels + c) * plane..(b * channels + c + 1) * plane];
    (0..batch * groups)
        .map(|bg| {
            let (b, g) = (bg / groups, bg % groups);
            let members = g * per_group..(g + 1) * per_group;
            let mean = members.clone().map(|c| lane_sum(channel(b, c), |v| (v + bias[c]) as f64)).sum::<f64>() / n;
            let var =
                members.map(|c| lane_sum(channel(b, c), |v| ((v + bias[c]) as f64 - mean).powi(2))).sum::<f64>() / n;
            (mean as f32, (1.0 / (var + NORM_EPS).sqrt()) as f32)
        })
        .collect()
}

fn dims_of(layout: &Layout) -> candle_core::Result<(usize, usize, usize)> {
    let (b, c, h, w) = layout.shape().dims4()?;
    Ok((b, c, h * w))
}

impl CustomOp2 for GroupNormRelu {
    fn name(&self) -> &'static str {
        "bias-group-norm-relu"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s1, l1, "bias-group-norm-relu")?;
        let affine = contiguous_f32(s2, l2, "bias-group-norm-relu")?;
        let (batch, channels, plane) = dims_of(l1)?;
        let (bias, scale, shift) = (&affine[..channels], &affine[channels..2 * channels], &affine[2 * channels..]);
        let stats = group_statistics(x, bias, batch, channels, plane, self.groups);
        let per_group = channels / self.groups;
        let mut y = vec![0f32; x.len()];
        for b in 0..batch {
            for c in 0..channels {
                let (mean, inv) = stats[b * self.groups + c / per_group];
                let (a, s) = (scale[c] * inv, shift[c] - scale[c] * inv * mean);
                let at = (b * channels + c) * plane;
                for (out, &v) in y[at..at + plane].iter_mut().zip(&x[at..at + plane]) {
                    *out = (a * (v + bias[c]) + s).max(0.0);
                }
            }
        }
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        affine: &Tensor,
        y: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let (batch, channels, h, w) = x.dims4()?;
        let plane = h * w;
        let flat = |t: &Tensor| t.flatten_all().and_then(|t| t.to_vec1::<f32>());
        let (xv, yv, dy, affine_v) = (flat(x)?, flat(y)?, flat(grad)?, flat(affine)?);
        let (bias, gamma) = (&affine_v[..channels], &affine_v[channels..2 * channels]);
        let stats = group_statistics(&xv, bias, batch, channels, plane, self.groups);
        let per_group = channels / self.groups;
        let n = (per_group * plane) as f64;
        let (mut d_bias, mut d_scale, mut d_shift) = (vec![0f64; channels], vec![0f64; channels], vec![0f64; channels]);
        let mut dx = vec![0f32; xv.len()];
        for b in 0..batch {
            for g in 0..self.groups {
                let (mean, inv) = stats[b * self.groups + g];
                let channels_of_group = g * per_group..(g + 1) * per_group;
                // Per channel Σ dz and Σ dz·x̂, where dz = dy where y > 0; then over the group
                // Σ dx̂ and Σ dx̂·x̂, where dx̂ = dz·γ.
                let (mut sum, mut sum_xhat) = (0f64, 0f64);
                for c in channels_of_group.clone() {
                    let at = (b * channels + c) * plane;
                    let (xs, ys, ds) = (&xv[at..at + plane], &yv[at..at + plane], &dy[at..at + plane]);
                    let (mut dz_sum, mut dz_xhat) = ([0f64; LANES], [0f64; LANES]);
                    for k in 0..plane {
                        let dz = if ys[k] > 0.0 { ds[k] as f64 } else { 0.0 };
                        let xhat = ((xs[k] + bias[c] - mean) * inv) as f64;
                        dz_sum[k % LANES] += dz;
                        dz_xhat[k % LANES] += dz * xhat;
                    }
                    let (dz_sum, dz_xhat) = (dz_sum.iter().sum::<f64>(), dz_xhat.iter().sum::<f64>());
                    d_scale[c] += dz_xhat;
                    d_shift[c] += dz_sum;
                    sum += dz_sum * gamma[c] as f64;
                    sum_xhat += dz_xhat * gamma[c] as f64;
                }
                let (mean_d, mean_dx) = (sum / n, sum_xhat / n);
                for c in channels_of_group {
                    let at = (b * channels + c) * plane;
                    let (xs, ys, ds) = (&xv[at..at + plane], &yv[at..at + plane], &dy[at..at + plane]);
                    let out = &mut dx[at..at + plane];
                    let mut d_sum = [0f64; LANES];
                    for k in 0..plane {
                        let xhat = ((xs[k] + bias[c] - mean) * inv) as f64;
                        let dxhat = if ys[k] > 0.0 { ds[k] as f64 * gamma[c] as f64 } else { 0.0 };
                        let d = inv as f64 * (dxhat - mean_d - xhat * mean_dx);
                        out[k] = d as f32;
                        d_sum[k % LANES] += d;
                    }
                    d_bias[c] += d_sum.iter().sum::<f64>();
                }
            }
        }
        let device = x.device();
        let d_affine: Vec<f32> = d_bias.into_iter().chain(d_scale).chain(d_shift).map(|v| v as f32).collect();
        Ok((Some(Tensor::from_vec(dx, x.shape(), device)?), Some(Tensor::from_vec(d_affine, (3, channels), device)?)))
    }
}

/// Nearest-neighbour upsampling of `[batch, channels, h, w]` by an integer factor, with its
/// gradient (the sum over each block) written out: candle's own gradient is a grouped
/// convolution, one channel at a time.
struct Upsample {
    factor: usize,
}

/// The adjoint of [`Upsample`]: the sum over each `factor`×`factor` block.
struct BlockSum {
    factor: usize,
}

impl CustomOp1 for Upsample {
    fn name(&self) -> &'static str {
        "upsample-nearest"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let src = contiguous_f32(storage, layout, "upsample-nearest")?;
        let (b, c, h, w) = layout.shape().dims4()?;
        let f = self.factor;
        let (oh, ow) = (h * f, w * f);
        let mut dst = vec![0f32; b * c * oh * ow];
        for (plane, out) in dst.chunks_exact_mut(oh * ow).enumerate() {
            let from = &src[plane * h * w..(plane + 1) * h * w];
            for (y, row) in out.chunks_exact_mut(ow).enumerate() {
                let line = &from[(y / f) * w..(y / f + 1) * w];
                for (x, v) in row.iter_mut().enumerate() {
                    *v = line[x / f];
                }
            }
        }
        Ok((CpuStorage::F32(dst), Shape::from((b, c, oh, ow))))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> candle_core::Result<Option<Tensor>> {
        Ok(Some(grad_res.contiguous()?.apply_op1_no_bwd(&BlockSum { factor: self.factor })?))
    }
}

impl CustomOp1 for BlockSum {
    fn name(&self) -> &'static str {
        "block-sum"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let src = contiguous_f32(storage, layout, "block-sum")?;
        let (b, c, oh, ow) = layout.shape().dims4()?;
        let f = self.factor;
        let (h, w) = (oh / f, ow / f);
        let mut dst = vec![0f32; b * c * h * w];
        for (plane, out) in dst.chunks_exact_mut(h * w).enumerate() {
            let from = &src[plane * oh * ow..(plane + 1) * oh * ow];
            for (y, row) in from.chunks_exact(ow).enumerate() {
                let line = &mut out[(y / f) * w..(y / f + 1) * w];
                for (x, &v) in row.iter().enumerate() {
                    line[x / f] += v;
                }
            }
        }
        Ok((CpuStorage::F32(dst), Shape::from((b, c, h, w))))
    }
}

/// `x` `[batch, channels, h, w]` upsampled (nearest) to `height`×`width`, integer multiples
/// of h and w with the same factor.
fn upsample(x: &Tensor, height: usize, width: usize) -> candle_core::Result<Tensor> {
    let (_, _, h, w) = x.dims4()?;
    let factor = height / h.max(1);
    if h == 0 || w == 0 {
        candle_core::bail!("upsampling an empty {h}×{w} tensor");
    }
    if factor == 0 || factor * h != height || factor * w != width {
        candle_core::bail!("upsampling {h}×{w} to {height}×{width} is not by one integer factor");
    }
    x.contiguous()?.apply_op1(Upsample { factor })
}

/// A convolution without bias, `x` `[batch, in, h, w]` and `kernel` `[out, in, k, k]`, as the
/// kernel times the patch matrix; the same result as candle's `conv2d`, differentiable in both.
fn patch_conv(
    x: &Tensor,
    kernel: &Tensor,
    padding: usize,
    stride: usize,
    dilation: usize,
) -> candle_core::Result<Tensor> {
    let (batch, channels, height, width) = x.dims4()?;
    let (out, _, k, _) = kernel.dims4()?;
    let p = Patches { batch, channels, height, width, kernel: k, stride, dilation, padding };
    let cols = if k == 1 && stride == 1 && padding == 0 {
        x.reshape((batch, channels, height * width))?
    } else {
        x.contiguous()?.apply_op1(Im2Col(p))?
    };
    let y = kernel.reshape((1, out, p.rows()))?.broadcast_matmul(&cols)?;
    y.reshape((batch, out, p.out_h(), p.out_w()))
}

/// Mean and deviation the input is normalised with (RGB in 0–1).
const INPUT_MEAN: f32 = 0.5;
const INPUT_STD: f32 = 0.25;

/// A `width`×`height` RGB8 frame averaged over `scale`×`scale` blocks (the last row and
/// column of blocks over the pixels they have), rounded to RGB8: the network's view of a frame,
/// the same in training and inference. Returns the pixels and their (width, height).
pub fn block_average(rgb: &[u8], width: usize, height: usize, scale: usize) -> (Vec<u8>, usize, usize) {
    let (iw, ih) = (width.div_ceil(scale), height.div_ceil(scale));
    let mut out = vec![0u8; 3 * iw * ih];
    let mut sums = vec![[0u32; 3]; iw];
    let mut counts = vec![0u32; iw];
    for by in 0..ih {
        sums.iter_mut().for_each(|s| *s = [0; 3]);
        counts.iter_mut().for_each(|c| *c = 0);
        for y in by * scale..((by + 1) * scale).min(height) {
            let row = &rgb[3 * y * width..3 * (y + 1) * width];
            for x in 0..width {
                let b = x / scale;
                for k in 0..3 {
                    sums[b][k] += row[3 * x + k] as u32;
                }
                counts[b] += 1;
            }
        }
        for bx in 0..iw {
            for k in 0..3 {
                out[3 * (by * iw + bx) + k] = ((sums[bx][k] + counts[bx] / 2) / counts[bx]) as u8;
            }
        }
    }
    (out, iw, ih)
}

/// Planar normalised values of small RGB8 pixels, padded at the right and bottom (with the
/// mean) to multiples of [`INPUT_MULTIPLE`]. Returns the values and the padded (width, height).
pub fn normalise(small: &[u8], width: usize, height: usize) -> (Vec<f32>, usize, usize) {
    let (pw, ph) = (width.next_multiple_of(INPUT_MULTIPLE), height.next_multiple_of(INPUT_MULTIPLE));
    let mut out = vec![0f32; 3 * pw * ph];
    for y in 0..height {
        for x in 0..width {
            for k in 0..3 {
                let v = small[3 * (y * width + x) + k] as f32 / 255.0;
                out[k * pw * ph + y * pw + x] = (v - INPUT_MEAN) / INPUT_STD;
            }
        }
    }
    (out, pw, ph)
}

/// One plane of 0–255 values (`width`×`height`), normalised as a colour channel and padded
/// as [`normalise`] pads.
pub fn normalise_plane(plane: &[u8], width: usize, height: usize) -> Vec<f32> {
    let (pw, ph) = (width.next_multiple_of(INPUT_MULTIPLE), height.next_multiple_of(INPUT_MULTIPLE));
    let mut out = vec![0f32; pw * ph];
    for y in 0..height {
        for x in 0..width {
            out[y * pw + x] = (plane[y * width + x] as f32 / 255.0 - INPUT_MEAN) / INPUT_STD;
        }
    }
    out
}

/// The network's input of a frame: [`block_average`], then [`normalise`].
pub fn network_input(rgb: &[u8], width: usize, height: usize, scale: usize) -> (Vec<f32>, usize, usize) {
    let (small, iw, ih) = block_average(rgb, width, height, scale);
    normalise(&small, iw, ih)
}

/// Training targets of full-resolution class labels (`width`×`height`, class per pixel):
/// each class's fraction of every `cell`×`cell` block, ×255, class-major on the padded output
/// grid `grid_w`×`grid_h` (cells beyond the frame are background).
pub fn cell_fractions(
    labels: &[u8],
    width: usize,
    height: usize,
    classes: usize,
    cell: usize,
    grid_w: usize,
    grid_h: usize,
) -> Vec<u8> {
    let n = grid_w * grid_h;
    let mut counts = vec![0u32; classes * n];
    let mut totals = vec![0u32; n];
    for y in 0..height.min(grid_h * cell) {
        for x in 0..width.min(grid_w * cell) {
            let i = (y / cell) * grid_w + x / cell;
            counts[labels[y * width + x] as usize * n + i] += 1;
            totals[i] += 1;
        }
    }
    let mut out = vec![0u8; classes * n];
    for i in 0..n {
        if totals[i] == 0 {
            out[i] = 255;
            continue;
        }
        for c in 0..classes {
            out[c * n + i] = ((counts[c * n + i] * 255 + totals[i] / 2) / totals[i]) as u8;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn random(shape: &[usize], rng: &mut rand_chacha::ChaCha8Rng) -> Tensor {
        let n = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
    }

    fn max_difference(a: &Tensor, b: &Tensor) -> f32 {
        (a - b).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar().unwrap()
    }

    /// The group normalisation, scale, shift and ReLU as candle's own differentiable ops.
    fn reference_group_norm_relu(y: &Tensor, scale: &Tensor, shift: &Tensor, groups: usize) -> Tensor {
        let (b, c, h, w) = y.dims4().unwrap();
        let g = y.reshape((b, groups, (c / groups) * h * w)).unwrap();
        let centred = g.broadcast_sub(&g.mean_keepdim(2).unwrap()).unwrap();
        let var = centred.sqr().unwrap().mean_keepdim(2).unwrap();
        let normed = centred.broadcast_div(&(var + NORM_EPS).unwrap().sqrt().unwrap()).unwrap();
        let normed = normed.reshape((b, c, h, w)).unwrap();
        normed
            .broadcast_mul(&scale.reshape((1, c, 1, 1)).unwrap())
            .unwrap()
            .broadcast_add(&shift.reshape((1, c, 1, 1)).unwrap())
            .unwrap()
            .relu()
            .unwrap()
    }

    #[test]
    fn the_fused_bias_and_group_normalisation_and_their_gradients_match_candles_ops() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for (b, c, h, w, groups) in [(2, 8, 5, 7, 2), (1, 4, 6, 6, 1), (3, 12, 4, 3, 3)] {
            let x = Var::from_tensor(&random(&[b, c, h, w], &mut rng)).unwrap();
            let bias = Var::from_tensor(&random(&[c], &mut rng)).unwrap();
            let scale = Var::from_tensor(&(random(&[c], &mut rng) + 1.0).unwrap()).unwrap();
            let shift = Var::from_tensor(&random(&[c], &mut rng)).unwrap();
            let affine = Tensor::stack(&[bias.as_tensor(), scale.as_tensor(), shift.as_tensor()], 0).unwrap();
            let ours = x.as_tensor().apply_op2(&affine, GroupNormRelu { groups }).unwrap();
            let biased = x.as_tensor().broadcast_add(&bias.as_tensor().reshape((1, c, 1, 1)).unwrap()).unwrap();
            let theirs = reference_group_norm_relu(&biased, scale.as_tensor(), shift.as_tensor(), groups);
            assert!(max_difference(&ours, &theirs) < 1e-5, "forward, groups {groups}");
            let weights = random(ours.dims(), &mut rng);
            let g_ours = (&ours * &weights).unwrap().sum_all().unwrap().backward().unwrap();
            let g_theirs = (&theirs * &weights).unwrap().sum_all().unwrap().backward().unwrap();
            for (v, what) in [(&x, "input"), (&bias, "bias"), (&scale, "scale"), (&shift, "shift")] {
                let (a, b) = (g_ours.get(v).unwrap(), g_theirs.get(v).unwrap());
                assert!(max_difference(a, b) < 1e-4, "gradient of the {what}, groups {groups}");
            }
        }
    }

    #[test]
    fn the_split_decoder_mix_matches_the_convolution_of_the_concatenation() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let net = SegNet::new(3, 8, 3, &mut rng).unwrap();
        for v in net.vars() {
            // Non-zero biases and shifts, so every parameter's part is tested.
            v.set(&(v.as_tensor() + random(v.dims(), &mut rng)).unwrap()).unwrap();
        }
        let (coarse, skip) = (random(&[2, 24, 3, 5], &mut rng), random(&[2, 16, 6, 10], &mut rng));
        let ours = net.mix_block(5, &coarse, &skip).unwrap();
        let joined = Tensor::cat(&[&coarse.upsample_nearest2d(6, 10).unwrap(), &skip], 1).unwrap();
        let theirs = net.block(5, &joined).unwrap();
        assert!(max_difference(&ours, &theirs) < 1e-4);
        let weights = random(ours.dims(), &mut rng);
        let g_ours = (&ours * &weights).unwrap().sum_all().unwrap().backward().unwrap();
        let g_theirs = (&theirs * &weights).unwrap().sum_all().unwrap().backward().unwrap();
        let p = net.first[5];
        for v in &net.vars()[p..p + 4] {
            assert!(max_difference(g_ours.get(v).unwrap(), g_theirs.get(v).unwrap()) < 1e-3);
        }
    }

    #[test]
    fn the_upsampling_and_its_gradient_match_candles() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (b, c, h, w, factor) in [(2, 3, 4, 5, 2), (1, 2, 3, 3, 3), (1, 1, 2, 6, 1)] {
            let x = Var::from_tensor(&random(&[b, c, h, w], &mut rng)).unwrap();
            let ours = upsample(x.as_tensor(), h * factor, w * factor).unwrap();
            let theirs = x.as_tensor().upsample_nearest2d(h * factor, w * factor).unwrap();
            assert_eq!(ours.dims(), theirs.dims());
            assert_eq!(max_difference(&ours, &theirs), 0.0, "forward, factor {factor}");
            let weights = random(ours.dims(), &mut rng);
            let g_ours = (&ours * &weights).unwrap().sum_all().unwrap().backward().unwrap();
            let g_theirs = (&theirs * &weights).unwrap().sum_all().unwrap().backward().unwrap();
            assert!(
                max_difference(g_ours.get(&x).unwrap(), g_theirs.get(&x).unwrap()) < 1e-5,
                "gradient, factor {factor}"
            );
        }
        assert!(upsample(&random(&[1, 1, 3, 4], &mut rng), 6, 9).is_err(), "two factors are refused");
        let empty = Tensor::zeros((1, 1, 3, 0), DType::F32, &Device::Cpu).unwrap();
        assert!(upsample(&empty, 6, 0).is_err(), "an empty tensor is refused, not a panic");
    }

    #[test]
    fn the_patch_convolution_and_its_gradients_match_candles_convolution() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // (in, out, kernel, stride, dilation, height, width). Candle's own gradient needs the stride-2
        // input's sides of one parity (it pads both by the height's remainder).
        for (cin, cout, k, stride, dilation, h, w) in [
            (3, 4, 3, 2, 1, 10, 12),
            (3, 4, 3, 2, 1, 9, 13),
            (4, 5, 3, 1, 2, 7, 10),
            (2, 3, 3, 1, 4, 11, 6),
            (5, 2, 1, 1, 1, 4, 6),
        ] {
            let padding = dilation * (k - 1) / 2;
            let x = Var::from_tensor(&random(&[2, cin, h, w], &mut rng)).unwrap();
            let kernel = Var::from_tensor(&random(&[cout, cin, k, k], &mut rng)).unwrap();
            let ours = patch_conv(x.as_tensor(), kernel.as_tensor(), padding, stride, dilation).unwrap();
            let theirs = x.as_tensor().conv2d(kernel.as_tensor(), padding, stride, dilation, 1).unwrap();
            assert_eq!(ours.dims(), theirs.dims());
            assert!(max_difference(&ours, &theirs) < 1e-5, "forward, kernel {k} stride {stride} dilation {dilation}");
            // A fixed random weighting of the outputs, so every output's gradient is tested.
            let weights = random(ours.dims(), &mut rng);
            let g_ours = (&ours * &weights).unwrap().sum_all().unwrap().backward().unwrap();
            let g_theirs = (&theirs * &weights).unwrap().sum_all().unwrap().backward().unwrap();
            for v in [&x, &kernel] {
                let (a, b) = (g_ours.get(v).unwrap(), g_theirs.get(v).unwrap());
                assert!(max_difference(a, b) < 1e-4, "gradient, kernel {k} stride {stride} dilation {dilation}");
            }
        }
    }
}
