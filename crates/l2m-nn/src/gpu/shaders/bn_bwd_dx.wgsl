// Batch-norm backward through the batch statistics:
// dx = gamma / sqrt(var + eps) * (dy - dbeta / count - xhat * dgamma / count).

struct Params {
    len: u32, c: u32, hw: u32, eps: f32,
    count: f32, pad0: u32, pad1: u32, pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> dy: array<f32>;
@group(0) @binding(3) var<storage, read> mean: array<f32>;
@group(0) @binding(4) var<storage, read> var_in: array<f32>;
@group(0) @binding(5) var<storage, read> gamma: array<f32>;
@group(0) @binding(6) var<storage, read> dgamma: array<f32>;
@group(0) @binding(7) var<storage, read> dbeta: array<f32>;
@group(0) @binding(8) var<storage, read_write> dx: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let idx = (wid.y * nwg.x + wid.x) * 256u + li;
    if (idx >= p.len) {
        return;
    }
    let ch = (idx / p.hw) % p.c;
    let inv = 1.0 / sqrt(var_in[ch] + p.eps);
    let xhat = (x[idx] - mean[ch]) * inv;
    dx[idx] = gamma[ch] * inv * (dy[idx] - dbeta[ch] / p.count - xhat * (dgamma[ch] / p.count));
}
