// Batch-norm normalisation: y = gamma (x - mean) / sqrt(var + eps) + beta, per channel
// (batch statistics in train mode, running statistics in eval mode); with RELU,
// y = max(that, 0): the batch norm + ReLU of a CBR block in one pass.

override RELU: bool = false;

struct Params {
    len: u32, c: u32, hw: u32, eps: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> mean: array<f32>;
@group(0) @binding(3) var<storage, read> var_in: array<f32>;
@group(0) @binding(4) var<storage, read> gamma: array<f32>;
@group(0) @binding(5) var<storage, read> beta: array<f32>;
@group(0) @binding(6) var<storage, read_write> y: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.len) {
        return;
    }
    let ch = (idx / p.hw) % p.c;
    let inv = 1.0 / sqrt(var_in[ch] + p.eps);
    let v = gamma[ch] * ((x[idx] - mean[ch]) * inv) + beta[ch];
    if (RELU) {
        y[idx] = max(v, 0.0);
    } else {
        y[idx] = v;
    }
}
