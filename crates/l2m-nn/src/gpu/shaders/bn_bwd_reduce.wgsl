// Batch-norm backward, per-channel sums: dbeta = sum dy, dgamma = sum dy * xhat with
// xhat = (x - mean) / sqrt(var + eps). One workgroup per channel, fixed-order tree.

struct Params {
    n: u32, c: u32, hw: u32, eps: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> dy: array<f32>;
@group(0) @binding(3) var<storage, read> mean: array<f32>;
@group(0) @binding(4) var<storage, read> var_in: array<f32>;
@group(0) @binding(5) var<storage, read_write> dgamma: array<f32>;
@group(0) @binding(6) var<storage, read_write> dbeta: array<f32>;

var<workgroup> part_g: array<f32, 256>;
var<workgroup> part_b: array<f32, 256>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let ch = wid.y * nwg.x + wid.x;
    let valid = ch < p.c;
    var sg = 0.0;
    var sb = 0.0;
    if (valid) {
        let mu = mean[ch];
        let inv = 1.0 / sqrt(var_in[ch] + p.eps);
        for (var n = 0u; n < p.n; n = n + 1u) {
            let base = (n * p.c + ch) * p.hw;
            for (var j = li; j < p.hw; j = j + 256u) {
                let g = dy[base + j];
                sg = sg + g * ((x[base + j] - mu) * inv);
                sb = sb + g;
            }
        }
    }
    part_g[li] = sg;
    part_b[li] = sb;
    workgroupBarrier();
    for (var off = 128u; off > 0u; off = off >> 1u) {
        if (li < off) {
            part_g[li] = part_g[li] + part_g[li + off];
            part_b[li] = part_b[li] + part_b[li + off];
        }
        workgroupBarrier();
    }
    if (li == 0u && valid) {
        dgamma[ch] = part_g[0];
        dbeta[ch] = part_b[0];
    }
}
